//! Voxel rows resampled along u at the pixels' positions: the scalar kernels, twins of the vector
//! ones in `x86`, and which of those a level runs.

use crate::sys::simd::Level;

/// An intermediate row's four channels, each `width` pixels.
pub(super) fn channel_rows(row: &mut [f32], width: usize) -> [&mut [f32]; 4] {
    let (red, rest) = row.split_at_mut(width);
    let (green, rest) = rest.split_at_mut(width);
    let (blue, alpha) = rest.split_at_mut(width);
    [red, green, blue, alpha]
}

/// `count` voxels of storage from index `base`, `stride` apart.
#[derive(Debug, Clone, Copy)]
pub(super) struct VoxelRow<'a> {
    pub(super) voxels: &'a [[u16; 4]],
    pub(super) base: usize,
    pub(super) stride: usize,
    pub(super) count: usize,
}

impl VoxelRow<'_> {
    /// Voxels `from..count` into four channel planes.
    #[inline(always)]
    pub(super) fn convert_from(&self, from: usize, [red, green, blue, alpha]: [&mut [f32]; 4]) {
        for i in from..self.count {
            let voxel = self.voxels[self.base + i * self.stride].map(f32::from);
            (red[i], green[i], blue[i], alpha[i]) = (voxel[0], voxel[1], voxel[2], voxel[3]);
        }
    }
}

/// The row's voxels as four channel planes of `plane_len` floats each in `out` (each plane's
/// tail beyond the row left as it is).
#[inline(always)]
pub(super) fn convert_row(row: VoxelRow, plane_len: usize, out: &mut [f32]) {
    row.convert_from(0, channel_rows(&mut out[..4 * plane_len], plane_len));
}

/// Pixels `range` of a row resampled from its converted voxels (channel planes of `plane_len`):
/// pixel a lies `fractions[a]` of the way from voxel `cells[a]` to the next.
#[inline(always)]
pub(super) fn resample_pixels(
    converted: &[f32],
    plane_len: usize,
    cells: &[u32],
    fractions: &[f32],
    range: std::ops::Range<usize>,
    out: &mut [f32],
) {
    let width = cells.len();
    for c in 0..4 {
        let plane = &converted[c * plane_len..][..plane_len];
        let out = &mut out[c * width..][..width];
        for a in range.clone() {
            let (p, q) = (plane[cells[a] as usize], plane[cells[a] as usize + 1]);
            out[a] = p + fractions[a] * (q - p);
        }
    }
}

/// [`resample_pixels`] read straight from the voxels of `row`, unconverted: the scalar twin of
/// [`resample_row_avx512`].
///
/// [`resample_row_avx512`]: super::x86::resample_row_avx512
#[cfg_attr(not(target_arch = "x86_64"), allow(dead_code))]
#[inline(always)]
pub(super) fn resample_voxels(
    row: VoxelRow,
    cells: &[u32],
    fractions: &[f32],
    range: std::ops::Range<usize>,
    out: &mut [f32],
) {
    let width = cells.len();
    let voxels = &row.voxels[row.base..];
    for c in 0..4 {
        let out = &mut out[c * width..][..width];
        for a in range.clone() {
            let at = cells[a] as usize * row.stride;
            let (p, q) = (f32::from(voxels[at][c]), f32::from(voxels[at + row.stride][c]));
            out[a] = p + fractions[a] * (q - p);
        }
    }
}

/// A row of stored depths from `depths[0]` on, `stride` apart, resampled at the pixels'
/// positions as [`resample_pixels`] resamples a channel (one kernel at every level).
#[inline(always)]
pub(super) fn resample_depths(
    depths: &[u16],
    stride: usize,
    cells: &[u32],
    fractions: &[f32],
    out: &mut [f32],
) {
    for ((out, &cell), &f) in out.iter_mut().zip(cells).zip(fractions) {
        let at = cell as usize * stride;
        let (p, q) = (f32::from(depths[at]), f32::from(depths[at + stride]));
        *out = p + f * (q - p);
    }
}

/// The vector kernels that resample voxel rows at a level.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum Vectors {
    None,
    /// Rows converted into channel planes, eight pixels picking from them by a permutation.
    Avx2,
    /// Contiguous rows resampled from their voxels sixteen pixels at a time; strided ones as at
    /// AVX2.
    Avx512,
}

impl Vectors {
    /// The kernels `level` runs, where the CPU supports it.
    pub(super) fn at(level: Level) -> Vectors {
        if !cfg!(target_arch = "x86_64") || !level.is_supported() {
            return Vectors::None;
        }
        match level {
            Level::Scalar => Vectors::None,
            Level::Avx2 => Vectors::Avx2,
            Level::Avx512 => Vectors::Avx512,
        }
    }
}

#[cfg(test)]
mod tests {
    use proptest::prelude::*;

    use super::*;
    use crate::render::fast::slices::plan::cell;
    #[cfg(target_arch = "x86_64")]
    use crate::render::fast::slices::x86::{convert_row_avx2, resample_row_avx2, resample_row_avx512};

    /// Positions along a row of `count` voxels, `step` apart from `origin`, as the caster makes
    /// them: each pixel's cell relative to the lowest one's, and its fraction.
    fn row_cells(origin: f32, step: f32, pixels: usize, count: usize) -> (usize, Vec<u32>, Vec<f32>) {
        let cells: Vec<(usize, f32)> = (0..pixels).map(|a| cell(origin + a as f32 * step, count)).collect();
        let lowest = cells.iter().map(|c| c.0).min().unwrap_or(0);
        (lowest, cells.iter().map(|c| (c.0 - lowest) as u32).collect(), cells.iter().map(|c| c.1).collect())
    }

    proptest! {
        #[test]
        fn rows_convert_and_resample_to_the_same_bits_in_vectors(
            voxels in proptest::collection::vec(any::<[u16; 4]>(), 40..300),
            stride in 1usize..4,
            origin in -20.0f32..80.0,
            step in prop_oneof![-3.0f32..3.0, Just(0.0f32), Just(1.0f32)],
            pixels in 1usize..90,
        ) {
            #[cfg(target_arch = "x86_64")]
            {
                if !Level::Avx2.is_supported() {
                    nebula_testkit::skip("rows_convert_and_resample", "this CPU has no AVX2", nebula_testkit::REQUIRE_SIMD);
                    return Ok(());
                }
                let count = voxels.len() / stride;
                let (lowest, cells, fractions) = row_cells(origin, step, pixels, count);
                let highest = lowest + *cells.iter().max().unwrap() as usize + 1;
                let converted_count = highest + 1 - lowest;
                let plane_len = converted_count + 8;
                let (mut scalar, mut vector) = (vec![0.0f32; 4 * plane_len], vec![f32::NAN; 4 * plane_len]);
                let row = VoxelRow { voxels: &voxels, base: lowest * stride, stride, count: converted_count };
                convert_row(row, plane_len, &mut scalar);
                // SAFETY: the CPU has AVX2 (checked above).
                unsafe { convert_row_avx2(row, plane_len, &mut vector) };
                for c in 0..4 {
                    let (s, v) = (&scalar[c * plane_len..][..converted_count], &vector[c * plane_len..][..converted_count]);
                    prop_assert_eq!(s, v);
                }
                let (mut expected, mut got) = (vec![0.0f32; 4 * pixels], vec![0.0f32; 4 * pixels]);
                resample_pixels(&scalar, plane_len, &cells, &fractions, 0..pixels, &mut expected);
                // SAFETY: as above; the tails beyond `converted_count` hold NaN, which no lane may read.
                unsafe { resample_row_avx2(&vector, plane_len, &cells, &fractions, &mut got) };
                prop_assert_eq!(expected.iter().map(|x| x.to_bits()).collect::<Vec<_>>(), got.iter().map(|x| x.to_bits()).collect::<Vec<_>>());
                // And each pixel is the lerp of its own two voxels.
                for a in 0..pixels {
                    let cu = lowest + cells[a] as usize;
                    for c in 0..4 {
                        let (p, q) = (f32::from(voxels[cu * stride][c]), f32::from(voxels[(cu + 1) * stride][c]));
                        prop_assert_eq!(got[c * pixels + a], p + fractions[a] * (q - p));
                    }
                }
            }
            #[cfg(not(target_arch = "x86_64"))]
            let _ = (voxels, stride, origin, step, pixels);
        }

        #[test]
        fn rows_resample_from_their_voxels_to_the_same_bits_in_vectors(
            voxels in proptest::collection::vec(any::<[u16; 4]>(), 20..300),
            origin in -20.0f32..80.0,
            step in prop_oneof![-2.0f32..2.0, Just(0.0f32), Just(1.0f32), Just(0.25f32)],
            pixels in 1usize..90,
            slack in 0usize..20,
        ) {
            // The scalar twin is the lerp of each pixel's own two voxels, at any stride.
            for stride in 1..3 {
                let count = voxels.len() / stride;
                let (lowest, cells, fractions) = row_cells(origin, step, pixels, count);
                let row = VoxelRow { voxels: &voxels, base: lowest * stride, stride, count: count - lowest };
                let mut got = vec![0.0f32; 4 * pixels];
                resample_voxels(row, &cells, &fractions, 0..pixels, &mut got);
                for a in 0..pixels {
                    let cu = lowest + cells[a] as usize;
                    for c in 0..4 {
                        let (p, q) = (f32::from(voxels[cu * stride][c]), f32::from(voxels[(cu + 1) * stride][c]));
                        prop_assert_eq!(got[c * pixels + a].to_bits(), (p + fractions[a] * (q - p)).to_bits());
                    }
                }
            }
            #[cfg(target_arch = "x86_64")]
            {
                if !Level::Avx512.is_supported() {
                    nebula_testkit::skip("rows_resample_from_their_voxels", "this CPU has no AVX-512", nebula_testkit::REQUIRE_SIMD);
                    return Ok(());
                }
                // The rows end `slack` voxels past the last one read, so that windows near the
                // end take the fallback.
                let (lowest, cells, fractions) = row_cells(origin, step, pixels, voxels.len() - slack.min(voxels.len() - 2));
                let row = VoxelRow { voxels: &voxels, base: lowest, stride: 1, count: voxels.len() - lowest };
                let (mut expected, mut got) = (vec![0.0f32; 4 * pixels], vec![f32::NAN; 4 * pixels]);
                resample_voxels(row, &cells, &fractions, 0..pixels, &mut expected);
                // SAFETY: the CPU has AVX-512 (checked above).
                unsafe { resample_row_avx512(row, voxels.len() - lowest, &cells, &fractions, &mut got) };
                prop_assert_eq!(expected.iter().map(|x| x.to_bits()).collect::<Vec<_>>(), got.iter().map(|x| x.to_bits()).collect::<Vec<_>>());
            }
        }
    }
}

//! The fast caster's storage: emission (or, for render-time fronts, density and depth)
//! quantised to 16 bits, padded strides, and the map of empty 8^3-voxel blocks.

use rayon::prelude::*;

use crate::bake::streamed::StreamedBake;
use crate::error::{Error, Result};
use crate::grid::{Density, Emission, Volume};
use crate::render::fronts::{Bands, SampledBands, depth_cap, stored_depth_cap};
use crate::sys::progress::Progress;

/// Blocks are 2^BLOCK_SHIFT voxels on a side.
pub(super) const BLOCK_SHIFT: usize = 3;

/// An emission volume prepared for fast rendering.
///
/// Rows and slices are padded by one cache line: with power-of-two strides every slice of a
/// column maps to the same cache sets, and a ray marching through slices evicts its own data
/// (that alone made rendering several times slower).
#[derive(Clone)]
pub struct RenderVolume {
    pub(super) size: usize,
    /// Voxels between rows (y) and between slices (z).
    pub(super) stride_y: usize,
    pub(super) stride_z: usize,
    pub(super) voxels: Vec<[u16; 4]>,
    /// Per channel: the value of one quantisation step.
    pub(super) scale: [f32; 4],
    pub(super) blocks_per_axis: usize,
    /// Per block, x fastest: true where every sample inside is exactly zero.
    pub(super) empty: Vec<bool>,
    /// With render-time fronts, the depths; `voxels` then holds the density.
    pub(super) fronts: Option<StoredFronts>,
    /// Unique to this volume's voxels (a clone shares them), so that a copy made of them is
    /// known for theirs ([`super::Canvas`]).
    pub(super) id: u64,
}

/// A fresh [`RenderVolume::id`].
fn next_id() -> u64 {
    static NEXT: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);
    NEXT.fetch_add(1, std::sync::atomic::Ordering::Relaxed)
}

/// The depth toward the stars beside a density, for render-time fronts (`render::fronts`).
#[derive(Clone)]
pub(super) struct StoredFronts {
    /// Per voxel, with the voxels' strides: the smallest scaled depth, capped at `cap` (past
    /// which nothing glows), quantised to 16 bits.
    pub(super) depths: Vec<u16>,
    /// The value of one quantisation step of depth.
    pub(super) depth_scale: f32,
    pub(super) bands: SampledBands,
}

impl std::fmt::Debug for RenderVolume {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("RenderVolume")
            .field("size", &self.size)
            .field("scale", &self.scale)
            .finish_non_exhaustive()
    }
}

impl RenderVolume {
    /// Bytes a render volume of side `size` takes.
    pub fn bytes(size: usize) -> Option<u64> {
        Self::padded_voxels(size)?.checked_mul(8)
    }

    /// Bytes a render volume with fronts ([`RenderVolume::with_fronts`]) of side `size` takes:
    /// two more a voxel, for the depth.
    pub fn bytes_with_fronts(size: usize) -> Option<u64> {
        Self::padded_voxels(size)?.checked_mul(10)
    }

    fn padded_voxels(size: usize) -> Option<u64> {
        let size = u64::try_from(size).ok()?;
        let stride_z = size.checked_add(8)?.checked_mul(size)?.checked_add(8)?;
        stride_z.checked_mul(size)
    }

    /// Row and slice strides in voxels: one cache line (eight voxels) of padding each.
    fn strides(size: usize) -> (usize, usize) {
        let stride_y = size + 8;
        (stride_y, stride_y * size + 8)
    }

    /// The voxels with their axes turned (y fastest, then z, then x): voxel (x, y, z) at
    /// `y + stride_y z + stride_z x`, the same strides. Views along x then read rows of neighbouring voxels, as views along z
    /// and y do, rather than one cache line a voxel.
    pub(super) fn voxels_along_x(&self) -> Result<Vec<[u16; 4]>> {
        let (n, stride_y, stride_z) = (self.size, self.stride_y, self.stride_z);
        let mut along_x = crate::sys::alloc::filled(self.voxels.len(), [0u16; 4], "the voxels along x")?;
        // Eight slices of x at a time, so that each cache line of the voxels is read once.
        along_x.par_chunks_mut(8 * stride_z).enumerate().for_each(|(group, out)| {
            let (x0, planes) = (8 * group, out.len() / stride_z);
            for z in 0..n {
                for y in 0..n {
                    let line = &self.voxels[x0 + stride_y * y + stride_z * z..][..planes];
                    for (j, &voxel) in line.iter().enumerate() {
                        out[j * stride_z + y + stride_y * z] = voxel;
                    }
                }
            }
        });
        Ok(along_x)
    }

    /// Quantises an emission volume: each channel to 16 bits of its own maximum.
    pub fn new(emission: &Emission) -> Result<Self> {
        let volume = &emission.0;
        let n = volume.size();
        let (stride_y, stride_z) = Self::strides(n);
        let (voxels, scale) = quantise(volume, stride_y, stride_z)?;
        Ok(Self::from_quantised(n, voxels, scale))
    }

    /// Quantises an emission volume that a [`StreamedBake`] makes slice by slice, as
    /// [`RenderVolume::new`] quantises the whole volume (the same bits): one pass for the
    /// channels' maxima, and one that quantises each slice as the bake releases its depths.
    pub fn from_streamed(bake: StreamedBake, progress: &dyn Progress) -> Result<Self> {
        let n = bake.size();
        let (stride_y, stride_z) = Self::strides(n);
        let scale = steps(bake.channel_range(progress));
        let inv = scale.map(|s| 1.0 / s);
        // Pages are backed as the slices are written, while the bake's depths are released.
        let mut voxels = crate::sys::alloc::zeroed(stride_z * n, "the render volume")?;
        bake.drain(
            voxels.par_chunks_mut(stride_z),
            |out, slice| quantise_slice(out, slice, n, stride_y, inv),
            progress,
        );
        Ok(Self::from_quantised(n, voxels, scale))
    }

    /// A volume of quantised emission (voxels with [`RenderVolume::strides`]) and its map of
    /// empty blocks.
    fn from_quantised(n: usize, voxels: Vec<[u16; 4]>, scale: [f32; 4]) -> Self {
        let (stride_y, stride_z) = Self::strides(n);
        let blocks_per_axis = (n - 1).div_ceil(1 << BLOCK_SHIFT);
        let empty = empty_blocks(n, stride_y, stride_z, blocks_per_axis, |i| voxels[i] != [0; 4]);
        Self::assembled(n, voxels, scale, empty, None)
    }

    /// A volume of its parts (voxels with [`RenderVolume::strides`]), with an id of its own.
    fn assembled(
        size: usize,
        voxels: Vec<[u16; 4]>,
        scale: [f32; 4],
        empty: Vec<bool>,
        fronts: Option<StoredFronts>,
    ) -> Self {
        let (stride_y, stride_z) = Self::strides(size);
        let blocks_per_axis = (size - 1).div_ceil(1 << BLOCK_SHIFT);
        RenderVolume {
            size,
            stride_y,
            stride_z,
            voxels,
            scale,
            blocks_per_axis,
            empty,
            fronts,
            id: next_id(),
        }
    }

    /// A volume for render-time fronts: the density quantised as [`RenderVolume::new`] quantises
    /// emission, and beside it each voxel's smallest scaled depth (`bake::bake_keeping_depths`),
    /// to which the caster applies `bands` at every sample.
    pub fn with_fronts(density: &Density, depths: &[f32], bands: Bands) -> Result<Self> {
        let volume = &density.0;
        let n = volume.size();
        if depths.len() != n * n * n {
            return Err(Error::invalid(
                "depths",
                format!("{} values, one per voxel", n * n * n),
                depths.len(),
            ));
        }
        let (stride_y, stride_z) = Self::strides(n);
        let (voxels, scale) = quantise(volume, stride_y, stride_z)?;
        let (cap, stored_cap) = (depth_cap(&bands), stored_depth_cap(&bands));
        let depth_scale = stored_cap / 65535.0;
        let mut stored = crate::sys::alloc::filled(stride_z * n, 0u16, "the render volume's depths")?;
        stored.par_chunks_mut(stride_z).zip(depths.par_chunks(n * n)).for_each(|(out, slice)| {
            for (out_row, row) in out.chunks_mut(stride_y).zip(slice.chunks_exact(n)) {
                for (q, &x) in out_row.iter_mut().zip(row) {
                    // NaN and negative depths (none come from a bake) store as 0.
                    *q = (x.clamp(0.0, stored_cap) / depth_scale + 0.5) as u16;
                }
            }
        });
        // A voxel adds nothing when it holds no neutral gas and either no elements or a depth
        // past the cap (no band reaches it, whatever the detail's shift): a block of such voxels
        // is skipped exactly.
        let past_cap = (cap / depth_scale).ceil() as u16;
        let lit = |i: usize| {
            let v = voxels[i];
            v[3] != 0 || (v[..3] != [0; 3] && stored[i] < past_cap)
        };
        let blocks_per_axis = (n - 1).div_ceil(1 << BLOCK_SHIFT);
        let empty = empty_blocks(n, stride_y, stride_z, blocks_per_axis, lit);
        let fronts = Some(StoredFronts { depths: stored, depth_scale, bands: SampledBands::new(&bands) });
        Ok(Self::assembled(n, voxels, scale, empty, fronts))
    }

    /// Whether the caster evaluates the bands per sample (a volume made by
    /// [`RenderVolume::with_fronts`]).
    pub fn has_fronts(&self) -> bool {
        self.fronts.is_some()
    }

    /// Voxels per side.
    pub fn size(&self) -> usize {
        self.size
    }

    /// The neutral density (opacity channel) at a point in cube coordinates, trilinear as the
    /// caster samples it; 0 outside the cube. For dimming stars seen through the gas.
    pub fn opacity_at(&self, p: glam::Vec3) -> f32 {
        if !(p.x.abs() <= 1.0 && p.y.abs() <= 1.0 && p.z.abs() <= 1.0) {
            return 0.0;
        }
        let n = self.size;
        let half = n as f32 * 0.5;
        let g = (p * half + glam::Vec3::splat(half - 0.5))
            .clamp(glam::Vec3::ZERO, glam::Vec3::splat((n - 1) as f32));
        let cell = g.as_uvec3().min(glam::UVec3::splat(n as u32 - 2));
        let f = g - cell.as_vec3();
        let base = cell.x as usize + self.stride_y * cell.y as usize + self.stride_z * cell.z as usize;
        let at = |dx: usize, dy: usize, dz: usize| {
            f32::from(self.voxels[base + dx + self.stride_y * dy + self.stride_z * dz][3])
        };
        let lerp = |a: f32, b: f32, t: f32| a + t * (b - a);
        let x00 = lerp(at(0, 0, 0), at(1, 0, 0), f.x);
        let x10 = lerp(at(0, 1, 0), at(1, 1, 0), f.x);
        let x01 = lerp(at(0, 0, 1), at(1, 0, 1), f.x);
        let x11 = lerp(at(0, 1, 1), at(1, 1, 1), f.x);
        lerp(lerp(x00, x10, f.y), lerp(x01, x11, f.y), f.z) * self.scale[3]
    }

    /// The fraction of blocks that are skipped as empty.
    pub fn empty_fraction(&self) -> f64 {
        self.empty.iter().filter(|&&e| e).count() as f64 / self.empty.len() as f64
    }

    #[inline]
    pub(super) fn block_empty(&self, cell: [usize; 3]) -> bool {
        let b = self.blocks_per_axis;
        let [x, y, z] = cell.map(|c| c >> BLOCK_SHIFT);
        self.empty[x + b * (y + b * z)]
    }
}

/// Each channel of `volume` quantised to 16 bits of its own maximum, with the given strides; and
/// the value of one step per channel.
fn quantise(volume: &Volume, stride_y: usize, stride_z: usize) -> Result<(Vec<[u16; 4]>, [f32; 4])> {
    let n = volume.size();
    let scale = steps(volume.channel_range());
    let inv = scale.map(|s| 1.0 / s);
    let mut voxels = crate::sys::alloc::filled(stride_z * n, [0u16; 4], "the render volume")?;
    voxels
        .par_chunks_mut(stride_z)
        .zip(volume.voxels().par_chunks(n * n))
        .for_each(|(out, slice)| quantise_slice(out, slice, n, stride_y, inv));
    Ok((voxels, scale))
}

/// Per channel, the value of one quantisation step: 16 bits of the channel's maximum.
fn steps(range: [(f32, f32); 4]) -> [f32; 4] {
    range.map(|(_, hi)| if hi > 0.0 { hi / 65535.0 } else { 1.0 })
}

/// One slice of `n^2` values quantised into its place, rows `stride_y` apart, by the
/// reciprocals `inv` of the channels' steps.
fn quantise_slice(out: &mut [[u16; 4]], slice: &[[f32; 4]], n: usize, stride_y: usize, inv: [f32; 4]) {
    for (out_row, row) in out.chunks_mut(stride_y).zip(slice.chunks_exact(n)) {
        for (q, v) in out_row.iter_mut().zip(row) {
            // Values are >= 0 and at most the channel's maximum: adding a half and truncating
            // (saturating) rounds to nearest.
            *q = std::array::from_fn(|c| (v[c] * inv[c] + 0.5) as u16);
        }
    }
}

/// The blocks none of whose samples reads a voxel for which `lit` (of its storage index) holds.
/// Block b along an axis holds samples whose lower corner lies in [8b, 8b + 8), which read voxels
/// 8b..=8b + 8; so a lit voxel at i makes block i >> 3 non-empty, and block (i >> 3) - 1 too when
/// i is a multiple of 8. One pass over the voxels, slice by slice in parallel.
fn empty_blocks(
    n: usize,
    stride_y: usize,
    stride_z: usize,
    blocks: usize,
    is_lit: impl Fn(usize) -> bool + Sync,
) -> Vec<bool> {
    let touched = |i: usize| {
        let b = i >> BLOCK_SHIFT;
        let below = (i > 0 && i.is_multiple_of(1 << BLOCK_SHIFT)).then(|| b - 1);
        [Some(b.min(blocks - 1)), below]
    };
    let layers: Vec<Vec<bool>> = (0..n)
        .into_par_iter()
        .map(|z| {
            let mut lit = vec![false; blocks * blocks];
            for y in 0..n {
                let row = stride_y * y + stride_z * z;
                for x in 0..n {
                    if is_lit(row + x) {
                        for by in touched(y).into_iter().flatten() {
                            for bx in touched(x).into_iter().flatten() {
                                lit[bx + blocks * by] = true;
                            }
                        }
                    }
                }
            }
            lit
        })
        .collect();
    let mut empty = vec![true; blocks.pow(3)];
    for (z, lit) in layers.iter().enumerate() {
        for bz in touched(z).into_iter().flatten() {
            for (e, &l) in empty[bz * blocks * blocks..(bz + 1) * blocks * blocks].iter_mut().zip(lit) {
                *e &= !l;
            }
        }
    }
    empty
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn empty_blocks_are_exactly_those_with_nothing_to_read() {
        // The straightforward definition: every voxel a block's samples read is zero.
        let gas =
            crate::generate(&crate::GasParams { size: 37, ..crate::GasParams::default() }, &crate::Silent)
                .unwrap();
        let emission = crate::bake(&gas, &crate::EmissionParams::default(), &crate::Silent).unwrap();
        let v = RenderVolume::new(&emission).unwrap();
        let (n, b) = (v.size, v.blocks_per_axis);
        for block in 0..b.pow(3) {
            let at = [block % b, block / b % b, block / (b * b)];
            let range = at.map(|i| (i << BLOCK_SHIFT)..((i + 1) << BLOCK_SHIFT).saturating_add(1).min(n));
            let all_zero = range[2].clone().all(|z| {
                range[1].clone().all(|y| {
                    range[0].clone().all(|x| v.voxels[x + v.stride_y * y + v.stride_z * z] == [0; 4])
                })
            });
            assert_eq!(v.empty[block], all_zero, "block {at:?}");
        }
    }

    #[test]
    fn voxels_along_x_are_the_voxels_with_x_and_y_traded_for_z() {
        // 13 voxels a side: a last group of fewer than eight slices of x.
        let n = 13;
        let voxels = (0..n * n * n).map(|i| [i as f32, (i % 7) as f32, 1.0, (i % 3) as f32]).collect();
        let v = RenderVolume::new(&Emission(Volume::from_voxels(n, voxels).unwrap())).unwrap();
        let along_x = v.voxels_along_x().unwrap();
        assert_eq!(along_x.len(), v.voxels.len());
        for z in 0..n {
            for y in 0..n {
                for x in 0..n {
                    let (s_y, s_z) = (v.stride_y, v.stride_z);
                    assert_eq!(
                        along_x[y + s_y * z + s_z * x],
                        v.voxels[x + s_y * y + s_z * z],
                        "({x}, {y}, {z})"
                    );
                }
            }
        }
    }

    #[test]
    fn a_streamed_bake_gives_the_same_copy_as_the_whole_one() {
        let gas = crate::GasParams { size: 21, seed: 6, ..crate::GasParams::default() };
        let params = crate::EmissionParams::default();
        let emission =
            crate::bake(&crate::generate(&gas, &crate::Silent).unwrap(), &params, &crate::Silent).unwrap();
        let whole = RenderVolume::new(&emission).unwrap();
        let slices = crate::gas::DensitySlices::new(&gas, &crate::Silent).unwrap();
        let bake = StreamedBake::new(slices, &params, &crate::Silent).unwrap();
        let streamed = RenderVolume::from_streamed(bake, &crate::Silent).unwrap();
        assert_eq!(streamed.scale, whole.scale);
        assert!(streamed.voxels == whole.voxels);
        assert_eq!(streamed.empty, whole.empty);
    }

    #[test]
    fn opacity_matches_the_volume_it_was_made_from() {
        let gas =
            crate::generate(&crate::GasParams { size: 24, ..crate::GasParams::default() }, &crate::Silent)
                .unwrap();
        let emission = crate::bake(&gas, &crate::EmissionParams::default(), &crate::Silent).unwrap();
        let v = RenderVolume::new(&emission).unwrap();
        let peak = emission.0.channel_range()[3].1;
        let mut rng = crate::gas::noise::SplitMix64::new(5);
        for _ in 0..500 {
            let p = glam::Vec3::new(rng.next_f32(), rng.next_f32(), rng.next_f32()) * 2.2 - 1.1;
            let (a, b) = (v.opacity_at(p), emission.0.sample(p).w);
            // 16-bit quantisation: within a few steps of the channel's maximum.
            assert!((a - b).abs() <= 4.0 * peak / 65535.0, "{p}: {a} vs {b}");
        }
    }
}

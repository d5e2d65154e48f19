//! Octave sums of improved noise evaluated over a whole grid, fast.
//!
//! [`Fbm::sample`](crate::gas::noise::Fbm::sample) evaluates the eight lattice corners of every point.
//! On a grid most of that work is shared: noise is a trilinear blend (with quintic weights) of
//! eight corner terms `g · (p - corner)`, and blends commute, so the z blend can be done once per
//! z-slice for each lattice point of the slab's two lattice planes, the y blend once per row for
//! each lattice point along x, leaving per voxel
//!
//! ```text
//! n0 = a[X] xf + b[X];  n1 = a[X+1] (xf - 1) + b[X+1];  noise = n0 + u (n1 - n0)
//! ```
//!
//! where X is the voxel's lattice cell, xf its fraction and u = fade(xf). That inner loop is
//! branch-free and compiled per SIMD level (gathers for `a[X]`, `b[X]`). The result equals the
//! reference up to float rounding (the order of the blends differs); tests bound the difference.

use crate::gas::noise::{Fbm, ImprovedNoise, Ridges};
use crate::sys::simd::{Level, kernel};

/// Gradient components of the 16 hash cases of improved noise, read off the reference `grad`:
/// `grad(h, x, y, z) = G[0][h] x + G[1][h] y + G[2][h] z`.
fn gradient_components() -> [[f32; 16]; 3] {
    [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]
        .map(|[x, y, z]| std::array::from_fn(|h| crate::gas::noise::grad(h as u8, x, y, z)))
}

#[inline]
fn fade(t: f32) -> f32 {
    t * t * t * (t * (t * 6.0 - 15.0) + 10.0)
}

/// Where the voxels of one axis fall on one octave's lattice.
#[derive(Debug, Clone)]
struct Axis {
    /// The first lattice index touched.
    first: i64,
    /// Lattice points touched: cells plus one.
    points: usize,
    /// Per voxel: its cell, relative to `first`.
    cell: Vec<u32>,
    /// Per voxel: its fraction within the cell.
    frac: Vec<f32>,
    /// Per voxel: fade(frac).
    fade: Vec<f32>,
}

impl Axis {
    /// Lattice coordinates `((i + 0.5) / n * base) * frequency + offset`, computed exactly as
    /// `Fbm::sample` computes them so that cells and fractions agree bit for bit.
    fn new(n: usize, base_frequency: f32, frequency: f32, offset: f32) -> Self {
        let coords: Vec<f32> =
            (0..n).map(|i| ((i as f32 + 0.5) / n as f32 * base_frequency) * frequency + offset).collect();
        let floors: Vec<i64> = coords.iter().map(|t| t.floor() as i64).collect();
        let first = floors[0];
        let last = floors[n - 1];
        Axis {
            first,
            points: (last - first + 2) as usize,
            cell: floors.iter().map(|&f| (f - first) as u32).collect(),
            frac: coords.iter().zip(&floors).map(|(&t, &f)| t - f as f32).collect(),
            fade: coords.iter().zip(&floors).map(|(&t, &f)| fade(t - f as f32)).collect(),
        }
    }

    /// The permutation index (0..=255) of relative lattice point `i`.
    fn wrapped(&self, i: usize) -> usize {
        ((self.first + i as i64) & 255) as usize
    }
}

/// One octave of one channel, prepared for a grid.
#[derive(Debug, Clone)]
struct Octave {
    amplitude: f32,
    axes: [Axis; 3],
    /// `perm[perm[X] + Y]` for every lattice point of the xy plane, row-major in y.
    hash_xy: Vec<u8>,
}

/// Scratch space for one thread, reused across slices.
#[derive(Debug, Default)]
pub struct Scratch {
    gxz: Vec<f32>,
    gyz: Vec<f32>,
    cz: Vec<f32>,
    a: Vec<f32>,
    b: Vec<f32>,
}

/// An [`Fbm`] prepared for an n^3 grid whose voxel `i` sits at `(i + 0.5) / n * base_frequency`
/// base wavelengths.
#[derive(Debug, Clone)]
pub struct GridFbm {
    n: usize,
    gradients: [[f32; 16]; 3],
    noise: ImprovedNoise,
    octaves: Vec<Octave>,
    ridges: Ridges,
}

impl GridFbm {
    /// Prepares `fbm` for a grid of `n` voxels per side.
    pub fn new(fbm: &Fbm, n: usize, base_frequency: f32) -> Self {
        let perm = fbm.noise().permutation_doubled();
        let mut frequency = 1.0f32;
        let mut amplitude = 1.0f32;
        let mut octaves = Vec::with_capacity(fbm.octaves());
        for offset in fbm.offsets() {
            let axes = [0, 1, 2].map(|a| Axis::new(n, base_frequency, frequency, offset[a]));
            let (x, y) = (&axes[0], &axes[1]);
            let mut hash_xy = Vec::with_capacity(x.points * y.points);
            for j in 0..y.points {
                for i in 0..x.points {
                    hash_xy.push(perm[perm[x.wrapped(i)] as usize + y.wrapped(j)]);
                }
            }
            octaves.push(Octave { amplitude, axes, hash_xy });
            frequency *= 2.0;
            amplitude *= fbm.gain();
        }
        GridFbm {
            n,
            gradients: gradient_components(),
            noise: fbm.noise().clone(),
            octaves,
            ridges: fbm.ridges(),
        }
    }

    /// Writes the octave sum over z-slice `z` into `out` (n * n values, x fastest), at `level`.
    pub fn slice(&self, z: usize, out: &mut [f32], scratch: &mut Scratch, level: Level) {
        let n = self.n;
        assert_eq!(out.len(), n * n, "a slice holds n^2 values");
        out.fill(0.0);
        let perm = self.noise.permutation_doubled();
        let [gx, gy, gz] = &self.gradients;
        for octave in &self.octaves {
            let [ax, ay, az] = &octave.axes;
            let (lx, ly) = (ax.points, ay.points);
            // Blend along z once per lattice point of the xy plane: the slab between lattice
            // planes Z and Z + 1 that holds this slice.
            let zc = az.cell[z] as usize;
            let (zf, w) = (az.frac[z], az.fade[z]);
            let (z0, z1) = (az.wrapped(zc), az.wrapped(zc + 1));
            scratch.gxz.resize(lx * ly, 0.0);
            scratch.gyz.resize(lx * ly, 0.0);
            scratch.cz.resize(lx * ly, 0.0);
            for (k, &h) in octave.hash_xy.iter().enumerate() {
                let g0 = (perm[h as usize + z0] & 15) as usize;
                let g1 = (perm[h as usize + z1] & 15) as usize;
                scratch.gxz[k] = gx[g0] + w * (gx[g1] - gx[g0]);
                scratch.gyz[k] = gy[g0] + w * (gy[g1] - gy[g0]);
                let (c0, c1) = (gz[g0] * zf, gz[g1] * (zf - 1.0));
                scratch.cz[k] = c0 + w * (c1 - c0);
            }
            // Padded so that the vector kernels' 16-wide windows stay inside.
            scratch.a.resize(lx + PAD, 0.0);
            scratch.b.resize(lx + PAD, 0.0);
            for (y, row) in out.chunks_exact_mut(n).enumerate() {
                let yc = ay.cell[y] as usize;
                fn plane(v: &[f32], row: usize, lx: usize) -> &[f32] {
                    &v[row * lx..(row + 1) * lx]
                }
                let rows = RowPair {
                    gxz: [plane(&scratch.gxz, yc, lx), plane(&scratch.gxz, yc + 1, lx)],
                    gyz: [plane(&scratch.gyz, yc, lx), plane(&scratch.gyz, yc + 1, lx)],
                    cz: [plane(&scratch.cz, yc, lx), plane(&scratch.cz, yc + 1, lx)],
                };
                blend_rows(level, rows, ay.frac[y], ay.fade[y], &mut scratch.a[..lx], &mut scratch.b[..lx]);
                accumulate_row(level, &scratch.a, &scratch.b, ax, (octave.amplitude, self.ridges), row);
            }
        }
    }
}

/// The z-blended lattice values of the two lattice rows (Y and Y + 1) around one voxel row.
#[derive(Debug, Clone, Copy)]
struct RowPair<'a> {
    gxz: [&'a [f32]; 2],
    gyz: [&'a [f32]; 2],
    cz: [&'a [f32]; 2],
}

kernel!(fn blend_rows => blend_rows_body(rows: RowPair<'_>, yf: f32, v: f32, a: &mut [f32], b: &mut [f32]));

/// The y blend for one row: `a` is the coefficient of (xf - i) and `b` the rest, per lattice x.
#[inline(always)]
fn blend_rows_body(rows: RowPair<'_>, yf: f32, v: f32, a: &mut [f32], b: &mut [f32]) {
    let len = a.len();
    let (gx0, gx1) = (&rows.gxz[0][..len], &rows.gxz[1][..len]);
    let (gy0, gy1) = (&rows.gyz[0][..len], &rows.gyz[1][..len]);
    let (c0, c1) = (&rows.cz[0][..len], &rows.cz[1][..len]);
    let b = &mut b[..len];
    let yf1 = yf - 1.0;
    for i in 0..len {
        a[i] = gx0[i] + v * (gx1[i] - gx0[i]);
        let r0 = gy0[i] * yf + c0[i];
        let r1 = gy1[i] * yf1 + c1[i];
        b[i] = r0 + v * (r1 - r0);
    }
}

/// Lattice values past the last point read by the vector kernels; `a` and `b` carry this padding.
const PAD: usize = 16;

/// The x blend for one row of voxels, added to `out` with the octave's amplitude:
/// `out[i] += amplitude (n0 + u (n1 - n0))` with `n0 = a[c] xf + b[c]`, `n1 = a[c+1] (xf - 1) + b[c+1]`.
///
/// The vector versions fetch `a[c]` with a permute instead of a gather: a voxel moves at most half
/// a cell along x (octaves stop at two voxels per wavelength), so the cells of 16 consecutive
/// voxels fit in one 16-wide window starting at the first voxel's cell.
fn accumulate_row(
    level: Level,
    a: &[f32],
    b: &[f32],
    axis: &Axis,
    (amplitude, ridges): (f32, Ridges),
    out: &mut [f32],
) {
    let n = out.len();
    let (cell, frac, fade) = (&axis.cell[..], &axis.frac[..], &axis.fade[..]);
    assert!(cell.len() >= n && frac.len() >= n && fade.len() >= n, "per-voxel tables cover the row");
    let done = match level {
        #[cfg(target_arch = "x86_64")]
        // SAFETY: the level is supported by this CPU (checked), and the kernel checks every index
        // it reads against the slices' lengths.
        Level::Avx512 if level.is_supported() => unsafe {
            x86::accumulate_avx512(a, b, cell, frac, fade, (amplitude, ridges), out)
        },
        #[cfg(target_arch = "x86_64")]
        // SAFETY: as above.
        Level::Avx2 if level.is_supported() => unsafe {
            x86::accumulate_avx2(a, b, cell, frac, fade, (amplitude, ridges), out)
        },
        _ => 0,
    };
    let tables = (&cell[done..n], &frac[done..n], &fade[done..n]);
    accumulate_scalar(a, b, tables, (amplitude, ridges), &mut out[done..]);
}

/// The reference form of [`accumulate_row`]; the vector kernels compute exactly these operations.
fn accumulate_scalar(
    a: &[f32],
    b: &[f32],
    (cell, frac, fade): (&[u32], &[f32], &[f32]),
    (amplitude, ridges): (f32, Ridges),
    out: &mut [f32],
) {
    for (i, o) in out.iter_mut().enumerate() {
        let c = cell[i] as usize;
        let xf = frac[i];
        let n0 = a[c] * xf + b[c];
        let n1 = a[c + 1] * (xf - 1.0) + b[c + 1];
        *o += amplitude * ridges.apply(n0 + fade[i] * (n1 - n0));
    }
}

#[cfg(target_arch = "x86_64")]
mod x86 {
    use std::arch::x86_64::*;

    use super::Ridges;

    /// Processes whole 16-voxel chunks from the start of the row and returns how many voxels it
    /// did; stops early at a chunk whose window would not fit (the caller finishes in scalar).
    #[target_feature(enable = "avx512f")]
    pub(super) fn accumulate_avx512(
        a: &[f32],
        b: &[f32],
        cell: &[u32],
        frac: &[f32],
        fade: &[f32],
        (amplitude, ridges): (f32, Ridges),
        out: &mut [f32],
    ) -> usize {
        const W: usize = 16;
        let len = a.len().min(b.len());
        let (amp, one, one_i) = (_mm512_set1_ps(amplitude), _mm512_set1_ps(1.0), _mm512_set1_epi32(1));
        let ridged = ridges.weight() != 0.0;
        let (keep, weight, two) =
            (_mm512_set1_ps(1.0 - ridges.weight()), _mm512_set1_ps(ridges.weight()), _mm512_set1_ps(2.0));
        let mut i = 0;
        while i + W <= out.len() {
            let base = cell[i] as usize;
            // The window a[base..base + W] must exist and hold every cell of the chunk and its
            // right neighbour.
            if base + W > len || (cell[i + W - 1] as usize) < base || cell[i + W - 1] as usize - base > W - 2
            {
                break;
            }
            // SAFETY: i + W <= out.len() <= cell/frac/fade lengths (asserted by the caller) and
            // base + W <= a.len(), b.len(), checked above; unaligned loads and stores.
            unsafe {
                let cells = _mm512_loadu_si512(cell.as_ptr().add(i).cast());
                let rel = _mm512_sub_epi32(cells, _mm512_set1_epi32(base as i32));
                let rel1 = _mm512_add_epi32(rel, one_i);
                let va = _mm512_loadu_ps(a.as_ptr().add(base));
                let vb = _mm512_loadu_ps(b.as_ptr().add(base));
                let (a0, a1) = (_mm512_permutexvar_ps(rel, va), _mm512_permutexvar_ps(rel1, va));
                let (b0, b1) = (_mm512_permutexvar_ps(rel, vb), _mm512_permutexvar_ps(rel1, vb));
                let xf = _mm512_loadu_ps(frac.as_ptr().add(i));
                let u = _mm512_loadu_ps(fade.as_ptr().add(i));
                let n0 = _mm512_add_ps(_mm512_mul_ps(a0, xf), b0);
                let n1 = _mm512_add_ps(_mm512_mul_ps(a1, _mm512_sub_ps(xf, one)), b1);
                let mut noise = _mm512_add_ps(n0, _mm512_mul_ps(u, _mm512_sub_ps(n1, n0)));
                if ridged {
                    // As `Ridges::apply`: v keep + (1 - |v| 2) r.
                    let ridge = _mm512_sub_ps(one, _mm512_mul_ps(_mm512_abs_ps(noise), two));
                    noise = _mm512_add_ps(_mm512_mul_ps(noise, keep), _mm512_mul_ps(ridge, weight));
                }
                let o = out.as_mut_ptr().add(i);
                _mm512_storeu_ps(o, _mm512_add_ps(_mm512_loadu_ps(o), _mm512_mul_ps(amp, noise)));
            }
            i += W;
        }
        i
    }

    /// [`accumulate_avx512`] with 8-wide vectors.
    #[target_feature(enable = "avx2")]
    pub(super) fn accumulate_avx2(
        a: &[f32],
        b: &[f32],
        cell: &[u32],
        frac: &[f32],
        fade: &[f32],
        (amplitude, ridges): (f32, Ridges),
        out: &mut [f32],
    ) -> usize {
        const W: usize = 8;
        let len = a.len().min(b.len());
        let (amp, one, one_i) = (_mm256_set1_ps(amplitude), _mm256_set1_ps(1.0), _mm256_set1_epi32(1));
        let ridged = ridges.weight() != 0.0;
        let (keep, weight, two) =
            (_mm256_set1_ps(1.0 - ridges.weight()), _mm256_set1_ps(ridges.weight()), _mm256_set1_ps(2.0));
        let sign = _mm256_set1_ps(-0.0);
        let mut i = 0;
        while i + W <= out.len() {
            let base = cell[i] as usize;
            if base + W > len || (cell[i + W - 1] as usize) < base || cell[i + W - 1] as usize - base > W - 2
            {
                break;
            }
            // SAFETY: as in `accumulate_avx512`.
            unsafe {
                let cells = _mm256_loadu_si256(cell.as_ptr().add(i).cast());
                let rel = _mm256_sub_epi32(cells, _mm256_set1_epi32(base as i32));
                let rel1 = _mm256_add_epi32(rel, one_i);
                let va = _mm256_loadu_ps(a.as_ptr().add(base));
                let vb = _mm256_loadu_ps(b.as_ptr().add(base));
                let (a0, a1) = (_mm256_permutevar8x32_ps(va, rel), _mm256_permutevar8x32_ps(va, rel1));
                let (b0, b1) = (_mm256_permutevar8x32_ps(vb, rel), _mm256_permutevar8x32_ps(vb, rel1));
                let xf = _mm256_loadu_ps(frac.as_ptr().add(i));
                let u = _mm256_loadu_ps(fade.as_ptr().add(i));
                let n0 = _mm256_add_ps(_mm256_mul_ps(a0, xf), b0);
                let n1 = _mm256_add_ps(_mm256_mul_ps(a1, _mm256_sub_ps(xf, one)), b1);
                let mut noise = _mm256_add_ps(n0, _mm256_mul_ps(u, _mm256_sub_ps(n1, n0)));
                if ridged {
                    // As `Ridges::apply`: v keep + (1 - |v| 2) r.
                    let abs = _mm256_andnot_ps(sign, noise);
                    let ridge = _mm256_sub_ps(one, _mm256_mul_ps(abs, two));
                    noise = _mm256_add_ps(_mm256_mul_ps(noise, keep), _mm256_mul_ps(ridge, weight));
                }
                let o = out.as_mut_ptr().add(i);
                _mm256_storeu_ps(o, _mm256_add_ps(_mm256_loadu_ps(o), _mm256_mul_ps(amp, noise)));
            }
            i += W;
        }
        i
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::gas::noise::{ImprovedNoise, SplitMix64};

    #[test]
    fn gradients_are_the_twelve_cube_edges() {
        let [gx, gy, gz] = gradient_components();
        for h in 0..16 {
            let g = [gx[h], gy[h], gz[h]];
            assert_eq!(g.iter().filter(|c| c.abs() == 1.0).count(), 2, "h {h}: {g:?}");
            assert_eq!(g.iter().filter(|c| **c == 0.0).count(), 1, "h {h}: {g:?}");
        }
    }

    fn reference_slice(fbm: &Fbm, n: usize, base: f32, z: usize) -> Vec<f32> {
        let coord = |i: usize| (i as f32 + 0.5) / n as f32 * base;
        (0..n * n).map(|k| fbm.sample([coord(k % n), coord(k / n), coord(z)])).collect()
    }

    #[test]
    fn matches_the_per_point_octave_sum() {
        let mut rng = SplitMix64::new(4);
        for &(n, base, octaves, gain) in
            &[(16usize, 2.0f32, 3usize, 0.5f32), (32, 3.0, 4, 0.5), (40, 5.0, 3, 0.8), (24, 1.0, 4, 1.0)]
        {
            let fbm = Fbm::new(rng.next_u64(), octaves).with_gain(gain);
            let grid = GridFbm::new(&fbm, n, base);
            let mut scratch = Scratch::default();
            let mut out = vec![0.0; n * n];
            for z in [0, n / 3, n - 1] {
                let expected = reference_slice(&fbm, n, base, z);
                grid.slice(z, &mut out, &mut scratch, Level::Scalar);
                let worst = out.iter().zip(&expected).map(|(a, b)| (a - b).abs()).fold(0.0, f32::max);
                assert!(worst < 2e-5, "n {n} base {base}: differs by {worst}");
            }
        }
    }

    #[test]
    fn every_simd_level_gives_identical_bits() {
        for ridges in [0.0, 0.3, 1.0] {
            let fbm = Fbm::new(99, 5).with_ridges(crate::gas::noise::Ridges::new(ridges));
            let n = 48;
            let grid = GridFbm::new(&fbm, n, 3.0);
            let mut scratch = Scratch::default();
            let mut scalar = vec![0.0; n * n];
            grid.slice(17, &mut scalar, &mut scratch, Level::Scalar);
            for level in crate::sys::simd::levels_under_test("every_simd_level_gives_identical_bits") {
                let mut out = vec![0.0; n * n];
                grid.slice(17, &mut out, &mut scratch, level);
                let same = out.iter().zip(&scalar).all(|(a, b)| a.to_bits() == b.to_bits());
                assert!(same, "{level:?} differs with ridges {ridges}");
            }
        }
    }

    #[test]
    fn negative_offsets_and_wrapping_lattices_work() {
        // Hand-made fields whose offsets are negative (so lattice coordinates are too, on both
        // sides of zero across the grid) or put lattice indices across the 255/256 wrap.
        let noise = ImprovedNoise::from_seed(8);
        let fields = [
            vec![[-3.3, -0.6, -255.2], [-0.25, -1.75, -7.5]],
            vec![[-1.0, 2.5, -0.125], [-300.4, -511.9, -1.0]],
            vec![[254.7, 255.2, 253.9], [1.5, 0.25, 255.75]],
        ];
        let n = 20;
        for offsets in fields {
            let fbm = Fbm::from_parts(noise.clone(), offsets.clone());
            let grid = GridFbm::new(&fbm, n, 4.0);
            for z in [0, 11, n - 1] {
                let expected = reference_slice(&fbm, n, 4.0, z);
                for level in
                    crate::sys::simd::levels_under_test("negative_offsets_and_wrapping_lattices_work")
                {
                    let mut out = vec![0.0; n * n];
                    grid.slice(z, &mut out, &mut Scratch::default(), level);
                    let worst = out.iter().zip(&expected).map(|(a, b)| (a - b).abs()).fold(0.0, f32::max);
                    assert!(worst < 2e-5, "offsets {offsets:?}, slice {z}, {level:?}: off by {worst}");
                }
            }
        }
    }
}

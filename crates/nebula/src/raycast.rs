//! The fast ray caster: compact storage, empty-space skipping, early termination, SIMD trilinear
//! sampling, and rays in tiles over all cores. [`crate::render::render`] is its reference.
//!
//! - **Storage.** Emission is quantised to 16 bits per channel with a scale per channel (the
//!   scales fold into the blending factors), half the memory of `f32`.
//! - **Empty space.** A grid of 8^3-voxel blocks marks those whose samples are exactly zero (every
//!   voxel their trilinear footprint touches is zero). A ray jumps over such a block to its first
//!   sample beyond it; the samples skipped would have added exactly nothing, so the image is
//!   unchanged.
//! - **Early termination.** A ray stops once its transmittance is below 1/8192: what it could
//!   still add across the rest of the cube is then under 7e-4 of full brightness in any scene
//!   with emission under 1, a fifth of an 8-bit level at exposure 1.
//! - **Sampling.** The eight corners are fetched as four pairs of neighbours along x and blended z,
//!   y, x with 256-bit vector instructions (AVX2, also used at the AVX-512 level: a 512-bit first
//!   stage measured no faster); position, cell and fractions are one 128-bit vector. The scalar
//!   version does the same operations in the same order, so every level gives the same image.

use glam::Vec3;
use rayon::prelude::*;

use crate::camera::RayGenerator;
use crate::error::Result;
use crate::params::{Camera, RenderParams};
use crate::progress::{Progress, Stage};
use crate::render::{Blend, Image, jitter_offset};
use crate::simd::{self, Level};
use crate::volume::{Emission, intersect_cube};

/// Blocks are 2^BLOCK_SHIFT voxels on a side.
const BLOCK_SHIFT: usize = 3;

/// A ray stops once its transmittance falls below this.
pub const TERMINATION: f32 = 1.0 / 8192.0;

/// An emission volume prepared for fast rendering.
///
/// Rows and slices are padded by one cache line: with power-of-two strides every slice of a
/// column maps to the same cache sets, and a ray marching through slices evicts its own data
/// (that alone made rendering several times slower).
#[derive(Clone)]
pub struct RenderVolume {
    size: usize,
    /// Voxels between rows (y) and between slices (z).
    stride_y: usize,
    stride_z: usize,
    voxels: Vec<[u16; 4]>,
    /// Per channel: the value of one quantisation step.
    scale: [f32; 4],
    blocks_per_axis: usize,
    /// Per block, x fastest: true where every sample inside is exactly zero.
    empty: Vec<bool>,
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
        let (_, stride_z) = Self::strides(size);
        (stride_z as u64).checked_mul(size as u64)?.checked_mul(8)
    }

    /// Row and slice strides in voxels: one cache line (eight voxels) of padding each.
    fn strides(size: usize) -> (usize, usize) {
        let stride_y = size + 8;
        (stride_y, stride_y * size + 8)
    }

    /// Quantises an emission volume: each channel to 16 bits of its own maximum.
    pub fn new(emission: &Emission) -> Result<Self> {
        let volume = &emission.0;
        let n = volume.size();
        let range = volume.channel_range();
        let scale = range.map(|(_, hi)| if hi > 0.0 { hi / 65535.0 } else { 1.0 });
        let inv = scale.map(|s| 1.0 / s);
        let (stride_y, stride_z) = Self::strides(n);
        let mut voxels = crate::alloc::filled(stride_z * n, [0u16; 4], "the render volume")?;
        voxels.par_chunks_mut(stride_z).zip(volume.voxels().par_chunks(n * n)).for_each(|(out, slice)| {
            for (out_row, row) in out.chunks_mut(stride_y).zip(slice.chunks_exact(n)) {
                for (q, v) in out_row.iter_mut().zip(row) {
                    // Values are >= 0 and at most the channel's maximum: adding a half and truncating
                    // (saturating) rounds to nearest.
                    *q = std::array::from_fn(|c| (v[c] * inv[c] + 0.5) as u16);
                }
            }
        });
        let blocks_per_axis = (n - 1).div_ceil(1 << BLOCK_SHIFT);
        let empty = empty_blocks(&voxels, n, stride_y, stride_z, blocks_per_axis);
        Ok(RenderVolume { size: n, stride_y, stride_z, voxels, scale, blocks_per_axis, empty })
    }

    /// Voxels per side.
    pub fn size(&self) -> usize {
        self.size
    }

    /// The fraction of blocks that are skipped as empty.
    pub fn empty_fraction(&self) -> f64 {
        self.empty.iter().filter(|&&e| e).count() as f64 / self.empty.len() as f64
    }

    #[inline]
    fn block_empty(&self, cell: [usize; 3]) -> bool {
        let b = self.blocks_per_axis;
        let [x, y, z] = cell.map(|c| c >> BLOCK_SHIFT);
        self.empty[x + b * (y + b * z)]
    }
}

/// The blocks whose samples are all exactly zero. Block b along an axis holds samples whose lower
/// corner lies in [8b, 8b + 8), which read voxels 8b..=8b + 8; so a non-zero voxel at i makes
/// block i >> 3 non-empty, and block (i >> 3) - 1 too when i is a multiple of 8. One pass over the
/// voxels, slice by slice in parallel.
fn empty_blocks(voxels: &[[u16; 4]], n: usize, stride_y: usize, stride_z: usize, blocks: usize) -> Vec<bool> {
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
                let row = &voxels[stride_y * y + stride_z * z..][..n];
                for (x, v) in row.iter().enumerate() {
                    if *v != [0; 4] {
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

/// Renders like [`crate::render::render`], fast, at the active SIMD level.
pub fn render(
    volume: &RenderVolume,
    camera: &Camera,
    params: &RenderParams,
    progress: &dyn Progress,
) -> Result<Image> {
    render_at(volume, camera, params, simd::active(), progress)
}

/// [`render`] at a given SIMD level (one the CPU supports; others fall back to scalar).
pub fn render_at(
    volume: &RenderVolume,
    camera: &Camera,
    params: &RenderParams,
    level: Level,
    progress: &dyn Progress,
) -> Result<Image> {
    params.validate()?;
    let rays = RayGenerator::new(camera, params.width, params.height)?;
    let (width, height) = (params.width as usize, params.height as usize);
    let mut pixels = crate::alloc::filled(width * height, [0.0f32; 4], "the image")?;
    let blend = Blend::for_step(params.step);
    let march = March {
        volume,
        step: params.step,
        colour: volume.scale.map(|s| s * blend.colour),
        alpha: volume.scale[3] * blend.alpha,
    };
    const BAND: usize = 8;
    progress.start(Stage::Render, height.div_ceil(BAND) as u64);
    pixels.par_chunks_mut(width * BAND).enumerate().for_each(|(band, rows)| {
        let rows_here = rows.len() / width;
        // Tiles of 8x8 pixels keep neighbouring rays, which read the same voxels, together.
        for tile_x in (0..width).step_by(BAND) {
            for r in 0..rows_here {
                let j = (band * BAND + r) as u32;
                for i in tile_x..(tile_x + BAND).min(width) {
                    let offset = if params.jitter { jitter_offset(i as u32, j) } else { 0.5 };
                    let ray = march.setup(rays.eye(), rays.direction(i as u32, j), offset);
                    rows[r * width + i] = ray.map_or([0.0; 4], |ray| march.ray(level, ray));
                }
            }
        }
        progress.advance(1);
    });
    progress.finish();
    Ok(Image { width: params.width, height: params.height, pixels })
}

struct March<'a> {
    volume: &'a RenderVolume,
    step: f32,
    /// Per channel: the blending factor times the quantisation step.
    colour: [f32; 4],
    alpha: f32,
}

impl March<'_> {
    /// Where a ray's samples lie, in grid coordinates; `None` when it misses the cube.
    fn setup(&self, origin: Vec3, dir: Vec3, offset: f32) -> Option<RaySetup> {
        let (t_near, t_far) = intersect_cube(origin, dir)?;
        let t0 = t_near.max(0.0);
        if !(t0 < t_far && t0.is_finite() && t_far.is_finite()) {
            return None;
        }
        let samples = sample_count(t_far - t0, self.step, offset);
        let half = self.volume.size as f32 * 0.5;
        // Grid coordinates, where voxel centres sit at integers, of the entry and of one step.
        let entry = origin + dir * t0;
        Some(RaySetup {
            g0: entry * half + Vec3::splat(half - 0.5),
            dg: dir * (self.step * half),
            offset,
            samples,
        })
    }

    /// Marches one ray.
    fn ray(&self, level: Level, ray: RaySetup) -> [f32; 4] {
        match level {
            #[cfg(target_arch = "x86_64")]
            // SAFETY: the level is supported by this CPU (checked).
            Level::Avx512 if level.is_supported() => unsafe { x86::march_avx512(self, ray) },
            #[cfg(target_arch = "x86_64")]
            // SAFETY: as above.
            Level::Avx2 if level.is_supported() => unsafe { x86::march_avx2(self, ray) },
            _ => march_body(self, ray.g0, ray.dg, ray.offset, ray.samples, trilinear_scalar),
        }
    }
}

/// One ray's samples: `samples` of them at grid positions g0 + (k + offset) dg.
#[derive(Debug, Clone, Copy)]
struct RaySetup {
    g0: Vec3,
    dg: Vec3,
    offset: f32,
    samples: u32,
}

/// How many k >= 0 have (k + offset) step < length.
pub(crate) fn sample_count(length: f32, step: f32, offset: f32) -> u32 {
    let mut k = ((length / step - offset).ceil().max(0.0)).min(u32::MAX as f32) as u32;
    while k > 0 && ((k - 1) as f32 + offset) * step >= length {
        k -= 1;
    }
    while ((k as f32 + offset) * step) < length {
        k += 1;
    }
    k
}

/// The voxel data a sample reads: the storage index of its lower corner and its fractions.
#[derive(Clone, Copy)]
struct Corner {
    base: usize,
    f: [f32; 3],
}

/// Marches one ray: `samples` samples at grid positions g0 + (k + offset) dg.
#[inline(always)]
fn march_body(
    march: &March,
    g0: Vec3,
    dg: Vec3,
    offset: f32,
    samples: u32,
    fetch: impl Fn(&RenderVolume, Corner) -> [f32; 4],
) -> [f32; 4] {
    let volume = march.volume;
    let n = volume.size;
    let max = (n - 1) as f32;
    let last = n - 2;
    let (sy, sz) = (volume.stride_y, volume.stride_z);
    let [cr, cg, cb, _] = march.colour;
    let alpha = march.alpha;
    let (mut r, mut g, mut b) = (0.0f32, 0.0f32, 0.0f32);
    let mut transmittance = 1.0f32;
    let mut k = 0u32;
    while k < samples {
        let t = k as f32 + offset;
        let (px, py, pz) = (
            (g0.x + dg.x * t).clamp(0.0, max),
            (g0.y + dg.y * t).clamp(0.0, max),
            (g0.z + dg.z * t).clamp(0.0, max),
        );
        // Clamped coordinates are >= 0, so truncation is the floor.
        let (ix, iy, iz) = ((px as usize).min(last), (py as usize).min(last), (pz as usize).min(last));
        if volume.block_empty([ix, iy, iz]) {
            k = next_sample_after_block(volume, [ix, iy, iz], g0, dg, offset, k);
            continue;
        }
        let corner =
            Corner { base: ix + sy * iy + sz * iz, f: [px - ix as f32, py - iy as f32, pz - iz as f32] };
        let v = fetch(volume, corner);
        r += transmittance * (cr * v[0]);
        g += transmittance * (cg * v[1]);
        b += transmittance * (cb * v[2]);
        // Capped at 1 so that very dense gas saturates instead of overshooting.
        transmittance -= transmittance * (alpha * v[3]).min(1.0);
        if transmittance < TERMINATION {
            break;
        }
        k += 1;
    }
    [r, g, b, 1.0 - transmittance]
}

/// The first sample index past the empty block holding `cell`, at least k + 1. Conservative:
/// it never passes a sample that lies outside the block.
fn next_sample_after_block(
    volume: &RenderVolume,
    cell: [usize; 3],
    g0: Vec3,
    dg: Vec3,
    offset: f32,
    k: u32,
) -> u32 {
    let n = volume.size;
    let mut exit = f32::INFINITY;
    for a in 0..3 {
        let block = cell[a] >> BLOCK_SHIFT;
        // Positions whose clamped cell lies in this block: [8b, 8b + 8), open-ended at the edges.
        let bound = if dg[a] > 0.0 {
            let hi = (block + 1) << BLOCK_SHIFT;
            if hi > n - 2 {
                continue;
            }
            hi as f32
        } else if dg[a] < 0.0 {
            let lo = block << BLOCK_SHIFT;
            if lo == 0 {
                continue;
            }
            lo as f32
        } else {
            continue;
        };
        exit = exit.min((bound - g0[a]) / dg[a] - offset);
    }
    // A sample index below exit - margin is inside the block by a safe margin.
    let next = (exit - 1e-3).ceil();
    if next.is_finite() && next > k as f32 {
        (next.min(u32::MAX as f32) as u32).max(k + 1)
    } else if exit.is_infinite() {
        u32::MAX
    } else {
        k + 1
    }
}

/// Trilinear sample in quantised units: z, then y, then x, as the vector versions do.
#[inline(always)]
fn trilinear_scalar(volume: &RenderVolume, at: Corner) -> [f32; 4] {
    let (sy, sz) = (volume.stride_y, volume.stride_z);
    let cell = &volume.voxels[at.base..at.base + sz + sy + 2];
    let v = |k: usize| cell[k].map(f32::from);
    let [fx, fy, fz] = at.f;
    let lerp =
        |a: [f32; 4], b: [f32; 4], t: f32| -> [f32; 4] { std::array::from_fn(|c| a[c] + t * (b[c] - a[c])) };
    // Rows (x, x+1) at (y, z), (y+1, z), (y, z+1), (y+1, z+1).
    let z0 = lerp(v(0), v(sz), fz);
    let z1 = lerp(v(1), v(sz + 1), fz);
    let z2 = lerp(v(sy), v(sy + sz), fz);
    let z3 = lerp(v(sy + 1), v(sy + sz + 1), fz);
    let y0 = lerp(z0, z2, fy);
    let y1 = lerp(z1, z3, fy);
    lerp(y0, y1, fx)
}

#[cfg(target_arch = "x86_64")]
mod x86 {
    //! The march loop with its per-sample arithmetic in vector registers: position, clamp, cell
    //! and fractions in one 128-bit vector, the trilinear blend in 256- or 512-bit vectors, the
    //! colour in a 128-bit accumulator. Same operations, same order as `march_body`.

    use std::arch::x86_64::*;

    use super::{BLOCK_SHIFT, March, RaySetup, RenderVolume, TERMINATION, next_sample_after_block};

    /// The four 16-byte rows (voxels x and x + 1) of a sample's 2x2x2 neighbourhood, at offsets
    /// 0, sy, sz and sy + sz from `base`; one bounds check for all.
    #[inline(always)]
    fn rows(volume: &RenderVolume, base: usize) -> [__m128i; 4] {
        let (sy, sz) = (volume.stride_y, volume.stride_z);
        let cell = &volume.voxels[base..base + sz + sy + 2];
        let p = cell.as_ptr();
        // SAFETY: each row is two [u16; 4] (16 bytes) at an offset whose pair lies inside
        // `cell`, checked by the slice above; unaligned loads.
        unsafe {
            [
                _mm_loadu_si128(p.cast()),
                _mm_loadu_si128(p.add(sy).cast()),
                _mm_loadu_si128(p.add(sz).cast()),
                _mm_loadu_si128(p.add(sy + sz).cast()),
            ]
        }
    }

    /// Trilinear blend with 256-bit vectors; `f` holds (fx, fy, fz, _).
    #[inline]
    #[target_feature(enable = "avx2")]
    fn trilinear_avx2(volume: &RenderVolume, base: usize, f: __m128) -> __m128 {
        let [a, b, c, d] = rows(volume, base);
        let widen = |raw| _mm256_cvtepi32_ps(_mm256_cvtepu16_epi32(raw));
        let (r00, r10, r01, r11) = (widen(a), widen(b), widen(c), widen(d));
        let fz = _mm256_broadcastss_ps(_mm_permute_ps::<0b10_10_10_10>(f));
        let fy = _mm256_broadcastss_ps(_mm_permute_ps::<0b01_01_01_01>(f));
        let y0 = _mm256_add_ps(r00, _mm256_mul_ps(fz, _mm256_sub_ps(r01, r00)));
        let y1 = _mm256_add_ps(r10, _mm256_mul_ps(fz, _mm256_sub_ps(r11, r10)));
        let x = _mm256_add_ps(y0, _mm256_mul_ps(fy, _mm256_sub_ps(y1, y0)));
        let (lo, hi) = (_mm256_castps256_ps128(x), _mm256_extractf128_ps::<1>(x));
        let fx = _mm_permute_ps::<0>(f);
        _mm_add_ps(lo, _mm_mul_ps(fx, _mm_sub_ps(hi, lo)))
    }

    /// The loop of `march_body`, vectorised, sampling with `fetch`.
    #[inline(always)]
    fn march(
        march: &March,
        ray: RaySetup,
        fetch: impl Fn(&RenderVolume, usize, __m128) -> __m128,
    ) -> [f32; 4] {
        let volume = march.volume;
        let n = volume.size;
        let (sy, sz) = (volume.stride_y, volume.stride_z);
        let blocks = volume.blocks_per_axis;
        let RaySetup { g0, dg, offset, samples } = ray;
        // SAFETY (all intrinsics below): SSE4.1 is part of every level this is compiled for.
        unsafe {
            let g0v = _mm_setr_ps(g0.x, g0.y, g0.z, 0.0);
            let dgv = _mm_setr_ps(dg.x, dg.y, dg.z, 0.0);
            let maxv = _mm_set1_ps((n - 1) as f32);
            let lastv = _mm_set1_epi32((n - 2) as i32);
            let colour_factor = _mm_setr_ps(march.colour[0], march.colour[1], march.colour[2], 0.0);
            let mut colour = _mm_setzero_ps();
            let mut transmittance = 1.0f32;
            let mut k = 0u32;
            while k < samples {
                let t = _mm_set1_ps(k as f32 + offset);
                let p = _mm_min_ps(_mm_max_ps(_mm_add_ps(g0v, _mm_mul_ps(dgv, t)), _mm_setzero_ps()), maxv);
                // Clamped coordinates are >= 0, so truncation is the floor.
                let cell = _mm_min_epi32(_mm_cvttps_epi32(p), lastv);
                let (ix, iy, iz) = (
                    _mm_cvtsi128_si32(cell) as usize,
                    _mm_extract_epi32::<1>(cell) as usize,
                    _mm_extract_epi32::<2>(cell) as usize,
                );
                let block =
                    (ix >> BLOCK_SHIFT) + blocks * ((iy >> BLOCK_SHIFT) + blocks * (iz >> BLOCK_SHIFT));
                if volume.empty[block] {
                    k = next_sample_after_block(volume, [ix, iy, iz], g0, dg, offset, k);
                    continue;
                }
                k += 1;
                let f = _mm_sub_ps(p, _mm_cvtepi32_ps(cell));
                let v = fetch(volume, ix + sy * iy + sz * iz, f);
                colour =
                    _mm_add_ps(colour, _mm_mul_ps(_mm_set1_ps(transmittance), _mm_mul_ps(colour_factor, v)));
                let a = (march.alpha * _mm_cvtss_f32(_mm_permute_ps::<0b11_11_11_11>(v))).min(1.0);
                transmittance -= transmittance * a;
                if transmittance < TERMINATION {
                    break;
                }
            }
            let mut out = [0.0f32; 4];
            _mm_storeu_ps(out.as_mut_ptr(), colour);
            out[3] = 1.0 - transmittance;
            out
        }
    }

    #[target_feature(enable = "avx2,fma")]
    pub(super) fn march_avx2(m: &March, ray: RaySetup) -> [f32; 4] {
        march(m, ray, |v, base, f| trilinear_avx2(v, base, f))
    }

    #[target_feature(enable = "avx512f,avx512dq,avx2,fma")]
    pub(super) fn march_avx512(m: &March, ray: RaySetup) -> [f32; 4] {
        // A 512-bit first stage (two rows per vector) measured no faster: the same kernel, with
        // AVX-512's encodings and registers.
        march(m, ray, |v, base, f| trilinear_avx2(v, base, f))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::compare::psnr_u8;
    use crate::params::Preset;
    use crate::progress::Silent;
    use crate::volume::Volume;

    fn scene(size: usize) -> Emission {
        let gas =
            crate::generate(&crate::GasParams { size, ..crate::GasParams::default() }, &Silent).unwrap();
        crate::bake(&gas, &crate::EmissionParams::default(), &Silent).unwrap()
    }

    fn to8(image: &Image, preset: Preset) -> Vec<u8> {
        crate::tonemap::to_rgb8(image, &preset.tone_params())
    }

    #[test]
    fn sample_counts_follow_the_midpoint_rule() {
        assert_eq!(sample_count(2.0, 0.01, 0.5), 200);
        assert_eq!(sample_count(1.0045, 0.01, 0.5), 100);
        assert_eq!(sample_count(1.0055, 0.01, 0.5), 101);
        assert_eq!(sample_count(0.004, 0.01, 0.5), 0);
        assert_eq!(sample_count(0.0051, 0.01, 0.5), 1);
    }

    #[test]
    fn matches_the_reference_renderer() {
        let emission = scene(48);
        let fast_volume = RenderVolume::new(&emission).unwrap();
        assert!(fast_volume.empty_fraction() > 0.1, "the faded corners should be skipped");
        for preset in Preset::ALL {
            let params = RenderParams { width: 96, height: 72, ..preset.render_params() };
            for camera in [Camera::default(), Camera { eye: Vec3::new(0.1, 0.05, 0.2), ..Camera::default() }]
            {
                let reference = crate::render::render(&emission, &camera, &params, &Silent).unwrap();
                let fast = render(&fast_volume, &camera, &params, &Silent).unwrap();
                let psnr = psnr_u8(&to8(&reference, preset), &to8(&fast, preset));
                assert!(psnr >= 45.0, "{preset:?} from {}: {psnr:.1} dB", camera.eye);
                let worst = reference
                    .pixels
                    .iter()
                    .zip(&fast.pixels)
                    .flat_map(|(a, b)| a.iter().zip(b).map(|(x, y)| (x - y).abs()))
                    .fold(0.0f32, f32::max);
                assert!(worst < 2e-3, "{preset:?}: largest difference {worst}");
            }
        }
    }

    #[test]
    fn every_simd_level_gives_the_same_image() {
        let volume = RenderVolume::new(&scene(32)).unwrap();
        let params = RenderParams { width: 64, height: 48, ..Preset::Default.render_params() };
        let scalar = render_at(&volume, &Camera::default(), &params, Level::Scalar, &Silent).unwrap();
        for level in Level::ALL.into_iter().filter(|l| l.is_supported()) {
            let image = render_at(&volume, &Camera::default(), &params, level, &Silent).unwrap();
            assert_eq!(image, scalar, "{level:?}");
        }
    }

    #[test]
    fn skipping_empty_blocks_changes_nothing() {
        // A volume that is empty but for one small lit cube: most blocks are skipped, and the
        // image must equal the reference's to within quantisation.
        let n = 40;
        let mut volume = Volume::try_zeroed(n).unwrap();
        for z in 17..23 {
            for y in 9..14 {
                for x in 25..31 {
                    let i = volume.index(x, y, z);
                    volume.voxels_mut()[i] = [0.8, 0.4, 0.2, 0.3];
                }
            }
        }
        let emission = Emission(volume);
        let fast_volume = RenderVolume::new(&emission).unwrap();
        assert!(fast_volume.empty_fraction() > 0.8);
        let params = RenderParams { width: 80, height: 60, ..Preset::Thesis.render_params() };
        for eye in [Vec3::new(2.0, 1.0, 2.5), Vec3::new(-3.0, 0.2, 0.1), Vec3::new(0.3, 0.3, 0.3)] {
            let camera = Camera { eye, fov_y_degrees: 60.0, ..Camera::default() };
            let reference = crate::render::render(&emission, &camera, &params, &Silent).unwrap();
            let fast = render(&fast_volume, &camera, &params, &Silent).unwrap();
            for (a, b) in reference.pixels.iter().zip(&fast.pixels) {
                for c in 0..4 {
                    assert!((a[c] - b[c]).abs() < 1e-4, "from {eye}: {a:?} vs {b:?}");
                }
            }
        }
    }

    #[test]
    fn empty_blocks_are_exactly_those_with_nothing_to_read() {
        // The straightforward definition: every voxel a block's samples read is zero.
        let emission = scene(37);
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
    fn dense_gas_terminates_rays_without_changing_them() {
        let n = 16;
        let emission = Emission(Volume::from_voxels(n, vec![[0.5, 0.5, 0.5, 40.0]; n * n * n]).unwrap());
        let volume = RenderVolume::new(&emission).unwrap();
        let params = RenderParams { width: 8, height: 6, ..Preset::Thesis.render_params() };
        let reference = crate::render::render(&emission, &Camera::default(), &params, &Silent).unwrap();
        let fast = render(&volume, &Camera::default(), &params, &Silent).unwrap();
        for (a, b) in reference.pixels.iter().zip(&fast.pixels) {
            for c in 0..4 {
                assert!((a[c] - b[c]).abs() < 1e-3, "{a:?} vs {b:?}");
            }
        }
    }
}

//! The march loop in vector registers, for a tile's rays together: each ray a batch of samples
//! further in turn, the batch's positions, clamps, cells, fractions and block indices in 256-bit
//! lanes (one sample a lane), each sample's trilinear blend in 256-bit vectors, the colour in a
//! 128-bit accumulator. Same operations, same order as `march_body`, ray by ray.

use std::arch::x86_64::*;

use super::march::{March, RaySetup, TERMINATION, next_sample_after_block};
use super::storage::{BLOCK_SHIFT, RenderVolume};

/// The four 16-byte rows (voxels x and x + 1) of a sample's 2x2x2 neighbourhood, at offsets
/// 0, sy, sz and sy + sz from `base`. Unchecked: with the empty map's, these bounds checks were
/// 15 % of the caster's instructions (callgrind), and [`addresses`] already keeps every cell
/// inside.
///
/// # Safety
/// `base` is the storage index of a cell whose coordinates are all at most `size - 2`, as
/// [`addresses`] clamps them: its farthest row, at `base + sy + sz`, then ends inside the volume.
#[inline(always)]
unsafe fn rows(volume: &RenderVolume, base: usize) -> [__m128i; 4] {
    let (sy, sz) = (volume.stride_y, volume.stride_z);
    debug_assert!(base + sz + sy + 2 <= volume.voxels.len(), "a sample's corners lie inside the volume");
    // SAFETY: each row is two [u16; 4] (16 bytes) at an offset from `base` of at most sy + sz,
    // inside the volume (the caller's promise); unaligned loads.
    unsafe {
        let p = volume.voxels.as_ptr().add(base);
        [
            _mm_loadu_si128(p.cast()),
            _mm_loadu_si128(p.add(sy).cast()),
            _mm_loadu_si128(p.add(sz).cast()),
            _mm_loadu_si128(p.add(sy + sz).cast()),
        ]
    }
}

/// Trilinear blend with 256-bit vectors, with the fractions (fx, fy, fz).
///
/// # Safety
/// As [`rows`]: `base` is a cell's whose coordinates are all at most `size - 2`.
#[inline]
#[target_feature(enable = "avx2")]
unsafe fn trilinear_avx2(volume: &RenderVolume, base: usize, [fx, fy, fz]: [f32; 3]) -> __m128 {
    // SAFETY: the caller's promise.
    let [a, b, c, d] = unsafe { rows(volume, base) };
    let widen = |raw| _mm256_cvtepi32_ps(_mm256_cvtepu16_epi32(raw));
    let (r00, r10, r01, r11) = (widen(a), widen(b), widen(c), widen(d));
    let (fz, fy) = (_mm256_set1_ps(fz), _mm256_set1_ps(fy));
    let y0 = _mm256_add_ps(r00, _mm256_mul_ps(fz, _mm256_sub_ps(r01, r00)));
    let y1 = _mm256_add_ps(r10, _mm256_mul_ps(fz, _mm256_sub_ps(r11, r10)));
    let x = _mm256_add_ps(y0, _mm256_mul_ps(fy, _mm256_sub_ps(y1, y0)));
    let (lo, hi) = (_mm256_castps256_ps128(x), _mm256_extractf128_ps::<1>(x));
    _mm_add_ps(lo, _mm_mul_ps(_mm_set1_ps(fx), _mm_sub_ps(hi, lo)))
}

/// The addressing of a batch of [`BATCH`] samples, in lanes: per sample its grid position, its
/// cell, its fractions and its empty-block index. The same operations, lane by lane, as
/// `march_body`'s position, clamp and truncation of one sample.
///
/// Every cell coordinate is in 0..=size - 2 (volumes have at least two voxels a side), whatever
/// the ray: positions clamp to [0, size - 1], a NaN to 0 (`max_ps` returns its second operand),
/// and cells to size - 2. The unchecked reads of the rows and the empty map rely on it.
struct Addresses {
    p: [[f32; BATCH]; 3],
    cell: [[i32; BATCH]; 3],
    f: [[f32; BATCH]; 3],
    block: [i32; BATCH],
}

/// `DetailField::sample` of the batch's samples at grid positions `p`, lane by lane with the same
/// operations: q = (p + 1/2) texels per voxel, the corners wrapped, blended along z, y, x. The
/// eight corners are gathered.
#[inline]
#[target_feature(enable = "avx2")]
fn detail_lanes(p: &[[f32; BATCH]; 3], texels_per_voxel: f32) -> [f32; BATCH] {
    use crate::render::detail::{DetailField, TEXELS, WRAP_FLOOR};
    let texels = DetailField::shared().texels();
    assert_eq!(texels.len(), TEXELS.pow(3), "the texture holds TEXELS^3 texels");
    let mask = _mm256_set1_epi32(TEXELS as i32 - 1);
    let mut corner = [[_mm256_setzero_si256(); 2]; 3];
    let mut fraction = [_mm256_setzero_ps(); 3];
    for a in 0..3 {
        // SAFETY: the load reads BATCH (eight) lanes of an array of BATCH.
        let pa = unsafe { _mm256_loadu_ps(p[a].as_ptr()) };
        let q = _mm256_mul_ps(_mm256_add_ps(pa, _mm256_set1_ps(0.5)), _mm256_set1_ps(texels_per_voxel));
        let g = _mm256_max_ps(
            _mm256_add_ps(_mm256_sub_ps(q, _mm256_set1_ps(0.5)), _mm256_set1_ps(WRAP_FLOOR)),
            _mm256_setzero_ps(),
        );
        let floor = _mm256_cvttps_epi32(g);
        fraction[a] = _mm256_sub_ps(g, _mm256_cvtepi32_ps(floor));
        let c0 = _mm256_and_si256(floor, mask);
        corner[a] = [c0, _mm256_and_si256(_mm256_add_epi32(c0, _mm256_set1_epi32(1)), mask)];
    }
    let at = |x: usize, y: usize, z: usize| {
        let index = _mm256_add_epi32(
            corner[0][x],
            _mm256_add_epi32(_mm256_slli_epi32::<6>(corner[1][y]), _mm256_slli_epi32::<12>(corner[2][z])),
        );
        // SAFETY: every index is x + 64 (y + 64 z) with x, y and z masked to 0..64, inside the
        // TEXELS^3 texels (asserted above).
        unsafe { _mm256_i32gather_ps::<4>(texels.as_ptr(), index) }
    };
    let lerp = |a: __m256, b: __m256, f: __m256| _mm256_add_ps(a, _mm256_mul_ps(f, _mm256_sub_ps(b, a)));
    let [fx, fy, fz] = fraction;
    let r00 = lerp(at(0, 0, 0), at(0, 0, 1), fz);
    let r10 = lerp(at(1, 0, 0), at(1, 0, 1), fz);
    let r01 = lerp(at(0, 1, 0), at(0, 1, 1), fz);
    let r11 = lerp(at(1, 1, 0), at(1, 1, 1), fz);
    let d = lerp(lerp(r00, r01, fy), lerp(r10, r11, fy), fx);
    let mut out = [0.0f32; BATCH];
    // SAFETY: the store writes BATCH lanes into an array of BATCH.
    unsafe { _mm256_storeu_ps(out.as_mut_ptr(), d) };
    out
}

/// [`Addresses`] of samples k..k + BATCH of a ray at g0 + (k + offset) dg.
#[inline]
#[target_feature(enable = "avx2")]
fn addresses(g0: [f32; 3], dg: [f32; 3], k: u32, offset: f32, n: usize, blocks: usize) -> Addresses {
    let lanes = _mm256_add_epi32(_mm256_set1_epi32(k as i32), _mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7));
    let t = _mm256_add_ps(_mm256_cvtepi32_ps(lanes), _mm256_set1_ps(offset));
    let (max, last) = (_mm256_set1_ps((n - 1) as f32), _mm256_set1_epi32((n - 2) as i32));
    let mut out =
        Addresses { p: [[0.0; BATCH]; 3], cell: [[0; BATCH]; 3], f: [[0.0; BATCH]; 3], block: [0; BATCH] };
    let mut cells = [_mm256_setzero_si256(); 3];
    for a in 0..3 {
        let along = _mm256_add_ps(_mm256_set1_ps(g0[a]), _mm256_mul_ps(_mm256_set1_ps(dg[a]), t));
        let p = _mm256_min_ps(_mm256_max_ps(along, _mm256_setzero_ps()), max);
        // Clamped coordinates are >= 0, so truncation is the floor.
        let cell = _mm256_min_epi32(_mm256_cvttps_epi32(p), last);
        let f = _mm256_sub_ps(p, _mm256_cvtepi32_ps(cell));
        // SAFETY: each store writes BATCH (eight) lanes into an array of BATCH.
        unsafe {
            _mm256_storeu_ps(out.p[a].as_mut_ptr(), p);
            _mm256_storeu_si256(out.cell[a].as_mut_ptr().cast(), cell);
            _mm256_storeu_ps(out.f[a].as_mut_ptr(), f);
        }
        cells[a] = _mm256_srli_epi32::<{ BLOCK_SHIFT as i32 }>(cell);
    }
    let b = _mm256_set1_epi32(blocks as i32);
    let block = _mm256_add_epi32(
        cells[0],
        _mm256_mullo_epi32(b, _mm256_add_epi32(cells[1], _mm256_mullo_epi32(b, cells[2]))),
    );
    // SAFETY: as above.
    unsafe { _mm256_storeu_si256(out.block.as_mut_ptr().cast(), block) };
    out
}

/// `march::depth_scalar` in one vector: the eight corners' depths as four pairs of neighbours
/// along x, blended z, y, x with the same operations in the same order.
#[inline(always)]
fn depth_sse(depths: &[u16], volume: &RenderVolume, base: usize, f: __m128) -> f32 {
    let (sy, sz) = (volume.stride_y, volume.stride_z);
    let cell = &depths[base..base + sz + sy + 2];
    let p = cell.as_ptr();
    // SAFETY: each pair is two u16 at an offset whose pair lies inside `cell`, checked by the
    // slice above; unaligned reads. SSE4.1 and AVX2 are part of every level this is compiled for.
    unsafe {
        let pair = |offset: usize| p.add(offset).cast::<i32>().read_unaligned();
        let raw = _mm_setr_epi32(pair(0), pair(sy), pair(sz), pair(sy + sz));
        // (v0, v1, v_sy, v_sy+1) and (v_sz, v_sz+1, v_sy+sz, v_sy+sz+1).
        let widened = _mm256_cvtepi32_ps(_mm256_cvtepu16_epi32(raw));
        let (near, far) = (_mm256_castps256_ps128(widened), _mm256_extractf128_ps::<1>(widened));
        let fz = _mm_permute_ps::<0b10_10_10_10>(f);
        let z = _mm_add_ps(near, _mm_mul_ps(fz, _mm_sub_ps(far, near)));
        // (z0, z1) against (z2, z3) along y, then the pair along x.
        let fy = _mm_permute_ps::<0b01_01_01_01>(f);
        let y = _mm_add_ps(z, _mm_mul_ps(fy, _mm_sub_ps(_mm_movehl_ps(z, z), z)));
        let fx = _mm_permute_ps::<0>(f);
        let x = _mm_add_ps(y, _mm_mul_ps(fx, _mm_sub_ps(_mm_permute_ps::<0b01_01_01_01>(y), y)));
        _mm_cvtss_f32(x)
    }
}

/// Samples fetched ahead of the blend, in a batch.
const BATCH: usize = 8;

/// One ray of a tile being marched: where its samples lie and what it has gathered so far.
pub(super) struct TileRay {
    setup: RaySetup,
    /// The next sample's index.
    k: u32,
    evaluated: u32,
    colour: __m128,
    /// Per channel, then the image's.
    transmittance: __m128,
    done: bool,
}

impl TileRay {
    pub(super) fn new(setup: RaySetup) -> Self {
        // SAFETY: SSE is part of the x86-64 baseline.
        unsafe {
            TileRay {
                setup,
                k: 0,
                evaluated: 0,
                colour: _mm_setzero_ps(),
                transmittance: _mm_set1_ps(1.0),
                done: setup.samples == 0,
            }
        }
    }

    /// The pixel and the samples evaluated, once done.
    pub(super) fn result(&self) -> ([f32; 4], u32) {
        let (mut out, mut transmittance) = ([0.0f32; 4], [0.0f32; 4]);
        // SAFETY: SSE is part of the x86-64 baseline.
        unsafe {
            _mm_storeu_ps(out.as_mut_ptr(), self.colour);
            _mm_storeu_ps(transmittance.as_mut_ptr(), self.transmittance);
        }
        out[3] = 1.0 - transmittance[3];
        (out, self.evaluated)
    }
}

/// The loop of `march_body`, vectorised, for a tile's rays at once: each
/// ray in turn goes one batch further, so that the tile's rays read the same part of the volume
/// while it is in cache, and the rays' independent work overlaps. Every ray computes what it
/// would alone, in the same order. `SHADES` is `march.shades()`: a loop of its own without the
/// shading keeps the values it carries in registers.
#[inline(always)]
fn march_tile<const SHADES: bool>(march: &March, rays: &mut [TileRay]) {
    let mut active = rays.iter().filter(|r| !r.done).count();
    while active > 0 {
        for ray in rays.iter_mut().filter(|r| !r.done) {
            advance::<SHADES>(march, ray);
            active -= usize::from(ray.done);
        }
    }
}

/// One batch of a ray: up to [`BATCH`] samples fetched (and shaded) first, each depending only on
/// its index, so that their loads and blends overlap (a sample in an empty block ends the
/// batch); then blended front to back, in order, the one part carried from sample to sample.
#[inline(always)]
fn advance<const SHADES: bool>(march: &March, ray: &mut TileRay) {
    let volume = march.volume;
    let n = volume.size;
    let (sy, sz) = (volume.stride_y, volume.stride_z);
    let blocks = volume.blocks_per_axis;
    debug_assert_eq!(volume.empty.len(), blocks.pow(3), "one flag a block");
    let RaySetup { g0, dg, offset, samples } = ray.setup;
    let k = ray.k;
    // SAFETY (all intrinsics below): AVX2 is part of every level this is compiled for.
    unsafe {
        let at = addresses(g0.to_array(), dg.to_array(), k, offset, n, blocks);
        // The detail values of the batch's samples, in lanes, where the look has detail.
        let detail = match march.detail {
            Some((_, texels_per_voxel)) if SHADES => detail_lanes(&at.p, texels_per_voxel),
            _ => [0.0; BATCH],
        };
        let mut fetched = [_mm_setzero_ps(); BATCH];
        let mut count = 0;
        let mut resume = None;
        let todo = (samples - k).min(BATCH as u32) as usize;
        while count < todo {
            let i = count;
            let [ix, iy, iz] = [0, 1, 2].map(|a| at.cell[a][i] as usize);
            // SAFETY: `addresses` clamps every cell coordinate to 0..=size - 2, so the block is
            // one of the map's, and the cell's rows lie inside the volume (`rows`).
            if *volume.empty.get_unchecked(at.block[i] as usize) {
                resume = Some(next_sample_after_block(volume, [ix, iy, iz], g0, dg, offset, k + i as u32));
                break;
            }
            let f = [at.f[0][i], at.f[1][i], at.f[2][i]];
            let base = ix + sy * iy + sz * iz;
            // SAFETY: as above, the cell's coordinates are at most size - 2.
            let mut v = trilinear_avx2(volume, base, f);
            if SHADES {
                let mut raw = [0.0f32; 4];
                _mm_storeu_ps(raw.as_mut_ptr(), v);
                let f = _mm_setr_ps(f[0], f[1], f[2], 0.0);
                let depth = |depths: &[u16]| depth_sse(depths, volume, base, f);
                let factors = march.detail.map(|(m, _)| m.factors_of(detail[i]));
                let shaded = march.shade_with(raw, depth, factors);
                v = _mm_setr_ps(shaded[0], shaded[1], shaded[2], shaded[3]);
            }
            fetched[count] = v;
            count += 1;
        }
        let colour_factor = _mm_setr_ps(march.colour[0], march.colour[1], march.colour[2], 0.0);
        let alpha = _mm_loadu_ps(march.alpha.as_ptr());
        let (one, termination) = (_mm_set1_ps(1.0), _mm_set1_ps(TERMINATION));
        let (mut colour, mut transmittance) = (ray.colour, ray.transmittance);
        for &v in &fetched[..count] {
            ray.evaluated += 1;
            colour = _mm_add_ps(colour, _mm_mul_ps(transmittance, _mm_mul_ps(colour_factor, v)));
            // `min` as the scalar loop's: 1 where the product is not below it (or is NaN).
            let a = _mm_min_ps(_mm_mul_ps(alpha, _mm_permute_ps::<0b11_11_11_11>(v)), one);
            transmittance = _mm_sub_ps(transmittance, _mm_mul_ps(transmittance, a));
            if _mm_movemask_ps(_mm_cmplt_ps(transmittance, termination)) == 0b1111 {
                ray.done = true;
                break;
            }
        }
        (ray.colour, ray.transmittance) = (colour, transmittance);
        ray.k = resume.unwrap_or(k + count as u32);
        ray.done |= ray.k >= samples;
    }
}

#[target_feature(enable = "avx2,fma")]
pub(super) fn march_avx2(m: &March, rays: &mut [TileRay]) {
    if m.shades() { march_tile::<true>(m, rays) } else { march_tile::<false>(m, rays) }
}

#[target_feature(enable = "avx512f,avx512dq,avx2,fma")]
pub(super) fn march_avx512(m: &March, rays: &mut [TileRay]) {
    // A 512-bit first stage (two rows per vector) measured no faster: the same kernel, with
    // AVX-512's encodings and registers.
    if m.shades() { march_tile::<true>(m, rays) } else { march_tile::<false>(m, rays) }
}

//! The march loop with its per-sample arithmetic in vector registers: position, clamp, cell
//! and fractions in one 128-bit vector, the trilinear blend in 256- or 512-bit vectors, the
//! colour in a 128-bit accumulator. Same operations, same order as `march_body`.

use std::arch::x86_64::*;

use super::march::{March, RaySetup, TERMINATION, next_sample_after_block};
use super::storage::{BLOCK_SHIFT, RenderVolume};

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

/// The loop of `march_body`, vectorised, sampling with `fetch`.
#[inline(always)]
fn march(
    march: &March,
    ray: RaySetup,
    fetch: impl Fn(&RenderVolume, usize, __m128) -> __m128,
) -> ([f32; 4], u32) {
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
        let mut evaluated = 0u32;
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
            let block = (ix >> BLOCK_SHIFT) + blocks * ((iy >> BLOCK_SHIFT) + blocks * (iz >> BLOCK_SHIFT));
            if volume.empty[block] {
                k = next_sample_after_block(volume, [ix, iy, iz], g0, dg, offset, k);
                continue;
            }
            k += 1;
            evaluated += 1;
            let f = _mm_sub_ps(p, _mm_cvtepi32_ps(cell));
            let base = ix + sy * iy + sz * iz;
            let mut v = fetch(volume, base, f);
            if march.shades() {
                let (mut g, mut fetched) = ([0.0f32; 4], [0.0f32; 4]);
                _mm_storeu_ps(g.as_mut_ptr(), p);
                _mm_storeu_ps(fetched.as_mut_ptr(), v);
                let depth = |depths: &[u16]| depth_sse(depths, volume, base, f);
                let shaded = march.shade(fetched, depth, [g[0], g[1], g[2]]);
                v = _mm_setr_ps(shaded[0], shaded[1], shaded[2], shaded[3]);
            }
            colour = _mm_add_ps(colour, _mm_mul_ps(_mm_set1_ps(transmittance), _mm_mul_ps(colour_factor, v)));
            let a = (march.alpha * _mm_cvtss_f32(_mm_permute_ps::<0b11_11_11_11>(v))).min(1.0);
            transmittance -= transmittance * a;
            if transmittance < TERMINATION {
                break;
            }
        }
        let mut out = [0.0f32; 4];
        _mm_storeu_ps(out.as_mut_ptr(), colour);
        out[3] = 1.0 - transmittance;
        (out, evaluated)
    }
}

#[target_feature(enable = "avx2,fma")]
pub(super) fn march_avx2(m: &March, ray: RaySetup) -> ([f32; 4], u32) {
    march(m, ray, |v, base, f| trilinear_avx2(v, base, f))
}

#[target_feature(enable = "avx512f,avx512dq,avx2,fma")]
pub(super) fn march_avx512(m: &March, ray: RaySetup) -> ([f32; 4], u32) {
    // A 512-bit first stage (two rows per vector) measured no faster: the same kernel, with
    // AVX-512's encodings and registers.
    march(m, ray, |v, base, f| trilinear_avx2(v, base, f))
}

/// Lanes in a packet: one ray each.
pub(super) const LANES: usize = 8;

/// Eight rays marched together, each in a lane of 256-bit vectors: the same samples, operations
/// and order per lane as [`march`] (so the same bits), with the eight corners of each lane's
/// sample gathered. For volumes without per-sample shading (no detail, no fronts), where the
/// whole sample is lane-wise arithmetic. A `None` lane is no ray (its pixel stays black).
///
/// # Safety
/// The CPU must support AVX2 and FMA (FMA is enabled but not used: no multiply-add is fused).
#[target_feature(enable = "avx2,fma")]
pub(super) fn march_packet_avx2(m: &March, rays: &[Option<RaySetup>; LANES]) -> [([f32; 4], u32); LANES] {
    debug_assert!(!m.shades());
    let volume = m.volume;
    let n = volume.size;
    let (sy, sz) = (volume.stride_y as i32, volume.stride_z as i32);
    let blocks = volume.blocks_per_axis;
    let lane = |f: &dyn Fn(&RaySetup) -> f32| -> __m256 {
        let v: [f32; LANES] = std::array::from_fn(|l| rays[l].as_ref().map_or(0.0, f));
        // SAFETY: an unaligned load of eight floats from a local array.
        unsafe { _mm256_loadu_ps(v.as_ptr()) }
    };
    let (g0x, g0y, g0z) = (lane(&|r| r.g0.x), lane(&|r| r.g0.y), lane(&|r| r.g0.z));
    let (dgx, dgy, dgz) = (lane(&|r| r.dg.x), lane(&|r| r.dg.y), lane(&|r| r.dg.z));
    let offset = lane(&|r| r.offset);
    let mut k = [0u32; LANES];
    let mut evaluated = [0u32; LANES];
    let mut live: [bool; LANES] = std::array::from_fn(|l| rays[l].is_some_and(|r| r.samples > 0));
    let (mut r, mut g, mut b) = (_mm256_setzero_ps(), _mm256_setzero_ps(), _mm256_setzero_ps());
    let mut transmittance = _mm256_set1_ps(1.0);
    let zero = _mm256_setzero_ps();
    let maxv = _mm256_set1_ps((n - 1) as f32);
    let lastv = _mm256_set1_epi32((n - 2) as i32);
    let [cr, cg, cb, _] = m.colour;
    let (cr, cg, cb) = (_mm256_set1_ps(cr), _mm256_set1_ps(cg), _mm256_set1_ps(cb));
    let alpha = _mm256_set1_ps(m.alpha);
    let one = _mm256_set1_ps(1.0);
    let termination = _mm256_set1_ps(TERMINATION);
    // The voxels as 32-bit words: a voxel's channels (0, 1) and (2, 3) are words 2i and 2i + 1.
    let words = volume.voxels.as_ptr().cast::<i32>();
    let word_count = volume.voxels.len() * 2;
    let blocksv = _mm256_set1_epi32(blocks as i32);
    let samples: [u32; LANES] = std::array::from_fn(|l| rays[l].map_or(0, |r| r.samples));
    while live.iter().any(|&l| l) {
        // SAFETY (below): AVX2 is enabled; every gathered word index is checked in range first.
        unsafe {
            // Every lane's sample at its own k, with `march`'s operations in its order.
            let kf: [f32; LANES] = std::array::from_fn(|l| k[l] as f32);
            let t = _mm256_add_ps(_mm256_loadu_ps(kf.as_ptr()), offset);
            let px = _mm256_min_ps(_mm256_max_ps(_mm256_add_ps(g0x, _mm256_mul_ps(dgx, t)), zero), maxv);
            let py = _mm256_min_ps(_mm256_max_ps(_mm256_add_ps(g0y, _mm256_mul_ps(dgy, t)), zero), maxv);
            let pz = _mm256_min_ps(_mm256_max_ps(_mm256_add_ps(g0z, _mm256_mul_ps(dgz, t)), zero), maxv);
            let ix = _mm256_min_epi32(_mm256_cvttps_epi32(px), lastv);
            let iy = _mm256_min_epi32(_mm256_cvttps_epi32(py), lastv);
            let iz = _mm256_min_epi32(_mm256_cvttps_epi32(pz), lastv);
            let block = _mm256_add_epi32(
                _mm256_srli_epi32::<3>(ix),
                _mm256_mullo_epi32(
                    blocksv,
                    _mm256_add_epi32(
                        _mm256_srli_epi32::<3>(iy),
                        _mm256_mullo_epi32(blocksv, _mm256_srli_epi32::<3>(iz)),
                    ),
                ),
            );
            let mut blocks_at = [0i32; LANES];
            _mm256_storeu_si256(blocks_at.as_mut_ptr().cast(), block);
            // Lane by lane: done, an empty block to jump over (as `march` does), or a sample.
            let mut sampling = [false; LANES];
            for l in 0..LANES {
                if !live[l] {
                    continue;
                }
                if k[l] >= samples[l] {
                    live[l] = false;
                } else if volume.empty[blocks_at[l] as usize] {
                    let ray = rays[l].as_ref().expect("live lanes have rays");
                    let cell = |v: __m256i| {
                        let mut all = [0i32; LANES];
                        _mm256_storeu_si256(all.as_mut_ptr().cast(), v);
                        all[l] as usize
                    };
                    let at = [cell(ix), cell(iy), cell(iz)];
                    k[l] = next_sample_after_block(volume, at, ray.g0, ray.dg, ray.offset, k[l]);
                } else {
                    sampling[l] = true;
                }
            }
            if !sampling.iter().any(|&s| s) {
                continue;
            }
            let fx = _mm256_sub_ps(px, _mm256_cvtepi32_ps(ix));
            let fy = _mm256_sub_ps(py, _mm256_cvtepi32_ps(iy));
            let fz = _mm256_sub_ps(pz, _mm256_cvtepi32_ps(iz));
            let mask_bits: [i32; LANES] = std::array::from_fn(|l| if sampling[l] { -1 } else { 0 });
            let mask = _mm256_loadu_si256(mask_bits.as_ptr().cast());
            // Lanes not sampling gather from word 0.
            let base = _mm256_and_si256(
                _mm256_add_epi32(
                    ix,
                    _mm256_add_epi32(
                        _mm256_mullo_epi32(iy, _mm256_set1_epi32(sy)),
                        _mm256_mullo_epi32(iz, _mm256_set1_epi32(sz)),
                    ),
                ),
                mask,
            );
            let mut bases = [0i32; LANES];
            _mm256_storeu_si256(bases.as_mut_ptr().cast(), base);
            for (l, &at) in bases.iter().enumerate() {
                let top = (at as usize + (sy + sz) as usize + 1) * 2 + 1;
                assert!(top < word_count, "lane {l}: the sample's corners lie outside the volume");
            }
            // Word index of each corner's first word: 2 (base + offset).
            let word =
                |corner: i32| _mm256_slli_epi32::<1>(_mm256_add_epi32(base, _mm256_set1_epi32(corner)));
            let gather = |index: __m256i, second: bool| {
                let index = if second { _mm256_add_epi32(index, _mm256_set1_epi32(1)) } else { index };
                _mm256_i32gather_epi32::<4>(words, index)
            };
            let low = |w: __m256i| _mm256_cvtepi32_ps(_mm256_and_si256(w, _mm256_set1_epi32(0xffff)));
            let high = |w: __m256i| _mm256_cvtepi32_ps(_mm256_srli_epi32::<16>(w));
            let lerp =
                |a: __m256, b: __m256, t: __m256| _mm256_add_ps(a, _mm256_mul_ps(t, _mm256_sub_ps(b, a)));
            // Two channels from the same words: z, then y, then x, as `trilinear_avx2` and
            // `trilinear_scalar` blend.
            let pair = |second: bool| {
                let z = |near: i32, far: i32| {
                    let (a, b) = (gather(word(near), second), gather(word(far), second));
                    (lerp(low(a), low(b), fz), lerp(high(a), high(b), fz))
                };
                let (z0, z1, z2, z3) = (z(0, sz), z(1, sz + 1), z(sy, sy + sz), z(sy + 1, sy + sz + 1));
                (
                    lerp(lerp(z0.0, z2.0, fy), lerp(z1.0, z3.0, fy), fx),
                    lerp(lerp(z0.1, z2.1, fy), lerp(z1.1, z3.1, fy), fx),
                )
            };
            let take = _mm256_castsi256_ps(mask);
            let ((vr, vg), (vb, va)) = (pair(false), pair(true));
            let nr = _mm256_add_ps(r, _mm256_mul_ps(transmittance, _mm256_mul_ps(cr, vr)));
            let ng = _mm256_add_ps(g, _mm256_mul_ps(transmittance, _mm256_mul_ps(cg, vg)));
            let nb = _mm256_add_ps(b, _mm256_mul_ps(transmittance, _mm256_mul_ps(cb, vb)));
            let a = _mm256_min_ps(_mm256_mul_ps(alpha, va), one);
            let nt = _mm256_sub_ps(transmittance, _mm256_mul_ps(transmittance, a));
            r = _mm256_blendv_ps(r, nr, take);
            g = _mm256_blendv_ps(g, ng, take);
            b = _mm256_blendv_ps(b, nb, take);
            transmittance = _mm256_blendv_ps(transmittance, nt, take);
            let stopped = _mm256_movemask_ps(_mm256_and_ps(
                _mm256_cmp_ps::<_CMP_LT_OQ>(transmittance, termination),
                take,
            ));
            for l in 0..LANES {
                if sampling[l] {
                    evaluated[l] += 1;
                    k[l] += 1;
                    if stopped & (1 << l) != 0 {
                        live[l] = false;
                    }
                }
            }
        }
    }
    let mut out = [([0.0f32; 4], 0u32); LANES];
    // SAFETY: stores of eight floats into local arrays.
    unsafe {
        let (mut rs, mut gs, mut bs, mut ts) =
            ([0.0f32; LANES], [0.0f32; LANES], [0.0f32; LANES], [0.0f32; LANES]);
        _mm256_storeu_ps(rs.as_mut_ptr(), r);
        _mm256_storeu_ps(gs.as_mut_ptr(), g);
        _mm256_storeu_ps(bs.as_mut_ptr(), b);
        _mm256_storeu_ps(ts.as_mut_ptr(), transmittance);
        for l in 0..LANES {
            if rays[l].is_some() {
                out[l] = ([rs[l], gs[l], bs[l], 1.0 - ts[l]], evaluated[l]);
            }
        }
    }
    out
}

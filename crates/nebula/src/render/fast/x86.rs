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
/// operations: q = (p + 1/2) texels per voxel, the corners wrapped, blended along z, y, x. Each
/// gather fetches a corner and its neighbour along x (`DetailField::pairs`), decoded as the
/// scalar texels are.
#[inline]
#[target_feature(enable = "avx2")]
fn detail_lanes(p: &[[f32; BATCH]; 3], texels_per_voxel: f32) -> [f32; BATCH] {
    use crate::render::detail::{DetailField, TEXELS, WRAP_FLOOR};
    let (pairs, lowest, step) = DetailField::shared().pairs();
    assert_eq!(pairs.len(), TEXELS.pow(3), "the texture holds TEXELS^3 texels");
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
    let (lowest, step) = (_mm256_set1_ps(lowest), _mm256_set1_ps(step));
    // `DetailField::decode`, lane by lane.
    let decode = |codes: __m256i| _mm256_add_ps(lowest, _mm256_mul_ps(_mm256_cvtepi32_ps(codes), step));
    // The corners (x0, y, z) and (x1, y, z).
    let at = |y: usize, z: usize| {
        let index = _mm256_add_epi32(
            corner[0][0],
            _mm256_add_epi32(_mm256_slli_epi32::<6>(corner[1][y]), _mm256_slli_epi32::<12>(corner[2][z])),
        );
        // SAFETY: every index is x + 64 (y + 64 z) with x, y and z masked to 0..64, inside the
        // TEXELS^3 pairs (asserted above).
        let pair = unsafe { _mm256_i32gather_epi32::<4>(pairs.as_ptr().cast(), index) };
        (decode(_mm256_and_si256(pair, _mm256_set1_epi32(0xffff))), decode(_mm256_srli_epi32::<16>(pair)))
    };
    let lerp = |a: __m256, b: __m256, f: __m256| _mm256_add_ps(a, _mm256_mul_ps(f, _mm256_sub_ps(b, a)));
    let [fx, fy, fz] = fraction;
    let ((a0, a1), (b0, b1)) = (at(0, 0), at(0, 1));
    let ((c0, c1), (d0, d1)) = (at(1, 0), at(1, 1));
    let r00 = lerp(a0, b0, fz);
    let r10 = lerp(a1, b1, fz);
    let r01 = lerp(c0, d0, fz);
    let r11 = lerp(c1, d1, fz);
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

/// `detail::exp_in_lanes` in lanes: the same operations, in the same order.
#[inline]
#[target_feature(enable = "avx2")]
fn exp_lanes(x: __m256) -> __m256 {
    use crate::render::detail::{EXP_HIGHEST, EXP_LOWEST, EXP_SERIES, LN2_HI, LN2_LO};
    // `f32::clamp` as max then min: the same for every value but NaN, which detail never is.
    let x = _mm256_min_ps(_mm256_max_ps(x, _mm256_set1_ps(EXP_LOWEST)), _mm256_set1_ps(EXP_HIGHEST));
    let n = _mm256_floor_ps(_mm256_add_ps(
        _mm256_mul_ps(x, _mm256_set1_ps(std::f32::consts::LOG2_E)),
        _mm256_set1_ps(0.5),
    ));
    let r = _mm256_sub_ps(
        _mm256_sub_ps(x, _mm256_mul_ps(n, _mm256_set1_ps(LN2_HI))),
        _mm256_mul_ps(n, _mm256_set1_ps(LN2_LO)),
    );
    let p = EXP_SERIES[1..]
        .iter()
        .fold(_mm256_set1_ps(EXP_SERIES[0]), |p, &c| _mm256_add_ps(_mm256_set1_ps(c), _mm256_mul_ps(r, p)));
    // n is whole and in [-126, 127]: truncation is exact.
    let exponent = _mm256_slli_epi32::<23>(_mm256_add_epi32(_mm256_cvttps_epi32(n), _mm256_set1_epi32(127)));
    _mm256_mul_ps(p, _mm256_castsi256_ps(exponent))
}

/// `a` where `mask` is set, else `b`.
#[inline(always)]
fn select(mask: __m256, a: __m256, b: __m256) -> __m256 {
    // SAFETY: AVX is part of every level this is compiled for.
    unsafe { _mm256_blendv_ps(b, a, mask) }
}

/// `March::shade` of a batch's samples, one a lane: the fetched values `raw` (by channel, then
/// lane), their depths (read with fronts, in quantised units) and detail values (read with
/// detail). Lane for lane the operations of `Modulation::factors_of` and `fronts::shade`, in the
/// same order, so each lane is `March::shade`'s result bit for bit; a sharpness that is not a
/// power of two (`powf`) is shaded sample by sample.
#[inline]
#[target_feature(enable = "avx2")]
fn shade_lanes(
    march: &March,
    raw: &[[f32; BATCH]; 4],
    depths: &[f32; BATCH],
    detail: &[f32; BATCH],
) -> [[f32; BATCH]; 4] {
    use crate::render::fronts::{DETAIL_EXTRA, MAX_SHIFT, kappa_fast_constants};
    let load = |a: &[f32; BATCH]| {
        // SAFETY: the load reads BATCH (eight) lanes of an array of BATCH.
        unsafe { _mm256_loadu_ps(a.as_ptr()) }
    };
    let splat = |v: f32| _mm256_set1_ps(v);
    let one = splat(1.0);
    // Factors of 1 without detail: they scale and shift nothing, exactly.
    let (light_factor, opacity_factor) = match march.detail {
        Some((m, _)) => {
            let u = exp_lanes(_mm256_mul_ps(splat(m.amount), load(detail)));
            (_mm256_mul_ps(u, splat(m.light_norm)), _mm256_mul_ps(_mm256_mul_ps(u, u), splat(m.opacity_norm)))
        }
        None => (one, one),
    };
    let v = raw.each_ref().map(load);
    // `detail::damped_in_dense_gas`: eased toward 1 in dense gas, the same bits up to its start.
    // Without detail the factors are 1, which easing leaves as they are.
    let (damped_light, damped_opacity) = if march.detail.is_none() {
        (light_factor, opacity_factor)
    } else {
        use crate::render::detail::{DENSE_END, DENSE_START};
        let neutral = _mm256_mul_ps(v[3], splat(march.volume.scale[3]));
        let share =
            _mm256_mul_ps(_mm256_sub_ps(splat(DENSE_END), neutral), splat(1.0 / (DENSE_END - DENSE_START)));
        let share = _mm256_min_ps(_mm256_max_ps(share, _mm256_setzero_ps()), one);
        let diffuse = _mm256_cmp_ps::<_CMP_LE_OQ>(neutral, splat(DENSE_START));
        let eased = |f: __m256| _mm256_add_ps(one, _mm256_mul_ps(share, _mm256_sub_ps(f, one)));
        (
            select(diffuse, light_factor, eased(light_factor)),
            select(diffuse, opacity_factor, eased(opacity_factor)),
        )
    };
    let mut out = [[0.0f32; BATCH]; 4];
    let store = |out: &mut [[f32; BATCH]; 4], lanes: [__m256; 4]| {
        for (channel, lane) in out.iter_mut().zip(lanes) {
            // SAFETY: the store writes BATCH lanes into an array of BATCH.
            unsafe { _mm256_storeu_ps(channel.as_mut_ptr(), lane) };
        }
    };
    let Some(fronts) = &march.volume.fronts else {
        let light = [0, 1, 2].map(|c| _mm256_mul_ps(v[c], damped_light));
        store(&mut out, [light[0], light[1], light[2], _mm256_mul_ps(v[3], damped_opacity)]);
        return out;
    };
    let bands = &fronts.bands;
    let Some(squarings) = bands.squarings else {
        // `powf` has no lane form here: sample by sample, through `March::shade_with` (which
        // damps the factors itself).
        let mut factors = [[0.0f32; BATCH]; 2];
        // SAFETY: each store writes BATCH lanes into an array of BATCH.
        unsafe {
            _mm256_storeu_ps(factors[0].as_mut_ptr(), light_factor);
            _mm256_storeu_ps(factors[1].as_mut_ptr(), opacity_factor);
        }
        for i in 0..BATCH {
            let shaded =
                march.shade_with(raw.map(|c| c[i]), |_| depths[i], Some((factors[0][i], factors[1][i])));
            for (channel, value) in out.iter_mut().zip(shaded) {
                channel[i] = value;
            }
        }
        return out;
    };
    let scale = march.volume.scale;
    let rho: [__m256; 4] = std::array::from_fn(|c| _mm256_mul_ps(v[c], splat(scale[c])));
    let x = _mm256_mul_ps(load(depths), splat(fronts.depth_scale));
    // `detail_weight`: the ionized share across the layer, then the weight.
    let (start, end) = bands.layer;
    let t = _mm256_div_ps(_mm256_sub_ps(splat(end), x), splat(end - start));
    let smooth = _mm256_mul_ps(_mm256_mul_ps(t, t), _mm256_sub_ps(splat(3.0), _mm256_mul_ps(splat(2.0), t)));
    let within = if end <= start { _mm256_setzero_ps() } else { _mm256_cmp_ps::<_CMP_LT_OQ>(x, splat(end)) };
    let share = select(within, smooth, _mm256_setzero_ps());
    let ionized = select(_mm256_cmp_ps::<_CMP_GT_OQ>(x, splat(start)), share, one);
    let w = _mm256_sub_ps(one, _mm256_mul_ps(splat(DETAIL_EXTRA), ionized));
    let (light_factor, opacity_factor) = (damped_light, damped_opacity);
    let light = _mm256_add_ps(one, _mm256_mul_ps(w, _mm256_sub_ps(light_factor, one)));
    let opacity = _mm256_add_ps(one, _mm256_mul_ps(w, _mm256_sub_ps(opacity_factor, one)));
    // `depth_shift`, clamped as max then min.
    let (per_element, per_neutral) = kappa_fast_constants();
    let kappa = _mm256_add_ps(
        _mm256_mul_ps(_mm256_add_ps(_mm256_add_ps(rho[0], rho[1]), rho[2]), splat(per_element)),
        _mm256_mul_ps(rho[3], splat(per_neutral)),
    );
    let shift = _mm256_mul_ps(_mm256_mul_ps(splat(march.front_length), kappa), _mm256_sub_ps(opacity, one));
    let shift = _mm256_min_ps(_mm256_max_ps(shift, splat(-MAX_SHIFT)), splat(MAX_SHIFT));
    let shifted = _mm256_add_ps(x, shift);
    // `light_with`: each element's band strength times its density.
    let sign = splat(-0.0);
    let lit: [__m256; 3] = std::array::from_fn(|e| {
        let u = _mm256_andnot_ps(
            sign,
            _mm256_mul_ps(_mm256_sub_ps(shifted, splat(bands.centre[e])), splat(bands.inverse_half_width[e])),
        );
        let power = (0..squarings).fold(u, |p, _| _mm256_mul_ps(p, p));
        let inside = _mm256_and_ps(
            _mm256_cmp_ps::<_CMP_GT_OQ>(shifted, splat(bands.start[e])),
            _mm256_cmp_ps::<_CMP_LT_OQ>(shifted, splat(bands.end[e])),
        );
        let strength = select(inside, _mm256_sub_ps(one, power), _mm256_setzero_ps());
        _mm256_mul_ps(strength, rho[e])
    });
    let c = &bands.colours;
    let colour: [__m256; 3] = std::array::from_fn(|k| {
        _mm256_add_ps(
            _mm256_add_ps(
                _mm256_mul_ps(splat(c.x_axis[k]), lit[0]),
                _mm256_mul_ps(splat(c.y_axis[k]), lit[1]),
            ),
            _mm256_mul_ps(splat(c.z_axis[k]), lit[2]),
        )
    });
    let past = _mm256_cmp_ps::<_CMP_GE_OQ>(x, splat(bands.cap));
    let light = select(past, _mm256_setzero_ps(), light);
    let opacity = select(past, opacity_factor, opacity);
    store(
        &mut out,
        [
            _mm256_mul_ps(colour[0], light),
            _mm256_mul_ps(colour[1], light),
            _mm256_mul_ps(colour[2], light),
            _mm256_mul_ps(rho[3], opacity),
        ],
    );
    out
}

/// Samples fetched ahead of the blend, in a batch: shaded together, one a lane.
pub(super) const BATCH: usize = 8;

/// A batch of samples shaded in lanes, as the march shades its own: the detail read at grid
/// positions `p` (where the look has detail), then [`shade_lanes`]. Each lane is
/// `March::shade`'s result bit for bit. For the slice caster, whose samples come by rows.
///
/// # Safety
/// The CPU supports AVX2.
#[target_feature(enable = "avx2,fma")]
pub(super) unsafe fn shade_batch_avx2(
    march: &March,
    raw: &[[f32; BATCH]; 4],
    depths: &[f32; BATCH],
    p: &[[f32; BATCH]; 3],
) -> [[f32; BATCH]; 4] {
    let detail = match march.detail {
        Some((_, texels_per_voxel)) => detail_lanes(p, texels_per_voxel),
        None => [0.0; BATCH],
    };
    shade_lanes(march, raw, depths, &detail)
}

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
        // Where the look shades: the fetched values by channel, then lane, and their depths,
        // shaded together once the batch is fetched.
        let mut raw = [[0.0f32; BATCH]; 4];
        let mut depths = [0.0f32; BATCH];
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
            let v = trilinear_avx2(volume, base, f);
            if SHADES {
                let mut lane = [0.0f32; 4];
                _mm_storeu_ps(lane.as_mut_ptr(), v);
                for (channel, value) in raw.iter_mut().zip(lane) {
                    channel[i] = value;
                }
                if let Some(fronts) = &volume.fronts {
                    depths[i] = depth_sse(&fronts.depths, volume, base, _mm_setr_ps(f[0], f[1], f[2], 0.0));
                }
            } else {
                fetched[i] = v;
            }
            count += 1;
        }
        if SHADES {
            let shaded = shade_lanes(march, &raw, &depths, &detail);
            for (i, v) in fetched[..count].iter_mut().enumerate() {
                *v = _mm_setr_ps(shaded[0][i], shaded[1][i], shaded[2][i], shaded[3][i]);
            }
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

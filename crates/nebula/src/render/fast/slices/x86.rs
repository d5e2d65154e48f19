//! The resampling kernels in vector registers: rows converted and resampled at AVX2, contiguous
//! rows resampled from their voxels at AVX-512. Same operations, same order as their scalar twins
//! in `resample`.

use std::arch::x86_64::*;

use super::resample::{VoxelRow, channel_rows, resample_pixels, resample_voxels};

/// [`convert_row`] in 128-bit vectors, four voxels turned into the four channel planes at a time.
///
/// # Safety
/// The CPU has AVX2 (the caller's level says so).
///
/// [`convert_row`]: super::resample::convert_row
#[inline(always)]
pub(super) unsafe fn convert_row_avx2(row: VoxelRow, plane_len: usize, out: &mut [f32]) {
    let VoxelRow { voxels, base, stride, count } = row;
    let [red, green, blue, alpha] = channel_rows(&mut out[..4 * plane_len], plane_len);
    // Checked once a row, so that the loop's loads and stores need no checks of their own.
    let last = count.checked_sub(1).map(|k| k.checked_mul(stride).and_then(|o| o.checked_add(base)));
    assert!(count <= plane_len && last.is_none_or(|last| last.is_some_and(|last| last < voxels.len())));
    let (source, planes) =
        (voxels.as_ptr(), [red.as_mut_ptr(), green.as_mut_ptr(), blue.as_mut_ptr(), alpha.as_mut_ptr()]);
    // SAFETY: AVX2 is present (the caller's promise). With i + 4 <= count, the voxels read are
    // base + j stride for j < count, all in `voxels` (asserted), and each store writes floats
    // i..i + 4 of a plane of `plane_len` >= count.
    let mut i = 0;
    unsafe {
        while i + 4 <= count {
            // Voxels i, i + 1 and i + 2, i + 3, each pair widened into eight floats. (A macro, not
            // a closure: a closure does not inherit the kernel's target features, so the
            // intrinsics in it were calls, `perf`.)
            macro_rules! pair {
                ($i:expr) => {{
                    let pair = if stride == 1 {
                        _mm_loadu_si128(source.add(base + $i).cast())
                    } else {
                        let p = _mm_loadl_epi64(source.add(base + $i * stride).cast());
                        let q = _mm_loadl_epi64(source.add(base + ($i + 1) * stride).cast());
                        _mm_unpacklo_epi64(p, q)
                    };
                    _mm256_cvtepi32_ps(_mm256_cvtepu16_epi32(pair))
                }};
            }
            let (low, high) = (pair!(i), pair!(i + 2));
            let (a, b) = (_mm256_castps256_ps128(low), _mm256_extractf128_ps::<1>(low));
            let (c, d) = (_mm256_castps256_ps128(high), _mm256_extractf128_ps::<1>(high));
            // Four voxels' (r, g, b, alpha) into four channels' four voxels.
            let (ab_low, ab_high) = (_mm_unpacklo_ps(a, b), _mm_unpackhi_ps(a, b));
            let (cd_low, cd_high) = (_mm_unpacklo_ps(c, d), _mm_unpackhi_ps(c, d));
            _mm_storeu_ps(planes[0].add(i), _mm_movelh_ps(ab_low, cd_low));
            _mm_storeu_ps(planes[1].add(i), _mm_movehl_ps(cd_low, ab_low));
            _mm_storeu_ps(planes[2].add(i), _mm_movelh_ps(ab_high, cd_high));
            _mm_storeu_ps(planes[3].add(i), _mm_movehl_ps(cd_high, ab_high));
            i += 4;
        }
    }
    row.convert_from(i, channel_rows(&mut out[..4 * plane_len], plane_len));
}

/// [`resample_pixels`] for the whole row, eight pixels at a time where their voxels lie within
/// eight of each other: each channel's two neighbours picked from two loads by one permutation
/// each. The same operations in the same order, so the same bits.
///
/// # Safety
/// The CPU has AVX2 (the caller's level says so).
#[inline(always)]
pub(super) unsafe fn resample_row_avx2(
    converted: &[f32],
    plane_len: usize,
    cells: &[u32],
    fractions: &[f32],
    out: &mut [f32],
) {
    let width = cells.len();
    // Checked once a row, so that the loop's loads and stores need no checks of their own.
    let holds = |len: usize, planes: usize| planes.checked_mul(4).is_some_and(|n| len >= n);
    assert!(fractions.len() == width && holds(converted.len(), plane_len) && holds(out.len(), width));
    let source = converted.as_ptr();
    let mut a = 0;
    // SAFETY: AVX2 is present (the caller's promise). With a + 8 <= width, the loads of cells
    // and fractions read lanes a..a + 8 of slices of `width`, and each store writes lanes
    // a..a + 8 of channel c's `width` in `out`; with lowest + 9 <= plane_len, each channel's two
    // loads read floats lowest..lowest + 9 of its plane of `plane_len` in `converted`.
    unsafe {
        let seven = _mm256_set1_epi32(7);
        while a + 8 <= width {
            let index = _mm256_loadu_si256(cells.as_ptr().add(a).cast());
            let lowest = (*cells.get_unchecked(a)).min(*cells.get_unchecked(a + 7)) as usize;
            let offsets = _mm256_sub_epi32(index, _mm256_set1_epi32(lowest as i32));
            // Every offset in 0..8 (unsigned, so that a negative one fails too)?
            let within = _mm256_cmpeq_epi32(_mm256_min_epu32(offsets, seven), offsets);
            if _mm256_movemask_ps(_mm256_castsi256_ps(within)) != 0xff || lowest + 9 > plane_len {
                resample_pixels(converted, plane_len, cells, fractions, a..a + 8, out);
                a += 8;
                continue;
            }
            let f = _mm256_loadu_ps(fractions.as_ptr().add(a));
            // Taken here, after any fallback above has borrowed `out` for its own writes.
            let dest = out.as_mut_ptr();
            for c in 0..4 {
                let near = source.add(c * plane_len + lowest);
                let p = _mm256_permutevar8x32_ps(_mm256_loadu_ps(near), offsets);
                let q = _mm256_permutevar8x32_ps(_mm256_loadu_ps(near.add(1)), offsets);
                let lerp = _mm256_add_ps(p, _mm256_mul_ps(f, _mm256_sub_ps(q, p)));
                _mm256_storeu_ps(dest.add(c * width + a), lerp);
            }
            a += 8;
        }
    }
    resample_pixels(converted, plane_len, cells, fractions, a..width, out);
}

/// [`resample_voxels`] for a row of neighbouring voxels (stride 1), sixteen pixels at a time
/// where their cells lie within sixteen of each other: the two channels of each half of the
/// voxels' words picked from a window of sixteen voxels by one permutation, for the near
/// neighbours and for the far ones, then widened. No channel planes are made: the words a pixel
/// needs are widened where it needs them, instead of every voxel being converted and stored
/// first. `readable` voxels from `row.base` may be loaded: a window may reach past the row's end,
/// and what it loads there is never picked. The same operations in the same order as the twin,
/// so the same bits.
///
/// # Safety
/// The CPU has AVX-512 F and BW (the caller's level says so).
#[target_feature(enable = "avx512f,avx512bw,avx512vl,avx512dq,avx2")]
pub(super) unsafe fn resample_row_avx512(
    row: VoxelRow,
    readable: usize,
    cells: &[u32],
    fractions: &[f32],
    out: &mut [f32],
) {
    let width = cells.len();
    // Checked once a row, so that the loop's loads and stores need no checks of their own.
    assert!(row.stride == 1 && fractions.len() == width && out.len() >= 4 * width);
    assert!(row.base.checked_add(readable).is_some_and(|end| end <= row.voxels.len()));
    let source = row.voxels.as_ptr().wrapping_add(row.base).cast::<u16>();
    let mut a = 0;
    // SAFETY: AVX-512 F and BW are present (the caller's promise). With a + 16 <= width, the
    // loads of cells and fractions read lanes a..a + 16 of slices of `width`, and each store
    // writes lanes a..a + 16 of channel c's `width` in `out`; with lowest + 17 <= readable, the
    // four voxel loads read voxels lowest..lowest + 17 from `base`, inside `voxels` (asserted).
    unsafe {
        let fifteen = _mm512_set1_epi32(15);
        // Word 4 cell + c of a window is channel c of its voxel `cell`; the upper sixteen lanes
        // take the next channel.
        let next_channel = _mm512_inserti64x4::<1>(_mm512_setzero_si512(), _mm256_set1_epi16(1));
        let two = _mm512_set1_epi16(2);
        while a + 16 <= width {
            let index = _mm512_loadu_si512(cells.as_ptr().add(a).cast());
            let lowest = (*cells.get_unchecked(a)).min(*cells.get_unchecked(a + 15)) as usize;
            let offsets = _mm512_sub_epi32(index, _mm512_set1_epi32(lowest as i32));
            // Every offset in 0..16 (unsigned, so that a negative one fails too)?
            if _mm512_cmpgt_epu32_mask(offsets, fifteen) != 0 || lowest + 17 > readable {
                resample_voxels(row, cells, fractions, a..a + 16, out);
                a += 16;
                continue;
            }
            let words = _mm512_cvtepi32_epi16(_mm512_slli_epi32::<2>(offsets));
            let red_green = _mm512_add_epi16(_mm512_broadcast_i64x4(words), next_channel);
            let blue_alpha = _mm512_add_epi16(red_green, two);
            let near = source.add(4 * lowest);
            let (near_low, near_high) =
                (_mm512_loadu_si512(near.cast()), _mm512_loadu_si512(near.add(32).cast()));
            let (far_low, far_high) =
                (_mm512_loadu_si512(near.add(4).cast()), _mm512_loadu_si512(near.add(36).cast()));
            let f = _mm512_loadu_ps(fractions.as_ptr().add(a));
            // Taken here, after any fallback above has borrowed `out` for its own writes.
            let dest = out.as_mut_ptr();
            // Channel c's sixteen near and far words, widened, blended and stored. (A macro, not a
            // loop over arrays of vectors, which the compiler may leave out of line.)
            macro_rules! channel {
                ($c:expr, $p:expr, $q:expr) => {{
                    let p = _mm512_cvtepi32_ps(_mm512_cvtepu16_epi32($p));
                    let q = _mm512_cvtepi32_ps(_mm512_cvtepu16_epi32($q));
                    let lerp = _mm512_add_ps(p, _mm512_mul_ps(f, _mm512_sub_ps(q, p)));
                    _mm512_storeu_ps(dest.add($c * width + a), lerp);
                }};
            }
            let p = _mm512_permutex2var_epi16(near_low, red_green, near_high);
            let q = _mm512_permutex2var_epi16(far_low, red_green, far_high);
            channel!(0, _mm512_castsi512_si256(p), _mm512_castsi512_si256(q));
            channel!(1, _mm512_extracti64x4_epi64::<1>(p), _mm512_extracti64x4_epi64::<1>(q));
            let p = _mm512_permutex2var_epi16(near_low, blue_alpha, near_high);
            let q = _mm512_permutex2var_epi16(far_low, blue_alpha, far_high);
            channel!(2, _mm512_castsi512_si256(p), _mm512_castsi512_si256(q));
            channel!(3, _mm512_extracti64x4_epi64::<1>(p), _mm512_extracti64x4_epi64::<1>(q));
            a += 16;
        }
    }
    resample_voxels(row, cells, fractions, a..width, out);
}

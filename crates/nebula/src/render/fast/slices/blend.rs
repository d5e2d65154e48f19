//! The blend: every plane of a region, front to back, into a band of its intermediate rows.

use super::plan::{Region, cell, float, span};
use super::resample::{Vectors, VoxelRow, channel_rows, convert_row, resample_pixels};
#[cfg(target_arch = "x86_64")]
use super::x86::{convert_row_avx2, resample_row_avx2, resample_row_avx512};
use crate::params::THESIS_STEP;
use crate::render::fast::march::TERMINATION;
use crate::render::fast::storage::BLOCK_SHIFT;
use crate::sys::simd::kernel;

/// Asks the cache for the voxels `first..=last` of the row from storage index `base` with voxels
/// `stride` apart: a hint only, which changes no result.
#[inline(always)]
fn prefetch_row(voxels: &[[u16; 4]], base: usize, stride: usize, first: usize, last: usize) {
    #[cfg(target_arch = "x86_64")]
    {
        use std::arch::x86_64::{_MM_HINT_T1, _mm_prefetch};
        // Into the second-level cache, not the first, which the blend streams through before
        // the next plane comes: as fast or 3-7 % faster in three interleaved 256^3 runs. Eight
        // voxels to a cache line; the last may begin a line of its own.
        let step = if stride == 1 { 8 } else { 1 };
        for cell in (first..=last).step_by(step).chain((stride == 1).then_some(last)) {
            if let Some(voxel) = voxels.get(base + cell * stride) {
                // SAFETY: SSE is part of x86_64, and the pointer is to a voxel of the slice.
                unsafe { _mm_prefetch::<_MM_HINT_T1>(std::ptr::from_ref(voxel).cast()) };
            }
        }
    }
    #[cfg(not(target_arch = "x86_64"))]
    let _ = (voxels, base, stride, first, last);
}

/// A task's working buffers, kept from band to band (fresh ones would each be pages the kernel
/// zeroes: a fifth of a frame's time, `perf`).
#[derive(Default)]
pub(super) struct Scratch {
    lengths: Vec<f32>,
    open: Vec<(usize, usize)>,
    cells: Vec<u32>,
    fractions: Vec<f32>,
    converted: Vec<f32>,
    resampled: Vec<f32>,
    needed: Vec<bool>,
    row_plan: Vec<Option<(usize, f32, usize, usize)>>,
    planar: Vec<f32>,
}

kernel!(pub(super) fn blend_band => blend_band_body(region: &Region, first_row: usize, rows: &mut [f32], scratch: &mut Scratch, vectors: Vectors) -> u64);

/// Blends every plane, front to back, into the intermediate rows from `first_row` on.
#[inline(always)]
fn blend_band_body(
    region: &Region,
    first_row: usize,
    rows: &mut [f32],
    scratch: &mut Scratch,
    vectors: Vectors,
) -> u64 {
    let Region { volume, plan, eye, strides, .. } = *region;
    let n = volume.size;
    let width = plan.width;
    let row_count = rows.len() / (4 * width);
    let edge = (-0.5, n as f32 - 0.5);
    let Scratch { lengths, open, cells, fractions, converted, resampled, needed, row_plan, planar } = scratch;
    // Per row: the length factor of each pixel's step, and the pixels still open.
    lengths.clear();
    lengths.extend((0..row_count).flat_map(|r| {
        let gv = plan.origin[1] + (first_row + r) as f32 * plan.spacing;
        (0..width).map(move |a| {
            let gu = plan.origin[0] + float(a) * plan.spacing;
            // One voxel along w, in cube units, against the thesis's step.
            2.0 / n as f32 * (1.0 + gu * gu + gv * gv).sqrt() / THESIS_STEP
        })
    }));
    open.clear();
    open.resize(row_count, (0, width));
    // Planes in front of the eye, nearest first.
    let planes: Box<dyn Iterator<Item = usize>> = if plan.toward_negative {
        let last = (eye[2].ceil() - 1.0).min(n as f32 - 1.0);
        Box::new((0..if last >= 0.0 { last as usize + 1 } else { 0 }).rev())
    } else {
        let first = (eye[2].floor() + 1.0).max(0.0);
        Box::new(if first < n as f32 { first as usize..n } else { n..n })
    };
    row_plan.clear();
    row_plan.resize(row_count, None);
    let mut samples = 0u64;
    for (step, k) in planes.enumerate() {
        let depth = k as f32 - eye[2];
        // Each plane stands for the voxel of ray around it, [k - 1/2, k + 1/2] along w; the
        // nearest also for the stretch from the eye (or from the cube's face, if nearer) to
        // there, which belongs to a plane behind the eye: its share is that stretch plus a half.
        let share = if step == 0 {
            let to_face = if plan.toward_negative { n as f32 - 0.5 - k as f32 } else { k as f32 + 0.5 };
            depth.abs().min(to_face) + 0.5
        } else {
            1.0
        };
        let f = region.factors.map(|x| x * share);
        let du = depth * plan.spacing;
        let u0 = eye[0] + depth * plan.origin[0];
        let v0 = eye[1] + depth * plan.origin[1];
        let bw = k.min(n - 2) >> BLOCK_SHIFT;
        let blocks = volume.blocks_per_axis;
        // Each row's cell across v, its weight, and the pixels it blends.
        let (mut low_cell, mut high_cell, mut first_a, mut end_a) = (usize::MAX, 0, width, 0);
        let mut last_span = ((usize::MAX, usize::MAX), (0, 0));
        for (r, slot) in row_plan.iter_mut().enumerate() {
            *slot = None;
            let p = v0 + (first_row + r) as f32 * du;
            if !(edge.0..=edge.1).contains(&p) || open[r].0 >= open[r].1 {
                continue;
            }
            let (cv, fv) = cell(p, n);
            let (lo, hi) = region.spans[(cv >> BLOCK_SHIFT) + blocks * bw];
            if lo == hi {
                continue;
            }
            // Cells lo..hi across u hold all the light: at most the cube's edge beyond them.
            // Rows in the same block row share it (the plane's positions are the same for all).
            if last_span.0 != (lo, hi) {
                let low = if lo == 0 { edge.0 } else { lo as f32 };
                let high = if hi >= n - 1 { edge.1 } else { hi as f32 };
                last_span = ((lo, hi), span(u0, du, low.max(edge.0), high.min(edge.1), width));
            }
            let (a0, a1) = last_span.1;
            let (a0, a1) = (a0.max(open[r].0), a1.min(open[r].1));
            if a0 >= a1 {
                continue;
            }
            *slot = Some((cv, fv, a0, a1));
            (low_cell, high_cell) = (low_cell.min(cv), high_cell.max(cv + 1));
            (first_a, end_a) = (first_a.min(a0), end_a.max(a1));
        }
        if first_a >= end_a {
            continue;
        }
        // Each voxel row the rows read, resampled along u at the pixels' positions, channel by
        // channel (so that the rows' blends below run in vector lanes across pixels).
        let span_width = end_a - first_a;
        let ends = [first_a, end_a - 1].map(|a| cell(u0 + float(a) * du, n).0);
        // The voxels the pixels read along u (as positions are monotonic, the ends' cells bound
        // them); where a row is converted into channel planes, they are padded for eight-lane loads.
        let (first_cell, last_cell) = (ends[0].min(ends[1]), ends[0].max(ends[1]) + 1);
        let converted_count = last_cell + 1 - first_cell;
        let plane_len = converted_count + 8;
        cells.clear();
        fractions.clear();
        for a in first_a..end_a {
            let (cu, fu) = cell(u0 + float(a) * du, n);
            cells.push((cu - first_cell) as u32);
            fractions.push(fu);
        }
        if converted.len() < 4 * plane_len {
            converted.resize(4 * plane_len, 0.0);
        }
        let voxel_rows = high_cell + 1 - low_cell;
        needed.clear();
        needed.resize(voxel_rows, false);
        for &(cv, ..) in row_plan.iter().flatten() {
            needed[cv - low_cell] = true;
            needed[cv + 1 - low_cell] = true;
        }
        // Rows not needed are neither written nor read: the buffer only grows.
        if resampled.len() < voxel_rows * 4 * span_width {
            resampled.resize(voxel_rows * 4 * span_width, 0.0);
        }
        let plane = k * strides[2];
        // The next plane's rows are about these: fetched now, they arrive while this one blends.
        let next_plane =
            if plan.toward_negative { plane.checked_sub(strides[2]) } else { Some(plane + strides[2]) };
        for (row, out) in resampled.chunks_exact_mut(4 * span_width).take(voxel_rows).enumerate() {
            if needed[row] {
                let base = plane + (low_cell + row) * strides[1];
                if let Some(next) = next_plane {
                    prefetch_row(
                        region.voxels,
                        next + (low_cell + row) * strides[1],
                        strides[0],
                        first_cell,
                        last_cell,
                    );
                }
                let voxel_row = VoxelRow {
                    voxels: region.voxels,
                    base: base + first_cell * strides[0],
                    stride: strides[0],
                    count: converted_count,
                };
                #[cfg(target_arch = "x86_64")]
                match vectors {
                    // SAFETY: `vectors` names only what the level, which the CPU supports, has.
                    Vectors::Avx512 if strides[0] == 1 => unsafe {
                        resample_row_avx512(
                            voxel_row,
                            region.voxels.len() - voxel_row.base,
                            cells,
                            fractions,
                            out,
                        );
                        continue;
                    },
                    // SAFETY: as above.
                    Vectors::Avx2 | Vectors::Avx512 => unsafe {
                        convert_row_avx2(voxel_row, plane_len, converted);
                        resample_row_avx2(converted, plane_len, cells, fractions, out);
                        continue;
                    },
                    Vectors::None => {}
                }
                convert_row(voxel_row, plane_len, converted);
                resample_pixels(converted, plane_len, cells, fractions, 0..span_width, out);
            }
        }
        // Each row: the blend of its two voxel rows, blended front to back into its pixels.
        for (r, slot) in row_plan.iter().enumerate() {
            let Some((cv, fv, a0, a1)) = *slot else { continue };
            let channels = |voxel_row: usize| -> [&[f32]; 4] {
                let row = &resampled[(voxel_row - low_cell) * 4 * span_width..][..4 * span_width];
                std::array::from_fn(|c| &row[c * span_width..][a0 - first_a..a1 - first_a])
            };
            let count = a1 - a0;
            // Every slice cut to `count` first, so that the loop below runs unchecked, in lanes.
            let (lower, upper) = (channels(cv).map(|c| &c[..count]), channels(cv + 1).map(|c| &c[..count]));
            let [red, green, blue, alpha] = channel_rows(&mut rows[r * 4 * width..][..4 * width], width);
            let (red, green, blue, alpha) = (
                &mut red[a0..a1][..count],
                &mut green[a0..a1][..count],
                &mut blue[a0..a1][..count],
                &mut alpha[a0..a1][..count],
            );
            let lengths = &lengths[r * width..][a0..a1][..count];
            for i in 0..count {
                let at = |c: usize| lower[c][i] + fv * (upper[c][i] - lower[c][i]);
                let transmittance = 1.0 - alpha[i];
                let length = lengths[i];
                red[i] += transmittance * (f[0] * length) * at(0);
                green[i] += transmittance * (f[1] * length) * at(1);
                blue[i] += transmittance * (f[2] * length) * at(2);
                let opacity = (f[3] * length) * at(3);
                alpha[i] += transmittance * if opacity < 1.0 { opacity } else { 1.0 };
            }
            samples += (a1 - a0) as u64;
        }
        // Every eighth plane, each row's open pixels shrink past those now opaque at its ends.
        if step % 8 == 7 {
            for (r, open) in open.iter_mut().enumerate() {
                let alpha = &rows[(r * 4 + 3) * width..][..width];
                let done = |a: usize| 1.0 - alpha[a] < TERMINATION;
                while open.0 < open.1 && done(open.0) {
                    open.0 += 1;
                }
                while open.1 > open.0 && done(open.1 - 1) {
                    open.1 -= 1;
                }
            }
        }
    }
    // The band's rows, blended, turned from channel planes into pixels for the warp, whose
    // reads of two neighbouring pixels are then one contiguous run.
    for row in rows.chunks_exact_mut(4 * width) {
        planar.clear();
        planar.extend_from_slice(row);
        let [red, green, blue, alpha] = [0, 1, 2, 3].map(|c| &planar[c * width..][..width]);
        for (a, pixel) in row.chunks_exact_mut(4).enumerate() {
            pixel.copy_from_slice(&[red[a], green[a], blue[a], alpha[a]]);
        }
    }
    samples
}

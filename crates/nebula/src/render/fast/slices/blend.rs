//! The blend: every plane of a region, front to back, into a band of its intermediate rows.

use super::plan::{Region, cell, float, span};
use super::resample::{Vectors, VoxelRow, channel_rows, convert_row, resample_depths, resample_pixels};
use super::shaded::{self, ACCUMULATED, RowPlace};
#[cfg(target_arch = "x86_64")]
use super::x86::{convert_row_avx2, resample_row_avx2, resample_row_avx512};
use crate::params::THESIS_STEP;
use crate::render::fast::march::{March, TERMINATION};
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
    /// Shaded frames: the voxel rows' depths resampled, and the rows' accumulated planes.
    depths: Vec<f32>,
    accumulated: Vec<f32>,
    offsets: Vec<f32>,
}

kernel!(pub(super) fn blend_band => blend_band_body(region: &Region, shading: Option<&March>, first_row: usize, rows: &mut [f32], scratch: &mut Scratch, vectors: Vectors) -> u64);

/// Blends every plane, front to back, into the intermediate rows from `first_row` on: baked
/// emission as it is, or each sample shaded by `shading` ([`shaded`]).
#[inline(always)]
fn blend_band_body(
    region: &Region,
    shading: Option<&March>,
    first_row: usize,
    rows: &mut [f32],
    scratch: &mut Scratch,
    vectors: Vectors,
) -> u64 {
    let Region { volume, plan, eye, .. } = *region;
    let n = volume.size;
    let width = plan.width;
    let row_count = rows.len() / (4 * width);
    let edge = (-0.5, n as f32 - 0.5);
    let Scratch {
        lengths,
        open,
        cells,
        fractions,
        converted,
        resampled,
        needed,
        row_plan,
        planar,
        depths,
        accumulated,
        offsets,
    } = scratch;
    let stored_depths = shading.and_then(|march| march.volume.fronts.as_ref()).map(|f| &f.depths[..]);
    if shading.is_some() {
        shaded::clear(accumulated, row_count, width);
    }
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
    // The samples in front of the eye, nearest first.
    let spacing = shading.map_or(Spacing::PLANES, |march| Spacing::of(march, n));
    if shading.is_some() {
        let rows = first_row..first_row + row_count;
        shaded::detail_offsets(offsets, rows, width, spacing.voxels(), region.jitter);
    }
    let along = samples_along_w(n, eye[2], plan.toward_negative, spacing, shading.is_some());
    row_plan.clear();
    row_plan.resize(row_count, None);
    let mut samples = 0u64;
    for (step, &sample) in along.iter().enumerate() {
        let PlaneSample { k, share, .. } = sample;
        let depth = sample.w - eye[2];
        let f = region.factors.map(|x| x * share);
        let du = depth * plan.spacing;
        let u0 = eye[0] + depth * plan.origin[0];
        let v0 = eye[1] + depth * plan.origin[1];
        let bw = sample.cell.min(n - 2) >> BLOCK_SHIFT;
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
        // Rows not needed are neither written nor read: the buffers only grow. Each is two
        // halves, the second for the plane beyond a sample between two.
        if resampled.len() < 2 * voxel_rows * 4 * span_width {
            resampled.resize(2 * voxel_rows * 4 * span_width, 0.0);
        }
        if stored_depths.is_some() && depths.len() < 2 * voxel_rows * span_width {
            depths.resize(2 * voxel_rows * span_width, 0.0);
        }
        let rows_read =
            RowsRead { low_cell, first_cell, last_cell, count: converted_count, plane_len, span_width };
        let halves = (resampled.len() / 2, depths.len() / 2);
        let (rows_out, rows_other) = resampled.split_at_mut(halves.0);
        let (depths_out, depths_other) = depths.split_at_mut(halves.1);
        resample_plane(
            region,
            k,
            rows_read,
            needed,
            cells,
            fractions,
            converted,
            rows_out,
            stored_depths.map(|d| (d, &mut depths_out[..])),
            vectors,
            true,
        );
        if let Some((other, t)) = sample.other {
            resample_plane(
                region,
                other,
                rows_read,
                needed,
                cells,
                fractions,
                converted,
                rows_other,
                stored_depths.map(|d| (d, &mut depths_other[..])),
                vectors,
                false,
            );
            // Between the planes, at t of the way: the trilinear sample.
            let lerp = |near: &mut [f32], far: &[f32]| {
                for (p, &q) in near.iter_mut().zip(far) {
                    *p += t * (q - *p);
                }
            };
            for (row, _) in needed.iter().enumerate().filter(|(_, needed)| **needed) {
                let at = row * 4 * span_width..(row + 1) * 4 * span_width;
                lerp(&mut rows_out[at.clone()], &rows_other[at]);
                if stored_depths.is_some() {
                    let at = row * span_width..(row + 1) * span_width;
                    lerp(&mut depths_out[at.clone()], &depths_other[at]);
                }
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
            samples += count as u64;
            if let Some(march) = shading {
                let depth_row = |voxel_row: usize| {
                    &depths[(voxel_row - low_cell) * span_width..][a0 - first_a..][..count]
                };
                let row_depths = stored_depths.map(|_| (depth_row(cv), depth_row(cv + 1)));
                let place = RowPlace {
                    axes: region.axes,
                    u0,
                    du,
                    v: (v0 + (first_row + r) as f32 * du).clamp(0.0, (n - 1) as f32),
                    w: sample.w,
                    max: (n - 1) as f32,
                };
                shaded::blend_row(
                    march,
                    vectors,
                    (lower, upper),
                    row_depths,
                    fv,
                    place,
                    a0,
                    share,
                    (&lengths[r * width..][a0..a1], &offsets[r * width..][a0..a1]),
                    &mut accumulated[r * ACCUMULATED * width..][..ACCUMULATED * width],
                    width,
                );
                continue;
            }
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
        }
        // Every eighth plane, each row's open pixels shrink past those now opaque at its ends.
        if step % 8 == 7 {
            for (r, open) in open.iter_mut().enumerate() {
                let alpha = &rows[(r * 4 + 3) * width..][..width];
                let accumulated = &accumulated[..];
                let done = |a: usize| match shading {
                    Some(_) => shaded::done(&accumulated[r * ACCUMULATED * width..], width, a),
                    None => 1.0 - alpha[a] < TERMINATION,
                };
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
    if shading.is_some() {
        for (row, accumulated) in
            rows.chunks_exact_mut(4 * width).zip(accumulated.chunks_exact(ACCUMULATED * width))
        {
            shaded::to_pixels(accumulated, width, row);
        }
        return samples;
    }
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

/// A sample of the rays along w: on plane `k` (at `w`), or between it and plane `other`, `t`
/// of the way; standing for `share` of a voxel of ray.
#[derive(Debug, Clone, Copy)]
struct PlaneSample {
    k: usize,
    other: Option<(usize, f32)>,
    w: f32,
    /// The cell along w whose trilinear footprint the sample lies in.
    cell: usize,
    share: f32,
}

/// How a shaded look's samples lie along w: `per_voxel` to a voxel (samples between the planes,
/// where the step is shorter than a voxel: the detail and the fronts are finer than coarse
/// voxels), or on every `stride`-th plane, where the step is that many voxels long (the
/// viewer's moving frames). Baked emission takes every plane once.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) struct Spacing {
    pub(super) per_voxel: usize,
    pub(super) stride: usize,
}

impl Spacing {
    /// Every plane, once.
    pub(super) const PLANES: Spacing = Spacing { per_voxel: 1, stride: 1 };

    /// The spacing `march`'s step asks for in a volume of side `n`.
    pub(super) fn of(march: &March, n: usize) -> Spacing {
        let voxel = 2.0 / n as f32;
        if march.step < voxel {
            Spacing { per_voxel: ((voxel / march.step).ceil() as usize).clamp(1, 16), stride: 1 }
        } else {
            Spacing { per_voxel: 1, stride: ((march.step / voxel) as usize).clamp(1, 8) }
        }
    }

    /// The samples' spacing along w, in voxels.
    pub(super) fn voxels(self) -> f32 {
        self.stride as f32 / self.per_voxel as f32
    }
}

/// The samples of a region's rays along w, nearest the eye (at `eye_w`) first: each plane in
/// front of it (every `stride`-th), and `per_voxel - 1` more between each two (between the eye
/// and the first plane too, so that no stretch of ray is longer than the step). Each stands for
/// the stretch of ray around it, [`Spacing::voxels`] along w; the nearest also for the stretch
/// from the eye (or from the cube's face, if nearer) to there, and the farthest for the stretch
/// to the far face. With every plane once, the shares are the planes' own: 1, and the nearest's
/// stretch plus a half.
fn samples_along_w(
    n: usize,
    eye_w: f32,
    toward_negative: bool,
    spacing: Spacing,
    split_near: bool,
) -> Vec<PlaneSample> {
    let (per_voxel, h) = (spacing.per_voxel, spacing.voxels());
    let s = per_voxel as f32;
    let mut out = Vec::new();
    // From the plane at or behind the eye, whose samples between it and the next may lie in front.
    let planes: Box<dyn Iterator<Item = usize>> = if toward_negative {
        let last = eye_w.ceil().min(n as f32 - 1.0);
        Box::new((0..if last >= 0.0 { last as usize + 1 } else { 0 }).rev())
    } else {
        let first = eye_w.floor().max(0.0);
        Box::new(if first < n as f32 { first as usize..n } else { n..n })
    };
    let in_front = |w: f32| if toward_negative { w < eye_w } else { w > eye_w };
    if spacing.stride > 1 {
        for k in planes.filter(|&k| in_front(k as f32)).step_by(spacing.stride) {
            out.push(PlaneSample { k, other: None, w: k as f32, cell: k, share: h });
        }
    } else {
        for k in planes {
            for j in 0..per_voxel {
                let t = j as f32 / s;
                let other = match (j, toward_negative) {
                    (0, _) => None,
                    (_, false) if k + 1 < n => Some(k + 1),
                    (_, true) if k > 0 => Some(k - 1),
                    _ => break,
                };
                let w = if toward_negative { k as f32 - t } else { k as f32 + t };
                if in_front(w) {
                    let cell = other.map_or(k, |o| o.min(k));
                    out.push(PlaneSample { k, other: other.map(|o| (o, t)), w, cell, share: h });
                }
            }
        }
    }
    // From an eye inside, a shaded look takes the stretch before the first sample's own as a
    // sample of its own at its middle: lumped into the first, it left a seam where the regions
    // meet, each lumping a stretch of another length (a brightness step of up to 5 times the
    // neighbouring pixels' between two faces of a skybox at 64^3).
    let mut near = None;
    let eye_inside = split_near && (0.0..=(n - 1) as f32).contains(&eye_w);
    if let Some(first) = out.first_mut() {
        let to_face = if toward_negative { n as f32 - 0.5 - first.w } else { first.w + 0.5 };
        let gap = (first.w - eye_w).abs() - 0.5 * h;
        // A gap of rounding alone (the eye a half spacing from the first sample) is no stretch.
        if eye_inside && gap > 1e-3 {
            near = Some(between_planes(
                n,
                eye_w + if toward_negative { -0.5 } else { 0.5 } * gap,
                toward_negative,
                gap,
            ));
        } else {
            first.share = (first.w - eye_w).abs().min(to_face) + 0.5 * h;
        }
    }
    if let Some(last) = out.last_mut() {
        // Nothing with every plane once: the last plane's own half-voxel to the face is its
        // share already.
        let far_face = if toward_negative { -0.5 } else { n as f32 - 0.5 };
        last.share += (far_face - last.w).abs() - 0.5 * h;
    }
    if let Some(near) = near {
        out.insert(0, near);
    }
    out
}

/// The sample at `w` (inside the volume) between the two planes around it, the nearer to the
/// eye first, standing for `share` of a voxel.
fn between_planes(n: usize, w: f32, toward_negative: bool, share: f32) -> PlaneSample {
    let w = w.clamp(0.0, (n - 1) as f32);
    let (k, t, other) = if toward_negative {
        let k = w.ceil() as usize;
        (k, k as f32 - w, k.checked_sub(1))
    } else {
        let k = w.floor() as usize;
        (k, w - k as f32, (k + 1 < n).then_some(k + 1))
    };
    match other {
        Some(o) if t > 0.0 => PlaneSample { k, other: Some((o, t)), w, cell: o.min(k), share },
        _ => PlaneSample { k, other: None, w, cell: k, share },
    }
}

/// Which voxel rows of a plane a band reads, and where: rows `low_cell..` across v (those
/// `needed`), cells `first_cell..=last_cell` across u, `count` voxels each.
#[derive(Debug, Clone, Copy)]
struct RowsRead {
    low_cell: usize,
    first_cell: usize,
    last_cell: usize,
    count: usize,
    plane_len: usize,
    span_width: usize,
}

/// Plane `k`'s needed voxel rows, resampled along u at the pixels' positions (`cells`,
/// `fractions`) into `out`, channel by channel; and their depths, where the volume has them.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn resample_plane(
    region: &Region,
    k: usize,
    read: RowsRead,
    needed: &[bool],
    cells: &[u32],
    fractions: &[f32],
    converted: &mut [f32],
    out: &mut [f32],
    mut depths: Option<(&[u16], &mut [f32])>,
    vectors: Vectors,
    prefetch_next: bool,
) {
    let RowsRead { low_cell, first_cell, last_cell, count, plane_len, span_width } = read;
    let strides = region.strides;
    let plane = k * strides[2];
    // The next plane's rows are about these: fetched now, they arrive while this one blends.
    let next_plane = if !prefetch_next {
        None
    } else if region.plan.toward_negative {
        plane.checked_sub(strides[2])
    } else {
        Some(plane + strides[2])
    };
    for (row, out) in out.chunks_exact_mut(4 * span_width).take(needed.len()).enumerate() {
        if !needed[row] {
            continue;
        }
        if let Some((stored, depths)) = depths.as_mut() {
            let ds = region.depth_strides;
            let base = k * ds[2] + (low_cell + row) * ds[1] + first_cell * ds[0];
            let out = &mut depths[row * span_width..][..span_width];
            resample_depths(&stored[base..], ds[0], cells, fractions, out);
        }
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
            count,
        };
        #[cfg(target_arch = "x86_64")]
        match vectors {
            // SAFETY: `vectors` names only what the level, which the CPU supports, has.
            Vectors::Avx512 if strides[0] == 1 => unsafe {
                resample_row_avx512(voxel_row, region.voxels.len() - voxel_row.base, cells, fractions, out);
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_samples_shares_cover_the_ray_from_the_eye_to_the_far_face() {
        // Whatever the spacing (samples between the planes, every plane, every third), the
        // shares add up to the stretch of ray inside the cube in front of the eye, along w in
        // voxels: n from outside, and from the eye to the far face from inside; every sample in
        // front of the eye, nearest first, inside the volume.
        let n = 32;
        let spacings = [
            Spacing::PLANES,
            Spacing { per_voxel: 3, stride: 1 },
            Spacing { per_voxel: 1, stride: 2 },
            Spacing { per_voxel: 1, stride: 3 },
        ];
        for spacing in spacings {
            for toward_negative in [false, true] {
                for eye in [-40.0f32, -0.5, 0.0, 3.0, 7.25, 15.5, 30.9, 31.0, 70.0] {
                    let along = samples_along_w(n, eye, toward_negative, spacing, true);
                    let (near_face, far_face) =
                        if toward_negative { (n as f32 - 0.5, -0.5) } else { (-0.5, n as f32 - 0.5) };
                    let start = if toward_negative { eye.min(near_face) } else { eye.max(near_face) };
                    let inside = if toward_negative { start - far_face } else { far_face - start };
                    let total: f32 = along.iter().map(|s| s.share).sum();
                    let what = format!("{spacing:?}, toward -w {toward_negative}, eye at {eye}");
                    if inside <= 0.0 || along.is_empty() {
                        // Past the far face, or in front of no plane (within its last half voxel).
                        assert!(total <= 0.5 + 1e-4, "{what}: {total}");
                        continue;
                    }
                    assert!((total - inside).abs() < 1e-3, "{what}: shares {total}, inside {inside}");
                    let ahead = |w: f32| if toward_negative { w < eye } else { w > eye };
                    assert!(
                        along.iter().all(|s| ahead(s.w) && (0.0..=(n - 1) as f32).contains(&s.w)),
                        "{what}: {:?}",
                        &along[..3]
                    );
                    let distances: Vec<f32> = along.iter().map(|s| (s.w - eye).abs()).collect();
                    assert!(distances.windows(2).all(|d| d[0] < d[1]), "{what}: {distances:?}");
                }
            }
        }
    }
}

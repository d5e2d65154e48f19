//! The slice-ordered caster (`Caster::Slices`): the shear-warp factorisation of Lacroute and Levoy
//! (1994, "Fast volume rendering using a shear-warp factorization of the viewing
//! transformation", SIGGRAPH), with its intermediate image in slope space so that the eye may be
//! inside the cube. Not the `thesis` bits: it is within the fidelity bound of
//! [`crate::render::reference::render`] instead (tested from outside and inside the cloud).
//!
//! - **Regions.** Each pixel's ray belongs to the region of its dominant axis w and its sign;
//!   the other two axes (u, v) span the voxel planes across w. A ray crosses the plane at voxel
//!   centre k where `u = e_u + (k - e_w) g_u` with the slopes `g = d_u / d_w`, `d_v / d_w` in
//!   [-1, 1]. So the samples of every ray lie on the voxel planes, where the trilinear sample is
//!   bilinear, and they are one voxel apart along w: `h sqrt(1 + g_u^2 + g_v^2)` along the ray,
//!   whose blending factors ([`Blend::for_step`]) each intermediate pixel keeps.
//! - **The intermediate image** is a grid in slope space, as fine as the screen's pixels on the
//!   image plane at distance 1 (so coarser than them toward the edges of a wide view, where slope
//!   space stretches), but no finer than a voxel at the farthest plane. Each plane maps onto it
//!   by a scale and a shift, the same for every pixel of a row, so a plane is resampled row by
//!   row: each voxel row resampled along u (at AVX-512, sixteen pixels pick their neighbours'
//!   16-bit words from a row of neighbouring voxels by permutations; otherwise, and for strided
//!   rows, the row is converted once into channel planes and eight pixels pick from those by one
//!   permutation a channel), then each intermediate row as the blend of two such rows with one
//!   weight, blended front to back into the row's pixels in vector lanes. A band's rows end as
//!   pixels, so that the warp reads neighbours in one run.
//! - **Skipped work.** Rows whose 8^3 blocks are empty ([`RenderVolume`]'s map) are not read,
//!   and a row stops at pixels whose transmittance is below [`TERMINATION`] at its ends.
//! - **The warp.** Each screen pixel reads its region's intermediate image bilinearly at its own
//!   slopes.
//!
//! Bands of intermediate rows are independent, so they run over all cores; every band computes
//! its planes' tables itself, so the image does not depend on the thread count, and the kernels
//! are plain lane-wise arithmetic (no fused multiply-adds), the same at every SIMD level.

use glam::Vec3;
use rayon::prelude::*;

use super::Canvas;
use super::march::TERMINATION;
use super::storage::{BLOCK_SHIFT, RenderVolume};
use crate::error::{Error, Result};
use crate::params::{RenderParams, THESIS_STEP};
use crate::render::camera::RayGenerator;
use crate::render::{ALPHA_PER_STEP, COLOUR_PER_STEP};
use crate::sys::progress::{Progress, Stage};
use crate::sys::simd::{Level, kernel};

/// Intermediate rows a task blends through every plane.
const BAND_ROWS: usize = 32;

/// The in-plane axes (u, v) across each dominant axis w, u the one with the smaller stride.
const IN_PLANE: [(usize, usize); 3] = [(1, 2), (0, 2), (0, 1)];

/// The region of a pixel whose ray misses the cube.
const MISSES: u8 = u8::MAX;

/// `i as f32` for an index below 2^31 (every image and volume here), through i32, which converts
/// in vector lanes at every level (a usize does not before AVX-512): the same value.
#[inline(always)]
fn float(i: usize) -> f32 {
    i as i32 as f32
}

/// `x as usize` for a value in [0, 2^31) (or NaN, which gives 0 either way), through i32 as
/// [`float`] is: the same index.
#[inline(always)]
fn index(x: f32) -> usize {
    x as i32 as usize
}

/// The rays of one image, as [`RayGenerator::direction`] makes them (not normalised: only their
/// ratios matter here).
#[derive(Debug, Clone, Copy)]
struct Rays {
    eye: [f32; 3],
    forward: [f32; 3],
    right: [f32; 3],
    up: [f32; 3],
    width: usize,
    height: usize,
}

kernel!(fn classify_row => classify_row_body(rays: &Rays, j: usize, regions: &mut [u8], slopes: &mut [[f32; 2]]));

/// Where the ray of each pixel of row `j` falls: its region (`2 w + 1` where it runs toward -w;
/// [`MISSES`] where it does not meet the cube) and its slopes (g_u, g_v). Branch-free, so that it
/// runs in vector lanes across the row.
#[inline(always)]
fn classify_row_body(rays: &Rays, j: usize, regions: &mut [u8], slopes: &mut [[f32; 2]]) {
    let Rays { eye, forward, right, up, width, height } = *rays;
    let sy = 1.0 - (j as f32 + 0.5) / height as f32 * 2.0;
    for (i, (region, slope)) in regions.iter_mut().zip(slopes.iter_mut()).enumerate().take(width) {
        let sx = (float(i) + 0.5) / width as f32 * 2.0 - 1.0;
        let d: [f32; 3] = std::array::from_fn(|c| forward[c] + right[c] * sx + up[c] * sy);
        // The slab test of `intersect_cube`: the stretch of the ray inside each pair of faces.
        let (mut near, mut far) = (f32::NEG_INFINITY, f32::INFINITY);
        for c in 0..3 {
            let (a, b) = ((-1.0 - eye[c]) / d[c], (1.0 - eye[c]) / d[c]);
            near = near.max(a.min(b));
            far = far.min(a.max(b));
        }
        let hit = near.max(0.0) < far && far.is_finite();
        let [ax, ay, az] = d.map(f32::abs);
        let x_major = ax >= ay && ax >= az;
        let y_major = !x_major && ay >= az;
        // Along w, and across it along u and v (`IN_PLANE`).
        let dw = if x_major {
            d[0]
        } else if y_major {
            d[1]
        } else {
            d[2]
        };
        let du = if x_major { d[1] } else { d[0] };
        let dv = if x_major || y_major { d[2] } else { d[1] };
        let w = if x_major {
            0
        } else if y_major {
            2
        } else {
            4
        };
        *region = if hit { w + u8::from(dw < 0.0) } else { MISSES };
        *slope = [du / dw, dv / dw];
    }
}

/// One region's intermediate image: slopes `origin + (a, b) spacing` for a in 0..width and b in
/// 0..height.
#[derive(Debug, Clone, Copy)]
struct Plan {
    axis: usize,
    toward_negative: bool,
    origin: [f32; 2],
    spacing: f32,
    width: usize,
    height: usize,
}

impl Plan {
    /// The plan covering slopes in [low, high] with a pixel's margin, for `region`.
    fn new(region: usize, low: [f32; 2], high: [f32; 2], spacing: f32) -> Self {
        let origin = low.map(|l| l - spacing);
        let count = |i: usize| ((high[i] - origin[i]) / spacing).ceil() as usize + 2;
        Plan {
            axis: region / 2,
            toward_negative: region % 2 == 1,
            origin,
            spacing,
            width: count(0),
            height: count(1),
        }
    }

    /// The intermediate image (rows of pixels, each four channels) read bilinearly at slopes `g`.
    #[inline(always)]
    fn read(&self, image: &[f32], g: [f32; 2]) -> [f32; 4] {
        let (a, fa) = self.cell(g[0], 0, self.width);
        let (b, fb) = self.cell(g[1], 1, self.height);
        self.read_cell(image, a, fa, b, fb)
    }

    /// The intermediate image read bilinearly in the cell (a, b) at fractions (fa, fb).
    #[inline(always)]
    fn read_cell(&self, image: &[f32], a: usize, fa: f32, b: usize, fb: f32) -> [f32; 4] {
        let near = &image[4 * (self.width * b + a)..][..8];
        let far = &image[4 * (self.width * (b + 1) + a)..][..8];
        // A loop, not `std::array::from_fn`: the compiler left that one's closure machinery out
        // of line, and a call per channel was most of the warp's time (`perf`).
        let mut pixel = [0.0; 4];
        for (c, out) in pixel.iter_mut().enumerate() {
            let (lower, upper) =
                (near[c] + fa * (near[4 + c] - near[c]), far[c] + fa * (far[4 + c] - far[c]));
            *out = lower + fb * (upper - lower);
        }
        pixel
    }

    /// Slope `g` along image axis `i` of `count` pixels, clamped to the image, as its cell (at most
    /// count - 2) and the fraction toward the next pixel.
    #[inline(always)]
    fn cell(&self, g: f32, i: usize, count: usize) -> (usize, f32) {
        let x = ((g - self.origin[i]) / self.spacing).clamp(0.0, (count - 1) as f32);
        let cell = index(x).min(count - 2);
        (cell, x - float(cell))
    }
}

kernel!(fn warp_row => warp_row_body(rays: &Rays, j: usize, images: &[Option<(Plan, Vec<f32>)>], row: &mut [[f32; 4]], regions: &mut [u8], slopes: &mut [[f32; 2]]));

/// Row `j` of the screen, each pixel read from its region's intermediate image at its slopes.
#[inline(always)]
fn warp_row_body(
    rays: &Rays,
    j: usize,
    images: &[Option<(Plan, Vec<f32>)>],
    row: &mut [[f32; 4]],
    regions: &mut [u8],
    slopes: &mut [[f32; 2]],
) {
    classify_row_body(rays, j, regions, slopes);
    // Pixels in runs: where a run's rays all fall in one region, its cells are found first, in
    // vector lanes, and then read (the same arithmetic as one pixel at a time, 10-15 % less time
    // for the warp, measured on a 32^3 frame, which is mostly warp).
    const RUN: usize = 32;
    let mut at = [(0usize, 0.0f32, 0usize, 0.0f32); RUN];
    let mut start = 0;
    while start < row.len() {
        let end = (start + RUN).min(row.len());
        let region = regions[start];
        let same = regions[start..end].iter().all(|&r| r == region);
        match images.get(usize::from(region)) {
            Some(Some((plan, image))) if same => {
                for (cell, &g) in at.iter_mut().zip(&slopes[start..end]) {
                    let (a, fa) = plan.cell(g[0], 0, plan.width);
                    let (b, fb) = plan.cell(g[1], 1, plan.height);
                    *cell = (a, fa, b, fb);
                }
                for (pixel, &(a, fa, b, fb)) in row[start..end].iter_mut().zip(at.iter()) {
                    *pixel = plan.read_cell(image, a, fa, b, fb);
                }
            }
            _ => {
                for i in start..end {
                    row[i] = match images.get(usize::from(regions[i])) {
                        Some(Some((plan, image))) => plan.read(image, slopes[i]),
                        // A ray that misses the cube, or (in a reused canvas) one of no region.
                        _ => [0.0; 4],
                    };
                }
            }
        }
        start = end;
    }
}

/// Renders like [`crate::render::reference::render`] by slices; also counts the samples blended.
pub(super) fn render(
    volume: &RenderVolume,
    rays: &RayGenerator,
    params: &RenderParams,
    level: Level,
    progress: &dyn Progress,
    canvas: &mut Canvas,
) -> Result<u64> {
    if volume.has_fronts() {
        return Err(Error::invalid(
            "caster",
            "rays for fronts at render time (slices renders baked emission only)",
            "slices",
        ));
    }
    let (width, height) = (params.width as usize, params.height as usize);
    let eye = rays.eye();
    let (forward, right, up) = rays.basis();
    let rays = Rays {
        eye: eye.to_array(),
        forward: forward.to_array(),
        right: right.to_array(),
        up: up.to_array(),
        width,
        height,
    };
    // Each region's slopes over the pixels whose rays meet the cube.
    let empty_bounds = [([f32::MAX; 2], [f32::MIN; 2]); 6];
    let bounds = (0..height)
        .into_par_iter()
        .map_init(
            || (vec![MISSES; width], vec![[0.0f32; 2]; width]),
            |(regions, slopes), j| {
                classify_row(level, &rays, j, regions, slopes);
                let mut bounds = empty_bounds;
                for (&region, g) in regions.iter().zip(slopes.iter()) {
                    if let Some((low, high)) = bounds.get_mut(usize::from(region)) {
                        for c in 0..2 {
                            low[c] = low[c].min(g[c]);
                            high[c] = high[c].max(g[c]);
                        }
                    }
                }
                bounds
            },
        )
        .reduce(
            || empty_bounds,
            |mut a, b| {
                for (x, y) in a.iter_mut().zip(b) {
                    for c in 0..2 {
                        x.0[c] = x.0[c].min(y.0[c]);
                        x.1[c] = x.1[c].max(y.1[c]);
                    }
                }
                a
            },
        );
    // The screen's pixel pitch on the image plane at distance 1, where slopes are positions; but
    // no finer than a voxel at the farthest plane in front, where the volume holds no more.
    let pitch = 2.0 * up.length() / height as f32;
    let n = volume.size as f32;
    let eye_voxels = eye.to_array().map(|p| (p + 1.0) * 0.5 * n - 0.5);
    let spacing = |region: usize| {
        let e = eye_voxels[region / 2];
        let farthest = if region % 2 == 1 { e } else { n - 1.0 - e };
        pitch.max(1.0 / farthest.max(1.0))
    };
    let plans: Vec<Option<Plan>> = bounds
        .iter()
        .enumerate()
        .map(|(region, &(low, high))| {
            (low[0] <= high[0]).then(|| Plan::new(region, low, high, spacing(region)))
        })
        .collect();
    let bands: u64 = plans.iter().flatten().map(|p| p.height.div_ceil(BAND_ROWS) as u64).sum();
    progress.start(Stage::Render, bands + 1);
    // Views along x read a copy with rows along y, where the canvas keeps one; kept whether or
    // not the frame fails, so that a failure costs no new copy.
    let along_x = canvas.take_voxels_along_x(volume, plans[0].is_some() || plans[1].is_some());
    let cast =
        blend_and_warp(volume, &plans, eye, along_x.as_deref(), &rays, params, level, progress, canvas);
    canvas.keep_voxels_along_x(volume, along_x);
    let samples = cast?;
    progress.advance(1);
    progress.finish();
    Ok(samples)
}

/// The frame of `plans`: each region's bands blended, then the screen warped from them into the
/// canvas's image; the samples blended.
#[allow(clippy::too_many_arguments)]
fn blend_and_warp(
    volume: &RenderVolume,
    plans: &[Option<Plan>],
    eye: Vec3,
    along_x: Option<&[[u16; 4]]>,
    rays: &Rays,
    params: &RenderParams,
    level: Level,
    progress: &dyn Progress,
    canvas: &mut Canvas,
) -> Result<u64> {
    let width = params.width as usize;
    let regions: Vec<Option<Region>> =
        plans.iter().map(|plan| plan.map(|plan| Region::new(volume, plan, eye, along_x))).collect();
    let mut images: Vec<Option<(Plan, Vec<f32>)>> = Vec::with_capacity(6);
    for &plan in plans {
        images.push(match plan {
            Some(plan) => {
                Some((plan, intermediate_image(&mut canvas.intermediate, 4 * plan.width * plan.height)?))
            }
            None => None,
        });
    }
    // Every region's bands in one pool of tasks, so that a small region does not leave cores
    // idle at its end.
    let mut tasks: Vec<(&Region, usize, &mut [f32])> = Vec::new();
    for (region, image) in regions.iter().zip(images.iter_mut()) {
        if let (Some(region), Some((plan, image))) = (region, image) {
            for (band, rows) in image.chunks_mut(4 * plan.width * BAND_ROWS).enumerate() {
                tasks.push((region, band * BAND_ROWS, rows));
            }
        }
    }
    let vectors = Vectors::at(level);
    let samples: u64 = tasks
        .into_par_iter()
        .map_init(Scratch::default, |scratch, (region, first_row, rows)| {
            let counted = blend_band(level, region, first_row, rows, scratch, vectors);
            progress.advance(1);
            counted
        })
        .sum();
    // The warp: each pixel reads its region's image at its own slopes.
    let pixels = canvas.pixels(params.width, params.height)?;
    pixels.par_chunks_mut(width).enumerate().for_each_init(
        || (vec![MISSES; width], vec![[0.0f32; 2]; width]),
        |(regions, slopes), (j, row)| warp_row(level, rays, j, &images, row, regions, slopes),
    );
    // This frame's images are the spares for the next; others left over are given back, so
    // that the canvas holds at most one frame's.
    canvas.intermediate = images.into_iter().flatten().map(|(_, image)| image).collect();
    Ok(samples)
}

/// A zeroed intermediate image of `len` floats: a spare buffer of the canvas's if one is large
/// enough, otherwise a fresh one.
fn intermediate_image(spares: &mut Vec<Vec<f32>>, len: usize) -> Result<Vec<f32>> {
    const WHAT: &str = "the slice caster's intermediate image";
    // The smallest that is large enough, so that regions whose sizes trade places keep theirs.
    let fits = spares.iter().enumerate().filter(|(_, spare)| spare.capacity() >= len);
    match fits.min_by_key(|(_, spare)| spare.capacity()).map(|(at, _)| at) {
        Some(at) => {
            let mut image = spares.swap_remove(at);
            image.clear();
            image.resize(len, 0.0);
            Ok(image)
        }
        None => crate::sys::alloc::filled(len, 0.0f32, WHAT),
    }
}

/// For each block row across u (indexed by its v and w blocks), the cells along u its non-empty
/// blocks cover: `[first, end)`, empty where `first == end`.
fn block_row_spans(volume: &RenderVolume, axis: usize) -> Vec<(usize, usize)> {
    let blocks = volume.blocks_per_axis;
    let (u, v) = IN_PLANE[axis];
    let mut spans = vec![(0, 0); blocks * blocks];
    for bw in 0..blocks {
        for bv in 0..blocks {
            let lit = |bu: usize| {
                let mut cell = [0; 3];
                (cell[u], cell[v], cell[axis]) = (bu << BLOCK_SHIFT, bv << BLOCK_SHIFT, bw << BLOCK_SHIFT);
                !volume.block_empty(cell)
            };
            if let (Some(first), Some(last)) =
                ((0..blocks).find(|&b| lit(b)), (0..blocks).rev().find(|&b| lit(b)))
            {
                spans[bv + blocks * bw] = (first << BLOCK_SHIFT, (last + 1) << BLOCK_SHIFT);
            }
        }
    }
    spans
}

/// What every band of one region reads: the volume along the region's axes.
struct Region<'a> {
    volume: &'a RenderVolume,
    /// The volume's voxels, or for a region along x a copy with its rows along y where one is
    /// kept ([`RenderVolume::voxels_along_x`]).
    voxels: &'a [[u16; 4]],
    plan: Plan,
    /// The eye in voxel coordinates (voxel centres at integers), as (u, v, w).
    eye: [f32; 3],
    /// Storage strides along u, v and w.
    strides: [usize; 3],
    spans: Vec<(usize, usize)>,
    /// Quantised units to blending factors at the thesis's step: colour, colour, colour, opacity.
    factors: [f32; 4],
}

impl<'a> Region<'a> {
    fn new(volume: &'a RenderVolume, plan: Plan, eye: Vec3, along_x: Option<&'a [[u16; 4]]>) -> Region<'a> {
        let n = volume.size;
        let (u, v) = IN_PLANE[plan.axis];
        let voxel = |p: f32| (p + 1.0) * 0.5 * n as f32 - 0.5;
        let strides_xyz = [1, volume.stride_y, volume.stride_z];
        let (voxels, strides) = match along_x {
            Some(voxels) if plan.axis == 0 => (voxels, [1, volume.stride_y, volume.stride_z]),
            _ => (&volume.voxels[..], [strides_xyz[u], strides_xyz[v], strides_xyz[plan.axis]]),
        };
        let factors =
            std::array::from_fn(|c| volume.scale[c] * if c < 3 { COLOUR_PER_STEP } else { ALPHA_PER_STEP });
        Region {
            volume,
            plan,
            eye: [voxel(eye[u]), voxel(eye[v]), voxel(eye[plan.axis])],
            voxels,
            strides,
            spans: block_row_spans(volume, plan.axis),
            factors,
        }
    }
}

/// The `a` in 0..count where `origin + a step` lies in [low, high], computed as the tables are.
fn span(origin: f32, step: f32, low: f32, high: f32, count: usize) -> (usize, usize) {
    let inside = |a: usize| (low..=high).contains(&(origin + a as f32 * step));
    if step == 0.0 {
        return if inside(0) { (0, count) } else { (0, 0) };
    }
    // The real interval of a, then each end moved by the exact test past rounding: a step or two.
    let (from, to) = if step > 0.0 { (low, high) } else { (high, low) };
    let (from, to) = ((from - origin) / step, (to - origin) / step);
    let (mut first, mut end) =
        (from.ceil().clamp(0.0, count as f32) as usize, (to.floor() + 1.0).clamp(0.0, count as f32) as usize);
    end = end.max(first);
    while first > 0 && inside(first - 1) {
        first -= 1;
    }
    while first < end && !inside(first) {
        first += 1;
    }
    while end < count && inside(end) {
        end += 1;
    }
    while end > first && !inside(end - 1) {
        end -= 1;
    }
    (first, end)
}

/// A position along an axis of `n` voxels, clamped to the voxel centres, as its cell (at most
/// n - 2) and the fraction toward the next voxel.
#[inline(always)]
fn cell(p: f32, n: usize) -> (usize, f32) {
    let p = p.clamp(0.0, (n - 1) as f32);
    let c = index(p).min(n - 2);
    (c, p - float(c))
}

/// An intermediate row's four channels, each `width` pixels.
fn channel_rows(row: &mut [f32], width: usize) -> [&mut [f32]; 4] {
    let (red, rest) = row.split_at_mut(width);
    let (green, rest) = rest.split_at_mut(width);
    let (blue, alpha) = rest.split_at_mut(width);
    [red, green, blue, alpha]
}

/// `count` voxels of storage from index `base`, `stride` apart.
#[derive(Debug, Clone, Copy)]
struct VoxelRow<'a> {
    voxels: &'a [[u16; 4]],
    base: usize,
    stride: usize,
    count: usize,
}

impl VoxelRow<'_> {
    /// Voxels `from..count` into four channel planes.
    #[inline(always)]
    fn convert_from(&self, from: usize, [red, green, blue, alpha]: [&mut [f32]; 4]) {
        for i in from..self.count {
            let voxel = self.voxels[self.base + i * self.stride].map(f32::from);
            (red[i], green[i], blue[i], alpha[i]) = (voxel[0], voxel[1], voxel[2], voxel[3]);
        }
    }
}

/// The row's voxels as four channel planes of `plane_len` floats each in `out` (each plane's
/// tail beyond the row left as it is).
#[inline(always)]
fn convert_row(row: VoxelRow, plane_len: usize, out: &mut [f32]) {
    row.convert_from(0, channel_rows(&mut out[..4 * plane_len], plane_len));
}

/// [`convert_row`] in 128-bit vectors, four voxels turned into the four channel planes at a time.
///
/// # Safety
/// The CPU has AVX2 (the caller's level says so).
#[cfg(target_arch = "x86_64")]
#[inline(always)]
unsafe fn convert_row_avx2(row: VoxelRow, plane_len: usize, out: &mut [f32]) {
    use std::arch::x86_64::*;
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

/// Pixels `range` of a row resampled from its converted voxels (channel planes of `plane_len`):
/// pixel a lies `fractions[a]` of the way from voxel `cells[a]` to the next.
#[inline(always)]
fn resample_pixels(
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

/// [`resample_pixels`] for the whole row, eight pixels at a time where their voxels lie within
/// eight of each other: each channel's two neighbours picked from two loads by one permutation
/// each. The same operations in the same order, so the same bits.
///
/// # Safety
/// The CPU has AVX2 (the caller's level says so).
#[cfg(target_arch = "x86_64")]
#[inline(always)]
unsafe fn resample_row_avx2(
    converted: &[f32],
    plane_len: usize,
    cells: &[u32],
    fractions: &[f32],
    out: &mut [f32],
) {
    use std::arch::x86_64::*;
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

/// [`resample_pixels`] read straight from the voxels of `row`, unconverted: the scalar twin of
/// [`resample_row_avx512`].
#[cfg_attr(not(target_arch = "x86_64"), allow(dead_code))]
#[inline(always)]
fn resample_voxels(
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
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f,avx512bw,avx512vl,avx512dq,avx2")]
unsafe fn resample_row_avx512(
    row: VoxelRow,
    readable: usize,
    cells: &[u32],
    fractions: &[f32],
    out: &mut [f32],
) {
    use std::arch::x86_64::*;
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

/// The vector kernels that resample voxel rows at a level.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Vectors {
    None,
    /// Rows converted into channel planes, eight pixels picking from them by a permutation.
    Avx2,
    /// Contiguous rows resampled from their voxels sixteen pixels at a time; strided ones as at
    /// AVX2.
    Avx512,
}

impl Vectors {
    /// The kernels `level` runs, where the CPU supports it.
    fn at(level: Level) -> Vectors {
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

/// A task's working buffers, kept from band to band (fresh ones would each be pages the kernel
/// zeroes: a fifth of a frame's time, `perf`).
#[derive(Default)]
struct Scratch {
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

kernel!(fn blend_band => blend_band_body(region: &Region, first_row: usize, rows: &mut [f32], scratch: &mut Scratch, vectors: Vectors) -> u64);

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

#[cfg(test)]
mod tests {
    use glam::Vec3;
    use proptest::prelude::*;

    use super::*;
    use crate::grid::{Emission, Volume};
    use crate::params::{Camera, Caster, Preset};
    use crate::render::Image;
    use crate::render::fast::{render, render_at, render_counted};
    use crate::sys::compare::psnr_u8;
    use crate::sys::progress::Silent;

    /// The preset's gas at `size`, baked with its stars (the default's placed from the gas).
    fn scene(size: usize, preset: Preset) -> Emission {
        let gas = crate::generate(&crate::GasParams { size, ..preset.gas() }, &Silent).unwrap();
        let mut params = preset.emission_params();
        if preset == Preset::Default {
            params = params.with_star(crate::bake::placement::auto_star(&gas));
        }
        crate::bake(&gas, &params, &Silent).unwrap()
    }

    fn slices(preset: Preset, width: u32, height: u32) -> RenderParams {
        RenderParams {
            width,
            height,
            detail: 0.0,
            fronts: 0.0,
            caster: Caster::Slices,
            ..preset.render_params()
        }
    }

    const OUTSIDE: Vec3 = Vec3::new(1.3, 0.75, 2.2);
    const INSIDE: Vec3 = Vec3::new(0.1, 0.05, 0.2);
    /// Outside and inside on the negative sides, so that rays run toward +w.
    const OUTSIDE_BELOW: Vec3 = Vec3::new(-2.1, -0.9, -1.6);
    const INSIDE_BELOW: Vec3 = Vec3::new(-0.15, -0.1, -0.2);
    /// Looking down a diagonal from a corner, where the view splits between three regions.
    const CORNER: Vec3 = Vec3::new(2.0, 1.9, 2.1);

    #[test]
    fn slices_stay_within_the_fidelity_bound_of_the_reference() {
        // At 96^3 and up. Coarser volumes seen from inside differ more (41 dB at 48^3 and 64^3 for
        // the default gas): a plane a voxel apart misses more of a ray's way through the voxels.
        for preset in Preset::ALL {
            let emission = scene(96, preset);
            let volume = RenderVolume::new(&emission).unwrap();
            let params = slices(preset, 128, 96);
            let reference_params = RenderParams { caster: Caster::Rays, ..params.clone() };
            for eye in [OUTSIDE, INSIDE, CORNER, OUTSIDE_BELOW, INSIDE_BELOW] {
                let camera = Camera { eye, ..Camera::default() };
                let reference =
                    crate::render::reference::render(&emission, &camera, &reference_params, &Silent).unwrap();
                let (image, samples) =
                    render_counted(&volume, &camera, &params, crate::sys::simd::active(), &Silent).unwrap();
                assert!(samples > 10_000, "{preset:?} from {eye}: {samples} samples");
                let to8 = |image: &Image| crate::tonemap::to_rgb8(image, &preset.tone_params()).unwrap();
                let psnr = psnr_u8(&to8(&reference), &to8(&image));
                assert!(psnr >= 45.0, "{preset:?} from {eye}: {psnr:.1} dB");
            }
        }
    }

    #[test]
    fn slices_give_the_same_image_at_every_level_and_thread_count() {
        let volume = RenderVolume::new(&scene(32, Preset::Thesis)).unwrap();
        // Widths that are not a multiple of any vector's lanes; on the smaller screen neighbouring
        // pixels lie more than a voxel apart on the far planes, so eight pixels span more than
        // eight voxels (the permutation's fallback).
        for (eye, (width, height)) in
            [OUTSIDE, INSIDE, CORNER].into_iter().flat_map(|e| [(e, (61, 45)), (e, (23, 9))])
        {
            let params = slices(Preset::Thesis, width, height);
            let camera = Camera { eye, ..Camera::default() };
            let scalar = crate::sys::same_on_one_thread_and_three(|| {
                render_counted(&volume, &camera, &params, Level::Scalar, &Silent).unwrap()
            });
            for level in crate::sys::simd::levels_under_test("slices_give_the_same_image_at_every_level") {
                let image = render_counted(&volume, &camera, &params, level, &Silent).unwrap();
                assert_eq!(image, scalar, "{level:?} from {eye} at {width}x{height}");
            }
        }
    }

    /// The side, voxel and volume of a uniform cube, and its opacity factor q a voxel along an axis.
    fn uniform_cube() -> (usize, [f32; 4], RenderVolume, f64) {
        let (n, voxel) = (16, [0.5, 0.25, 0.125, 0.4]);
        let volume =
            RenderVolume::new(&Emission(Volume::from_voxels(n, vec![voxel; n * n * n]).unwrap())).unwrap();
        let q = f64::from(ALPHA_PER_STEP) * (2.0 / n as f64 / f64::from(THESIS_STEP)) * f64::from(voxel[3]);
        (n, voxel, volume, q)
    }

    #[test]
    fn a_uniform_cube_seen_along_an_axis_follows_the_closed_form() {
        // Every plane adds the same sample: after K planes of opacity factor q, the opacity is
        // 1 - (1 - q)^K and the light c f (1 - (1 - q)^K) / q, where f and q are the thesis's
        // factors scaled to a voxel's length (the ray runs along z, so its slopes are 0).
        let (n, voxel, volume, q) = uniform_cube();
        let camera = Camera { eye: Vec3::new(0.0, 0.0, 40.0), fov_y_degrees: 0.5, ..Camera::default() };
        let image =
            render_at(&volume, &camera, &slices(Preset::Thesis, 9, 9), Level::Scalar, &Silent).unwrap();
        let ratio = 2.0 / n as f64 / f64::from(THESIS_STEP);
        let opacity = 1.0 - (1.0 - q).powi(n as i32);
        let centre = image.pixels[4 * 9 + 4];
        assert!((f64::from(centre[3]) - opacity).abs() < 1e-5, "{} against {opacity}", centre[3]);
        for c in 0..3 {
            let light = f64::from(voxel[c]) * f64::from(COLOUR_PER_STEP) * ratio * opacity / q;
            assert!(
                (f64::from(centre[c]) - light).abs() < 1e-5 * light.max(1.0),
                "channel {c}: {} against {light}",
                centre[c]
            );
        }
    }

    #[test]
    fn an_eye_inside_blends_the_gas_in_front_of_it_and_no_more() {
        // From inside a uniform cube, looking along +z: the ray's way to the far face is
        // L = n - 1/2 - e voxels (e the eye's voxel coordinate), and the first plane in front
        // stands for the stretch from the eye, so the opacity is 1 - (1 - s q) (1 - q)^(K - 1)
        // over the K planes in front, s = L - (K - 1). Continuous in e: no jump of half a voxel
        // as the eye crosses a plane or the middle between two.
        let (n, _, volume, q) = uniform_cube();
        for e in [7.0f32, 7.25, 7.45, 7.5, 7.55, 7.75, 8.0] {
            let z = (e + 0.5) / n as f32 * 2.0 - 1.0;
            let camera = Camera {
                eye: Vec3::new(0.0, 0.0, z),
                target: Vec3::new(0.0, 0.0, 1.0),
                fov_y_degrees: 1.0,
                ..Camera::default()
            };
            let image =
                render_at(&volume, &camera, &slices(Preset::Thesis, 9, 9), Level::Scalar, &Silent).unwrap();
            let length = n as f64 - 0.5 - f64::from(e);
            let planes = (n - 1) as f64 - f64::from(e).floor();
            let first = length - (planes - 1.0);
            let opacity = 1.0 - (1.0 - first * q) * (1.0 - q).powf(planes - 1.0);
            let got = f64::from(image.pixels[4 * 9 + 4][3]);
            // Within 2e-3: the pixel reads intermediate pixels a little off the axis, whose steps
            // are longer by up to 0.2 % here; half a voxel's gas lost would be 2.4e-2.
            assert!((got - opacity).abs() < 2e-3, "eye at {e}: {got} against {opacity}");
        }
    }

    #[test]
    fn slices_refuse_what_they_cannot_cast() {
        // Render-time detail or fronts: the parameters say so, naming the caster.
        let params = RenderParams { caster: Caster::Slices, ..Preset::Default.render_params() };
        let error = params.validate().unwrap_err().to_string();
        assert!(error.starts_with("caster") && error.contains("--detail 0 --fronts 0"), "{error}");
        // A volume made for fronts at render time.
        let density = crate::Density(Volume::from_voxels(8, vec![[0.5, 0.1, 0.1, 0.1]; 512]).unwrap());
        let depths = vec![0.5; 512];
        let bands = crate::render::fronts::Bands::of(&Preset::Default.emission_params());
        let fronts = RenderVolume::with_fronts(&density, &depths, bands).unwrap();
        let error = render(&fronts, &Camera::default(), &slices(Preset::Thesis, 8, 8), &Silent).unwrap_err();
        assert!(error.to_string().starts_with("caster"), "{error}");
    }

    #[test]
    fn a_view_from_inside_falls_into_several_regions() {
        // From inside, with a wide view, rays run along every axis; each of their regions gets
        // an intermediate image, and the pixels still follow the reference.
        let emission = scene(32, Preset::Thesis);
        let volume = RenderVolume::new(&emission).unwrap();
        let camera = Camera {
            eye: Vec3::ZERO,
            target: Vec3::new(1.0, 1.0, 1.0),
            fov_y_degrees: 120.0,
            ..Camera::default()
        };
        let params = slices(Preset::Thesis, 64, 48);
        let rays = RayGenerator::new(&camera, 64, 48).unwrap();
        let (forward, right, up) = rays.basis();
        let rays = Rays {
            eye: [0.0; 3],
            forward: forward.into(),
            right: right.into(),
            up: up.into(),
            width: 64,
            height: 48,
        };
        let mut seen = [false; 6];
        for j in 0..48 {
            let (mut regions, mut slopes) = (vec![MISSES; 64], vec![[0.0; 2]; 64]);
            classify_row(Level::Scalar, &rays, j, &mut regions, &mut slopes);
            for (&r, g) in regions.iter().zip(&slopes) {
                assert!(g.iter().all(|s| s.abs() <= 1.0), "slopes {g:?}");
                seen[usize::from(r)] = true;
            }
        }
        assert_eq!(seen, [true, false, true, false, true, false], "the three axes, all toward +");
        let reference_params = RenderParams { caster: Caster::Rays, ..params.clone() };
        let reference =
            crate::render::reference::render(&emission, &camera, &reference_params, &Silent).unwrap();
        let image = render(&volume, &camera, &params, &Silent).unwrap();
        let to8 = |image: &Image| crate::tonemap::to_rgb8(image, &Preset::Thesis.tone_params()).unwrap();
        let psnr = psnr_u8(&to8(&reference), &to8(&image));
        assert!(psnr >= 45.0, "{psnr:.1} dB");
    }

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

        #[test]
        fn spans_are_exactly_the_positions_inside(
            origin in -300.0f32..300.0,
            step in prop_oneof![-2.0f32..-1e-3, 1e-3f32..2.0, Just(0.0f32)],
            low in -10.0f32..200.0,
            width in 0.0f32..200.0,
            count in 0usize..600,
        ) {
            let high = low + width;
            let (first, end) = span(origin, step, low, high, count);
            let inside = |a: usize| (low..=high).contains(&(origin + a as f32 * step));
            let expected: Vec<usize> = (0..count).filter(|&a| inside(a)).collect();
            let got: Vec<usize> = (first..end).collect();
            prop_assert_eq!(got, expected);
        }
    }
}

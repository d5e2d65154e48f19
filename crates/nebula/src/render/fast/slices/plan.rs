//! The plan of a frame: which region each pixel's ray falls in and at which slopes, each region's
//! intermediate image, and what its bands read of the volume.

use glam::Vec3;

use crate::render::fast::storage::{BLOCK_SHIFT, RenderVolume};
use crate::render::{ALPHA_PER_STEP, COLOUR_PER_STEP};
use crate::sys::simd::kernel;

/// The in-plane axes (u, v) across each dominant axis w, u the one with the smaller stride.
const IN_PLANE: [(usize, usize); 3] = [(1, 2), (0, 2), (0, 1)];

/// The region of a pixel whose ray misses the cube.
pub(super) const MISSES: u8 = u8::MAX;

/// `i as f32` for an index below 2^31 (every image and volume here), through i32, which converts
/// in vector lanes at every level (a usize does not before AVX-512): the same value.
#[inline(always)]
pub(super) fn float(i: usize) -> f32 {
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
///
/// [`RayGenerator::direction`]: crate::render::camera::RayGenerator::direction
#[derive(Debug, Clone, Copy)]
pub(super) struct Rays {
    pub(super) eye: [f32; 3],
    pub(super) forward: [f32; 3],
    pub(super) right: [f32; 3],
    pub(super) up: [f32; 3],
    pub(super) width: usize,
    pub(super) height: usize,
}

kernel!(pub(super) fn classify_row => classify_row_body(rays: &Rays, j: usize, regions: &mut [u8], slopes: &mut [[f32; 2]]));

/// Where the ray of each pixel of row `j` falls: its region (`2 w + 1` where it runs toward -w;
/// [`MISSES`] where it does not meet the cube) and its slopes (g_u, g_v). Branch-free, so that it
/// runs in vector lanes across the row.
#[inline(always)]
pub(super) fn classify_row_body(rays: &Rays, j: usize, regions: &mut [u8], slopes: &mut [[f32; 2]]) {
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
pub(super) struct Plan {
    pub(super) axis: usize,
    pub(super) toward_negative: bool,
    pub(super) origin: [f32; 2],
    pub(super) spacing: f32,
    pub(super) width: usize,
    pub(super) height: usize,
}

impl Plan {
    /// The plan covering slopes in [low, high] with a pixel's margin, for `region`.
    pub(super) fn new(region: usize, low: [f32; 2], high: [f32; 2], spacing: f32) -> Self {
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
    pub(super) fn read(&self, image: &[f32], g: [f32; 2]) -> [f32; 4] {
        let (a, fa) = self.cell(g[0], 0, self.width);
        let (b, fb) = self.cell(g[1], 1, self.height);
        self.read_cell(image, a, fa, b, fb)
    }

    /// The intermediate image read bilinearly in the cell (a, b) at fractions (fa, fb).
    #[inline(always)]
    pub(super) fn read_cell(&self, image: &[f32], a: usize, fa: f32, b: usize, fb: f32) -> [f32; 4] {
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
    pub(super) fn cell(&self, g: f32, i: usize, count: usize) -> (usize, f32) {
        let x = ((g - self.origin[i]) / self.spacing).clamp(0.0, (count - 1) as f32);
        let cell = index(x).min(count - 2);
        (cell, x - float(cell))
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
pub(super) struct Region<'a> {
    pub(super) volume: &'a RenderVolume,
    /// The volume's voxels, or for a region along x a copy with its rows along y where one is
    /// kept ([`RenderVolume::voxels_along_x`]).
    pub(super) voxels: &'a [[u16; 4]],
    pub(super) plan: Plan,
    /// The eye in voxel coordinates (voxel centres at integers), as (u, v, w).
    pub(super) eye: [f32; 3],
    /// Storage strides along u, v and w.
    pub(super) strides: [usize; 3],
    /// The grid axes of u, v and w.
    pub(super) axes: [usize; 3],
    /// The strides along u, v and w of the volume's own layout, which its depths keep (the
    /// copy along x is of the voxels only).
    pub(super) depth_strides: [usize; 3],
    pub(super) spans: Vec<(usize, usize)>,
    /// Quantised units to blending factors at the thesis's step: colour, colour, colour, opacity.
    pub(super) factors: [f32; 4],
    /// Whether a shaded look's detail is dithered along w (`shaded::detail_offsets`).
    pub(super) jitter: bool,
}

impl<'a> Region<'a> {
    pub(super) fn new(
        volume: &'a RenderVolume,
        plan: Plan,
        eye: Vec3,
        along_x: Option<&'a [[u16; 4]]>,
        jitter: bool,
    ) -> Region<'a> {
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
            axes: [u, v, plan.axis],
            depth_strides: [strides_xyz[u], strides_xyz[v], strides_xyz[plan.axis]],
            spans: block_row_spans(volume, plan.axis),
            factors,
            jitter,
        }
    }
}

/// The `a` in 0..count where `origin + a step` lies in [low, high], computed as the tables are.
pub(super) fn span(origin: f32, step: f32, low: f32, high: f32, count: usize) -> (usize, usize) {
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
pub(super) fn cell(p: f32, n: usize) -> (usize, f32) {
    let p = p.clamp(0.0, (n - 1) as f32);
    let c = index(p).min(n - 2);
    (c, p - float(c))
}

#[cfg(test)]
mod tests {
    use proptest::prelude::*;

    use super::*;

    proptest! {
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

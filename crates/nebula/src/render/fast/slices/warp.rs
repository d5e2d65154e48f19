//! The warp: each screen pixel read from its region's intermediate image at its own slopes.

use super::plan::{Plan, Rays, classify_row_body};
use crate::sys::simd::kernel;

kernel!(pub(super) fn warp_row => warp_row_body(rays: &Rays, j: usize, images: &[Option<(Plan, Vec<f32>)>], row: &mut [[f32; 4]], regions: &mut [u8], slopes: &mut [[f32; 2]]));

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

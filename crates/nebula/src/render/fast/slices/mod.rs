//! The slice-ordered caster (`Caster::Slices`): the shear-warp factorisation of Lacroute and Levoy
//! (1994, "Fast volume rendering using a shear-warp factorization of the viewing
//! transformation", SIGGRAPH), with its intermediate image in slope space so that the eye may be
//! inside the cube. Not the `thesis` bits: it is within the fidelity bound of
//! [`crate::render_reference`] instead (tested from outside and inside the cloud).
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
//!
//! [`Blend::for_step`]: crate::render::Blend::for_step
//! [`TERMINATION`]: super::march::TERMINATION

mod blend;
mod plan;
mod resample;
mod shaded;
mod warp;
#[cfg(target_arch = "x86_64")]
mod x86;

use glam::Vec3;
use rayon::prelude::*;

use super::Canvas;
use super::storage::RenderVolume;
use crate::error::Result;
use crate::params::RenderParams;
use crate::render::camera::RayGenerator;
use crate::sys::progress::{Progress, Stage};
use crate::sys::simd::Level;
use blend::{Scratch, blend_band};
use plan::{MISSES, Plan, Rays, Region, classify_row};
use resample::Vectors;
use warp::warp_row;

/// Intermediate rows a task blends through every plane.
const BAND_ROWS: usize = 32;

/// Renders like [`crate::render_reference`] by slices; also counts the samples blended.
pub(super) fn render(
    volume: &RenderVolume,
    rays: &RayGenerator,
    params: &RenderParams,
    level: Level,
    progress: &dyn Progress,
    canvas: &mut Canvas,
) -> Result<u64> {
    let shading = shaded::shading(volume, params)?;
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
    // no finer than a voxel at the farthest plane in front, where the volume holds no more (or,
    // for a shaded look, than the spacing of its samples along w, as its detail and fronts
    // are finer than coarse voxels).
    let pitch = 2.0 * up.length() / height as f32;
    let spacing =
        shading.as_ref().map_or(blend::Spacing::PLANES, |march| blend::Spacing::of(march, volume.size));
    let n = volume.size as f32;
    let eye_voxels = eye.to_array().map(|p| (p + 1.0) * 0.5 * n - 0.5);
    let spacing = |region: usize| {
        let e = eye_voxels[region / 2];
        let farthest = if region % 2 == 1 { e } else { n - 1.0 - e };
        pitch.max(spacing.voxels() / farthest.max(1.0))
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
    let cast = blend_and_warp(
        volume,
        shading.as_ref(),
        &plans,
        eye,
        along_x.as_deref(),
        &rays,
        params,
        level,
        progress,
        canvas,
    );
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
    shading: Option<&super::march::March>,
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
    let regions: Vec<Option<Region>> = plans
        .iter()
        .map(|plan| plan.map(|plan| Region::new(volume, plan, eye, along_x, params.jitter)))
        .collect();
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
            let counted = blend_band(level, region, shading, first_row, rows, scratch, vectors);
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

#[cfg(test)]
mod tests {
    use glam::Vec3;

    use super::*;
    use crate::grid::{Emission, Volume};
    use crate::params::THESIS_STEP;
    use crate::params::{Camera, Caster, Preset};
    use crate::render::Image;
    use crate::render::fast::tests::cast_once;
    use crate::render::{ALPHA_PER_STEP, COLOUR_PER_STEP};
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
            reddening: 0.0,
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
                let reference = crate::render_reference(
                    crate::render::Light::Baked(&emission),
                    &camera,
                    &reference_params,
                    &Silent,
                )
                .unwrap();
                let (image, samples) = cast_once(&volume, &camera, &params, crate::sys::simd::active());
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
                cast_once(&volume, &camera, &params, Level::Scalar)
            });
            for level in crate::sys::simd::levels_under_test("slices_give_the_same_image_at_every_level") {
                let image = cast_once(&volume, &camera, &params, level);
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
        let image = cast_once(&volume, &camera, &slices(Preset::Thesis, 9, 9), Level::Scalar).0;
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
            let image = cast_once(&volume, &camera, &slices(Preset::Thesis, 9, 9), Level::Scalar).0;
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

    /// The default look's gas (unsculpted), its star placed from it, kept as density and depths
    /// for render-time fronts: the volume, and the light the reference caster reads.
    fn fronts_scene(size: usize) -> (crate::Density, Vec<f32>, crate::render::fronts::Bands) {
        let density = crate::generate(&crate::GasParams { size, ..Preset::Default.gas() }, &Silent).unwrap();
        let star = crate::bake::placement::auto_star(&density);
        let params = Preset::Default.emission_params().with_star(star);
        let (_, depths) = crate::bake::bake_keeping_depths(&density, &params, &Silent).unwrap();
        (density, depths, crate::render::fronts::Bands::of(&params))
    }

    #[test]
    fn the_default_look_on_slices_is_as_faithful_as_on_rays() {
        // Against a converged reference (the reference caster at a quarter of the step, without
        // jitter): the slices at the default step are about as close as the rays at it, whose
        // own samples are 35-46 dB from it here (the detail and the fronts are finer than the
        // step); at the reference's step the two casters agree within 40 dB. From outside and
        // inside. With pixels at least half a voxel wide the slices fall behind from outside
        // (41.5 dB against 45.8 at 192x144): the warp reads the intermediate image bilinearly,
        // a filter a pixel wide, where the rays and the reference take each pixel's centre.
        let (density, depths, bands) = fronts_scene(64);
        let volume = RenderVolume::with_fronts(&density, &depths, bands).unwrap();
        let light = crate::render::Light::Fronts { density: &density, depths: &depths[..], bands };
        let preset = Preset::Default;
        let base = RenderParams { width: 384, height: 288, ..preset.render_params() };
        let fine = base.step / 4.0;
        let to8 = |image: &Image| crate::tonemap::to_rgb8(image, &preset.tone_params()).unwrap();
        for eye in [OUTSIDE, INSIDE, INSIDE_BELOW] {
            let camera = Camera { eye, ..Camera::default() };
            let converged = RenderParams { step: fine, jitter: false, caster: Caster::Rays, ..base.clone() };
            let reference = to8(&crate::render_reference(light, &camera, &converged, &Silent).unwrap());
            let psnr = |params: &RenderParams| {
                psnr_u8(&reference, &to8(&cast_once(&volume, &camera, params, crate::sys::simd::active()).0))
            };
            let rays = psnr(&RenderParams { caster: Caster::Rays, ..base.clone() });
            let slices = psnr(&RenderParams { caster: Caster::Slices, ..base.clone() });
            let fine_slices = psnr(&RenderParams { caster: Caster::Slices, step: fine, ..base.clone() });
            assert!(
                slices >= rays - 1.5 && slices >= 35.0,
                "from {eye}: slices {slices:.1} dB, rays {rays:.1} dB"
            );
            assert!(fine_slices >= 40.0, "from {eye}: {fine_slices:.1} dB at the reference's step");
        }
    }

    #[test]
    fn shaded_slices_give_the_same_image_at_every_level_and_thread_count() {
        // Render-time fronts, detail and reddening (the default look), and detail and reddening
        // over baked emission; a step that asks for samples between the planes.
        let (density, depths, bands) = fronts_scene(32);
        let volumes = [
            RenderVolume::with_fronts(&density, &depths, bands).unwrap(),
            RenderVolume::new(&scene(32, Preset::Thesis)).unwrap(),
        ];
        for volume in &volumes {
            for (eye, (width, height)) in
                [OUTSIDE, INSIDE, CORNER].into_iter().flat_map(|e| [(e, (61, 45)), (e, (23, 9))])
            {
                let params = RenderParams {
                    width,
                    height,
                    step: 0.02,
                    fronts: if volume.has_fronts() { 2.0 } else { 0.0 },
                    caster: Caster::Slices,
                    ..Preset::Default.render_params()
                };
                let camera = Camera { eye, ..Camera::default() };
                let scalar = crate::sys::same_on_one_thread_and_three(|| {
                    cast_once(volume, &camera, &params, Level::Scalar)
                });
                assert!(scalar.1 > 1000, "from {eye}: {} samples", scalar.1);
                for level in
                    crate::sys::simd::levels_under_test("shaded_slices_give_the_same_image_at_every_level")
                {
                    let image = cast_once(volume, &camera, &params, level);
                    assert_eq!(
                        image,
                        scalar,
                        "{level:?} from {eye} at {width}x{height}, fronts {}",
                        volume.has_fronts()
                    );
                }
            }
        }
    }

    #[test]
    fn reddened_samples_between_the_planes_follow_the_sum_of_their_shares() {
        // A uniform cube seen along z, reddened, at a step of a third of a voxel: three samples
        // a voxel, each 1/3 of one (the nearest and the farthest also the half voxel to the
        // faces), each channel dimmed by its own opacity factor. The pixel is the front-to-back
        // sum over those samples, computed here in f64.
        let (n, voxel, volume, _) = uniform_cube();
        let camera = Camera { eye: Vec3::new(0.0, 0.0, 40.0), fov_y_degrees: 0.5, ..Camera::default() };
        let voxel_length = 2.0 / n as f32;
        let params = RenderParams {
            width: 9,
            height: 9,
            step: voxel_length / 3.0 + 1e-4,
            detail: 0.0,
            fronts: 0.0,
            caster: Caster::Slices,
            ..Preset::Default.render_params()
        };
        let image = cast_once(&volume, &camera, &params, Level::Scalar).0;
        let per_voxel = 3usize;
        let count = (n - 1) * per_voxel + 1;
        let share = |i: usize| {
            let s = per_voxel as f64;
            if i == 0 || i == count - 1 { 0.5 + 0.5 / s } else { 1.0 / s }
        };
        let total: f64 = (0..count).map(share).sum();
        assert!((total - n as f64).abs() < 1e-9, "the shares cover the cube: {total}");
        let length = f64::from(voxel_length / THESIS_STEP);
        let dims = params.channel_opacity().map(f64::from);
        assert!(
            dims[0] < dims[1] && dims[1] < dims[2] || dims[2] > dims[0],
            "reddening dims blue most: {dims:?}"
        );
        let (mut colour, mut transmittance) = ([0.0f64; 3], [1.0f64; 4]);
        for i in 0..count {
            let s = length * share(i);
            for c in 0..3 {
                colour[c] += transmittance[c] * f64::from(COLOUR_PER_STEP) * s * f64::from(voxel[c]);
            }
            for (t, k) in transmittance.iter_mut().zip(dims) {
                *t -= *t * (f64::from(ALPHA_PER_STEP) * k * s * f64::from(voxel[3])).min(1.0);
            }
        }
        let centre = image.pixels[4 * 9 + 4];
        assert!((f64::from(centre[3]) - (1.0 - transmittance[3])).abs() < 1e-5, "{centre:?}");
        for c in 0..3 {
            assert!(
                (f64::from(centre[c]) - colour[c]).abs() < 1e-5 * colour[c].max(1.0),
                "channel {c}: {centre:?} against {colour:?}"
            );
        }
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
        let reference = crate::render_reference(
            crate::render::Light::Baked(&emission),
            &camera,
            &reference_params,
            &Silent,
        )
        .unwrap();
        let image = cast_once(&volume, &camera, &params, crate::sys::simd::active()).0;
        let to8 = |image: &Image| crate::tonemap::to_rgb8(image, &Preset::Thesis.tone_params()).unwrap();
        let psnr = psnr_u8(&to8(&reference), &to8(&image));
        assert!(psnr >= 45.0, "{psnr:.1} dB");
    }
}

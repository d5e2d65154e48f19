//! The reference ray caster: front-to-back blending of the emission volume along one ray per pixel.
//!
//! Samples lie at `t0 + (k + 0.5) s` while `t < t1`, where [t0, t1] is the ray's stretch inside the
//! cube (t0 = 0 for an eye inside it). Each sample blends `C += (1 - A) 0.016 c` and
//! `A += (1 - A) 0.02 a`; those factors belong to the thesis's step s = 2/200 and scale with the
//! step, so a finer step keeps the brightness.

use glam::{Vec3, Vec4};
use rayon::prelude::*;

use super::camera::RayGenerator;
use super::detail::Modulation;
use super::fronts::SampledBands;
use super::light::{Light, LightRef};
use super::{Blend, Image, image_bytes, jitter_offset, sample_count};
use crate::error::{Error, Result};
use crate::grid::{Volume, intersect_cube};
use crate::params::{Camera, RenderParams};
use crate::sys::progress::{Progress, Stage};

/// Casts one ray and returns (C, A): linear light and opacity. `offset` in [0, 1) places the
/// samples within their steps; 0.5 is the thesis's midpoint.
pub(crate) fn cast(
    volume: &Volume,
    origin: Vec3,
    dir: Vec3,
    step: f32,
    offset: f32,
    detail: Option<&Modulation>,
    channel_opacity: [f32; 4],
) -> Vec4 {
    let inner = 1.0 - 1.0 / volume.size() as f32;
    cast_with(origin, dir, step, offset, channel_opacity, |p| {
        let mut sample = volume.sample(p);
        if let Some(m) = detail {
            // At the position the fast caster uses: clamped to the outermost voxel centres.
            let factors = m.factors_at(p.clamp(Vec3::splat(-inner), Vec3::splat(inner)).to_array());
            let (light, opacity) = super::detail::damped_in_dense_gas(factors, sample.w);
            sample *= Vec4::new(light, light, light, opacity);
        }
        sample
    })
}

/// The march shared by the reference casters: `sample` gives the light and opacity at a point.
/// `channel_opacity` is [`RenderParams::channel_opacity`].
fn cast_with(
    origin: Vec3,
    dir: Vec3,
    step: f32,
    offset: f32,
    channel_opacity: [f32; 4],
    sample: impl Fn(Vec3) -> Vec4,
) -> Vec4 {
    let Some((t_near, t_far)) = intersect_cube(origin, dir) else {
        return Vec4::ZERO;
    };
    let t0 = t_near.max(0.0);
    if !(t0 < t_far && t_far.is_finite()) {
        return Vec4::ZERO;
    }
    // Positions are taken from the entry point, which keeps their precision for a distant eye.
    let entry = origin + dir * t0;
    let samples = sample_count(t_far - t0, step, offset);
    let blend = Blend::for_step(step);
    // Each channel's opacity, and the image's in the last lane: one alpha a lane, as many as the
    // channels the dust dims differently (all alike without reddening).
    let lane_alpha = blend.alpha * Vec4::from_array(channel_opacity);
    let mut colour = Vec3::ZERO;
    let mut alpha = Vec4::ZERO;
    for k in 0..samples {
        let p = entry + dir * ((k as f32 + offset) * step);
        let sample = sample(p);
        let transmittance = Vec4::ONE - alpha;
        colour += transmittance.truncate() * blend.colour * sample.truncate();
        // Capped at 1 so that very dense gas saturates instead of overshooting.
        alpha += transmittance * (lane_alpha * sample.w).min(Vec4::ONE);
    }
    colour.extend(alpha.w)
}

/// Renders `light` seen by `camera`, straightforwardly: the reference of the fast casters
/// (`render::fast::cast`), baked emission or a density with render-time fronts (the bands applied
/// at every sample to the interpolated depth). Deterministic: each pixel is computed on its own.
pub fn render_reference(
    light: LightRef,
    camera: &Camera,
    params: &RenderParams,
    progress: &dyn Progress,
) -> Result<Image> {
    let (density, depths, bands) = match light {
        Light::Baked(emission) => {
            let volume = &emission.0;
            return render_rays(camera, params, progress, |origin, dir, offset, detail| {
                cast(volume, origin, dir, params.step, offset, detail, params.channel_opacity())
            });
        }
        Light::Fronts { density, depths, bands } => (density, depths, bands),
    };
    let n = density.0.size();
    if depths.len() != n * n * n {
        let want = format!("{} values, one per voxel", n * n * n);
        return Err(Error::invalid("depths", want, depths.len()));
    }
    let length = params.fronts * super::fronts::FRONT_LENGTH;
    let bands = SampledBands::new(&bands);
    let volume = &density.0;
    let inner = 1.0 - 1.0 / n as f32;
    let channel_opacity = params.channel_opacity();
    render_rays(camera, params, progress, |origin, dir, offset, detail| {
        cast_with(origin, dir, params.step, offset, channel_opacity, |p| {
            let rho = volume.sample(p).to_array();
            let x = volume.sample_field(depths, p);
            let factors = detail.map(|m| {
                let factors = m.factors_at(p.clamp(Vec3::splat(-inner), Vec3::splat(inner)).to_array());
                super::detail::damped_in_dense_gas(factors, rho[3])
            });
            Vec4::from_array(super::fronts::shade(&bands, rho, x, factors, length))
        })
    })
}

/// One ray per pixel, cast by `cast(origin, direction, offset, detail)`, over all cores.
fn render_rays(
    camera: &Camera,
    params: &RenderParams,
    progress: &dyn Progress,
    cast: impl Fn(Vec3, Vec3, f32, Option<&Modulation>) -> Vec4 + Sync,
) -> Result<Image> {
    params.validate()?;
    let rays = RayGenerator::new(camera, params.width, params.height)?;
    let detail = Modulation::new(params.detail)?;
    let (width, height) = (params.width, params.height);
    let count = width as usize * height as usize;
    let mut pixels = Vec::new();
    pixels
        .try_reserve_exact(count)
        .map_err(|_| Error::OutOfMemory { what: "the image", bytes: image_bytes(width, height) })?;
    pixels.resize(count, [0.0; 4]);

    progress.start(Stage::Render, u64::from(height));
    pixels.par_chunks_mut(width as usize).enumerate().for_each(|(j, row)| {
        let j = j as u32;
        for (i, pixel) in row.iter_mut().enumerate() {
            let i = i as u32;
            let offset = if params.jitter { jitter_offset(i, j) } else { 0.5 };
            *pixel = cast(rays.eye(), rays.direction(i, j), offset, detail.as_ref()).to_array();
        }
        progress.advance(1);
    });
    progress.finish();
    Ok(Image { width, height, pixels })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::Silent;
    use crate::params::THESIS_STEP;

    use crate::grid::Emission;

    /// The reference caster on baked light.
    fn render(
        emission: &Emission,
        camera: &Camera,
        params: &RenderParams,
        progress: &dyn Progress,
    ) -> Result<Image> {
        render_reference(Light::Baked(emission), camera, params, progress)
    }

    fn uniform(size: usize, value: [f32; 4]) -> Emission {
        Emission(Volume::from_voxels(size, vec![value; size.pow(3)]).unwrap())
    }

    fn axis_camera() -> Camera {
        Camera { eye: Vec3::new(0.0, 0.0, 3.0), target: Vec3::ZERO, up: Vec3::Y, fov_y_degrees: 10.0 }
    }

    fn thesis(width: u32, height: u32) -> RenderParams {
        RenderParams {
            width,
            height,
            step: THESIS_STEP,
            jitter: false,
            detail: 0.0,
            fronts: 0.0,
            caster: Default::default(),
            reddening: 0.0,
            channel_nm: crate::params::extinction::LINE_NM,
        }
    }

    #[test]
    fn an_empty_volume_is_black() {
        let image = render(&uniform(8, [0.0; 4]), &Camera::default(), &thesis(16, 12), &Silent).unwrap();
        assert!(image.pixels.iter().all(|p| *p == [0.0; 4]));
    }

    #[test]
    fn uniform_emission_without_alpha_matches_its_closed_form() {
        // Along the axis the ray crosses 2 units: samples at (k + 0.5) s for k = 0..199, each adding
        // 0.016 c.
        let c = [0.1, 0.2, 0.3];
        let image =
            render(&uniform(8, [c[0], c[1], c[2], 0.0]), &axis_camera(), &thesis(1, 1), &Silent).unwrap();
        let p = image.pixel(0, 0);
        for k in 0..3 {
            let expected = 200.0 * 0.016 * c[k];
            assert!((p[k] - expected).abs() < 1e-4, "channel {k}: {} vs {expected}", p[k]);
        }
        assert_eq!(p[3], 0.0);
    }

    #[test]
    fn uniform_alpha_matches_its_closed_form() {
        for a in [0.1f32, 0.5, 1.0] {
            let image =
                render(&uniform(8, [0.0, 0.0, 0.0, a]), &axis_camera(), &thesis(1, 1), &Silent).unwrap();
            let expected = 1.0 - (1.0 - 0.02 * a).powi(200);
            assert!((image.pixel(0, 0)[3] - expected).abs() < 1e-5);
        }
    }

    #[test]
    fn emission_behind_gas_is_attenuated_by_its_transmittance() {
        // C = sum_k (1 - A_k) 0.016 c with 1 - A_k = (1 - 0.02 a)^k: a geometric series.
        let (c, a) = (0.5f32, 0.4f32);
        let image = render(&uniform(8, [c, c, c, a]), &axis_camera(), &thesis(1, 1), &Silent).unwrap();
        let q = 1.0 - 0.02 * a;
        let expected = 0.016 * c * (1.0 - q.powi(200)) / (1.0 - q);
        assert!((image.pixel(0, 0)[0] - expected).abs() < 1e-4);
    }

    #[test]
    fn a_finer_step_keeps_the_brightness() {
        let volume = uniform(8, [0.2, 0.2, 0.2, 0.3]);
        let coarse = render(&volume, &axis_camera(), &thesis(1, 1), &Silent).unwrap().pixel(0, 0);
        let fine_params = RenderParams { step: THESIS_STEP / 4.0, ..thesis(1, 1) };
        let fine = render(&volume, &axis_camera(), &fine_params, &Silent).unwrap().pixel(0, 0);
        for k in 0..4 {
            assert!(
                (coarse[k] - fine[k]).abs() < 0.01 * coarse[k],
                "channel {k}: {} vs {}",
                coarse[k],
                fine[k]
            );
        }
    }

    #[test]
    fn an_eye_inside_the_cube_starts_at_the_eye() {
        // From the centre looking down -z the ray crosses 1 unit: 100 samples.
        let camera = Camera { eye: Vec3::ZERO, target: Vec3::NEG_Z, ..axis_camera() };
        let image = render(&uniform(8, [0.1, 0.0, 0.0, 0.0]), &camera, &thesis(1, 1), &Silent).unwrap();
        assert!((image.pixel(0, 0)[0] - 100.0 * 0.016 * 0.1).abs() < 1e-4);
    }

    #[test]
    fn samples_sit_at_the_middle_of_their_steps() {
        // 1.0045 units to the far face: (k + 0.5) s < 1.0045 holds for k = 0..=99, 100 samples
        // (sampling at k s would take 101).
        let camera =
            Camera { eye: Vec3::new(0.0, 0.0, 0.0045), target: Vec3::new(0.0, 0.0, -1.0), ..axis_camera() };
        let image = render(&uniform(8, [0.1, 0.0, 0.0, 0.0]), &camera, &thesis(1, 1), &Silent).unwrap();
        assert!((image.pixel(0, 0)[0] - 100.0 * 0.016 * 0.1).abs() < 1e-5, "{}", image.pixel(0, 0)[0]);
        // A linear ramp along the ray weights each sample by its position: the midpoint rule
        // integrates it exactly, so the sum is 0.016 * the ramp's mean * 200.
        let n = 16;
        let mut ramp = Volume::try_zeroed(n).unwrap();
        for i in 0..n.pow(3) {
            let z = crate::grid::voxel_centre(i / (n * n), n);
            ramp.voxels_mut()[i] = [0.5 + 0.25 * z, 0.0, 0.0, 0.0];
        }
        // Within half a voxel of each face the clamped ramp is flat; avoid those: start and end
        // inside the linear part, 1.8 units long.
        let camera =
            Camera { eye: Vec3::new(0.0, 0.0, 0.9), target: Vec3::new(0.0, 0.0, -1.0), ..axis_camera() };
        let image = render(&Emission(ramp), &camera, &thesis(1, 1), &Silent).unwrap();
        // 190 samples over z from 0.9 down to -1: those below z = -0.9375 see the flat edge.
        let expected: f32 = (0..190)
            .map(|k| {
                let z = (0.9 - (k as f32 + 0.5) * 0.01).max(-0.9375);
                0.016 * (0.5 + 0.25 * z)
            })
            .sum();
        assert!((image.pixel(0, 0)[0] - expected).abs() < 1e-4, "{} vs {expected}", image.pixel(0, 0)[0]);
    }

    #[test]
    fn rays_that_miss_are_background() {
        let camera =
            Camera { eye: Vec3::new(0.0, 3.0, 3.0), target: Vec3::new(0.0, 3.0, 0.0), ..axis_camera() };
        let image = render(&uniform(8, [1.0; 4]), &camera, &thesis(4, 4), &Silent).unwrap();
        assert!(image.pixels.iter().all(|p| *p == [0.0; 4]));
    }
}

//! Stars drawn into the picture: a seeded background star field behind the nebula, and the
//! ionizing stars themselves, each a point with a small point-spread function, dimmed by the gas
//! in front of it.
//!
//! Both are composited into the linear image after the ray cast, as light arriving from behind
//! (or from inside) the gas: a background star at a pixel adds `(1 - A)` of its light, where `A`
//! is the opacity the ray through that pixel accumulated; an ionizing star adds the transmittance
//! of the gas between the eye and the star. Deterministic: the field depends on its seed alone,
//! and every star is drawn in a fixed order.

use glam::Vec3;

use super::camera::RayGenerator;
use super::{Blend, Image};
use crate::error::Result;
use crate::gas::noise::SplitMix64;
use crate::grid::{Emission, intersect_cube};
use crate::params::Camera;
use crate::params::colour::XYZ_TO_SRGB_ROWS;

/// Background stars over the whole sky.
pub const FIELD_STARS: usize = 20000;
/// The faintest star's magnitude, relative to the brightest possible (0).
pub const FAINTEST: f32 = 9.0;
/// Star counts grow by this factor per magnitude fainter: log10 N(< m) = 0.35 m + c, about the
/// slope of galactic star counts at these magnitudes (Bahcall & Soneira 1980, ApJS 44, 73).
pub const COUNT_SLOPE: f32 = 0.35;
/// The linear light of a magnitude-0 star, summed over its point-spread function.
pub const BRIGHTEST_FLUX: f32 = 40.0;
/// The ionizing stars' light, summed over the point-spread function: brighter than any
/// background star.
pub const IONIZING_FLUX: f32 = 60.0;
/// The ionizing stars' temperature in kelvin (an O star is 30,000 to 50,000 K; the colour no
/// longer changes visibly above 15,000 K, the top of the fit's range).
pub const IONIZING_KELVIN: f32 = 15000.0;
/// The point-spread function's standard deviation, in pixels.
pub const PSF_SIGMA: f32 = 0.7;

/// One background star: a direction on the sky, its light, its colour (linear RGB, brightest
/// channel 1).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FieldStar {
    /// Unit direction from the eye.
    pub direction: Vec3,
    /// Linear light summed over the point-spread function.
    pub flux: f32,
    /// Linear RGB, the brightest channel 1.
    pub colour: [f32; 3],
}

/// The background star field of `seed`: [`FIELD_STARS`] stars uniform over the sky, magnitudes
/// from the count slope, temperatures log-uniform from 3,000 to 15,000 K weighted to the cool
/// end as in the solar neighbourhood.
pub fn star_field(seed: u64) -> Vec<FieldStar> {
    let mut rng = SplitMix64::new(seed ^ 0x5354_4152_4649_454c); // "STARFIEL"
    let norm = 10f32.powf(COUNT_SLOPE * FAINTEST) - 1.0;
    (0..FIELD_STARS)
        .map(|_| {
            // Uniform on the sphere: z uniform in [-1, 1], azimuth uniform.
            let z = 2.0 * rng.next_f32() - 1.0;
            let phi = std::f32::consts::TAU * rng.next_f32();
            let r = (1.0 - z * z).max(0.0).sqrt();
            let direction = Vec3::new(r * phi.cos(), r * phi.sin(), z);
            // Inverse of the cumulative count 10^(s m): most stars are faint.
            let m = (1.0 + rng.next_f32() * norm).log10() / COUNT_SLOPE;
            let flux = BRIGHTEST_FLUX * 10f32.powf(-0.4 * m);
            let kelvin = 3000.0 * 5f32.powf(rng.next_f32() * rng.next_f32());
            FieldStar { direction, flux, colour: blackbody_rgb(kelvin) }
        })
        .collect()
}

/// The colour of a blackbody at `kelvin` (1,000 to 15,000 K) in linear sRGB, brightest channel 1:
/// the Planckian locus in CIE 1960 (u, v) by Krystek's rational fit (Krystek 1985, Color Research
/// and Application 10, 38), to CIE 1931 xy, to XYZ at Y = 1, to linear sRGB by IEC 61966-2-1
/// ([`XYZ_TO_SRGB_ROWS`]).
pub fn blackbody_rgb(kelvin: f32) -> [f32; 3] {
    let t = f64::from(kelvin.clamp(1000.0, 15000.0));
    let u = (0.860117757 + 1.54118254e-4 * t + 1.28641212e-7 * t * t)
        / (1.0 + 8.42420235e-4 * t + 7.08145163e-7 * t * t);
    let v = (0.317398726 + 4.22806245e-5 * t + 4.20481691e-8 * t * t)
        / (1.0 - 2.89741816e-5 * t + 1.61456053e-7 * t * t);
    let d = 2.0 * u - 8.0 * v + 4.0;
    let (x, y) = (3.0 * u / d, 2.0 * v / d);
    let xyz = [x / y, 1.0, (1.0 - x - y) / y];
    let m = XYZ_TO_SRGB_ROWS;
    let rgb: [f64; 3] =
        std::array::from_fn(|r| (m[r][0] * xyz[0] + m[r][1] * xyz[1] + m[r][2] * xyz[2]).max(0.0));
    let peak = rgb[0].max(rgb[1]).max(rgb[2]).max(1e-12);
    rgb.map(|c| (c / peak) as f32)
}

/// Where a direction from the eye lands in the image, in pixel coordinates (x right from the
/// left edge, y down from the top, pixel centres at + 0.5); `None` behind the eye.
fn project(rays: &RayGenerator, direction: Vec3, width: u32, height: u32) -> Option<(f32, f32)> {
    let (forward, right, up) = rays.basis();
    let depth = direction.dot(forward);
    if !(depth > 1e-6) {
        return None;
    }
    let sx = direction.dot(right) / (depth * right.length_squared());
    let sy = direction.dot(up) / (depth * up.length_squared());
    Some(((sx + 1.0) * 0.5 * width as f32, (1.0 - sy) * 0.5 * height as f32))
}

/// One star as the image receives it: where it lands, its light, and whether it lies behind
/// the nebula (dimmed by each pixel's opacity) or has its dimming in `light` already.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Splat {
    /// Pixel position (x right, y down, pixel centres at + 0.5).
    pub at: (f32, f32),
    /// Linear light summed over the point-spread function.
    pub light: [f32; 3],
    /// Behind the gas: each pixel adds `(1 - A)` of it.
    pub behind: bool,
}

/// How far from its pixel a splat reaches, in pixels: ceil(3 PSF_SIGMA), three standard
/// deviations of the point-spread function.
pub const SPLAT_REACH: i64 = 3;
const _: () = assert!(SPLAT_REACH as f32 >= 3.0 * PSF_SIGMA && (SPLAT_REACH as f32) < 3.0 * PSF_SIGMA + 1.0);

/// The point-spread function's weight at pixel (i, j) for a star at `at`.
#[inline]
pub fn psf(at: (f32, f32), i: i64, j: i64) -> f32 {
    let norm = 1.0 / (std::f32::consts::TAU * PSF_SIGMA * PSF_SIGMA);
    let (dx, dy) = (i as f32 + 0.5 - at.0, j as f32 + 0.5 - at.1);
    norm * (-(dx * dx + dy * dy) / (2.0 * PSF_SIGMA * PSF_SIGMA)).exp()
}

/// Every star of the field and every ionizing star (with its transmittance) as the image of
/// `camera` receives them, field first, each list in order.
pub fn splats(
    field: &[FieldStar],
    ionizing: &[(Vec3, f32)],
    camera: &Camera,
    width: u32,
    height: u32,
) -> Result<Vec<Splat>> {
    let rays = RayGenerator::new(camera, width.max(1), height.max(1))?;
    let mut out = Vec::new();
    for star in field {
        if let Some(at) = project(&rays, star.direction, width, height) {
            out.push(Splat { at, light: star.colour.map(|c| c * star.flux), behind: true });
        }
    }
    let colour = blackbody_rgb(IONIZING_KELVIN);
    for &(star, t) in ionizing {
        if let Some(at) = project(&rays, (star - camera.eye).normalize_or_zero(), width, height) {
            out.push(Splat {
                at,
                light: colour.map(|c| c * IONIZING_FLUX * t.clamp(0.0, 1.0)),
                behind: false,
            });
        }
    }
    Ok(out)
}

/// Adds the splats to the image in order, each spread by the point-spread function.
/// `nebula-gpu`'s `stars.wgsl` is its GPU twin.
pub fn draw_splats(image: &mut Image, splats: &[Splat]) {
    let (width, height) = (i64::from(image.width), i64::from(image.height));
    for s in splats {
        let (cx, cy) = (s.at.0.floor() as i64, s.at.1.floor() as i64);
        for j in (cy - SPLAT_REACH).max(0)..=(cy + SPLAT_REACH).min(height - 1) {
            for i in (cx - SPLAT_REACH).max(0)..=(cx + SPLAT_REACH).min(width - 1) {
                let pixel = &mut image.pixels[(j * width + i) as usize];
                let dim = if s.behind { 1.0 - pixel[3].clamp(0.0, 1.0) } else { 1.0 };
                let w = psf(s.at, i, j) * dim;
                for (channel, light) in pixel.iter_mut().zip(s.light) {
                    *channel += w * light;
                }
            }
        }
    }
}

/// Draws the background field behind the nebula: each star dimmed by the opacity of its pixel.
pub fn draw_field(image: &mut Image, field: &[FieldStar], camera: &Camera) -> Result<()> {
    let splats = splats(field, &[], camera, image.width, image.height)?;
    draw_splats(image, &splats);
    Ok(())
}

/// The transmittance of the gas between `eye` and `star`: the ray cast's blending, sample by
/// sample at `step`, up to the star.
pub fn transmittance(emission: &Emission, eye: Vec3, star: Vec3, step: f32) -> f32 {
    transmittance_through(|p| emission.0.sample(p).w, eye, star, step)
}

/// [`transmittance`] through any field of neutral density `alpha_at` (a point to the value a
/// sample there reads).
pub fn transmittance_through(alpha_at: impl Fn(Vec3) -> f32, eye: Vec3, star: Vec3, step: f32) -> f32 {
    // No finer than the ray caster's finest: a ray is at most 2√3 / MIN_STEP samples.
    let step = step.max(crate::params::RenderParams::MIN_STEP);
    let to_star = star - eye;
    let length = to_star.length();
    if !(length > 0.0 && length.is_finite() && step.is_finite()) {
        return 1.0;
    }
    let dir = to_star / length;
    let Some((near, far)) = intersect_cube(eye, dir) else {
        return 1.0;
    };
    let (start, end) = (near.max(0.0), far.min(length));
    if !(end > start) {
        return 1.0;
    }
    let blend = Blend::for_step(step);
    let samples = super::sample_count(end - start, step, 0.5);
    let mut t = 1.0f32;
    for k in 0..samples {
        let a = alpha_at(eye + dir * (start + (k as f32 + 0.5) * step));
        t -= t * (blend.alpha * a).min(1.0);
    }
    t
}

/// Draws the ionizing stars where they stand, each with the transmittance of the gas between it
/// and the eye (from [`transmittance`]).
pub fn draw_ionizing(image: &mut Image, stars: &[(Vec3, f32)], camera: &Camera) -> Result<()> {
    let splats = splats(&[], stars, camera, image.width, image.height)?;
    draw_splats(image, &splats);
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::grid::Volume;

    fn black(width: u32, height: u32, alpha: f32) -> Image {
        Image { width, height, pixels: vec![[0.0, 0.0, 0.0, alpha]; (width * height) as usize] }
    }

    #[test]
    fn blackbodies_run_from_red_to_blue() {
        let cool = blackbody_rgb(3000.0);
        let sun = blackbody_rgb(5800.0);
        let hot = blackbody_rgb(15000.0);
        assert!(cool[0] == 1.0 && cool[2] < 0.3, "{cool:?}");
        assert!(sun.iter().all(|&c| c > 0.75), "a near-white sun: {sun:?}");
        assert!(hot[2] == 1.0 && hot[0] < 0.8, "{hot:?}");
        // D65 (6504 K) is sRGB's white: nearly equal channels.
        let d65 = blackbody_rgb(6504.0);
        assert!(d65.iter().all(|&c| c > 0.9), "{d65:?}");
    }

    #[test]
    fn the_field_is_seeded_uniform_and_mostly_faint() {
        let field = star_field(7);
        assert_eq!(field, star_field(7));
        assert_ne!(field, star_field(8));
        assert_eq!(field.len(), FIELD_STARS);
        let mean: Vec3 = field.iter().map(|s| s.direction).sum::<Vec3>() / field.len() as f32;
        assert!(mean.length() < 0.05, "directions are uniform: mean {mean}");
        // Each magnitude step holds 10^0.35 = 2.2 times the stars of the one brighter.
        let count = |lo: f32, hi: f32| {
            field
                .iter()
                .filter(|s| {
                    (BRIGHTEST_FLUX * 10f32.powf(-0.4 * hi)..BRIGHTEST_FLUX * 10f32.powf(-0.4 * lo))
                        .contains(&s.flux)
                })
                .count() as f32
        };
        let ratio = count(6.0, 7.0) / count(5.0, 6.0);
        assert!((ratio - 10f32.powf(COUNT_SLOPE)).abs() < 0.4, "{ratio}");
    }

    #[test]
    fn a_star_lands_where_its_direction_points_and_dust_dims_it() {
        let camera = Camera { eye: Vec3::new(0.0, 0.0, 3.0), target: Vec3::ZERO, ..Camera::default() };
        let star = FieldStar { direction: Vec3::NEG_Z, flux: 1.0, colour: [1.0, 1.0, 1.0] };
        let mut clear = black(41, 31, 0.0);
        draw_field(&mut clear, &[star], &camera).unwrap();
        // The centre pixel holds the peak; the PSF sums to about the flux.
        let centre = clear.pixel(20, 15)[0];
        assert!(clear.pixels.iter().all(|p| p[0] <= centre));
        let total: f32 = clear.pixels.iter().map(|p| p[0]).sum();
        assert!((total - 1.0).abs() < 0.02, "{total}");
        let mut dusty = black(41, 31, 0.75);
        draw_field(&mut dusty, &[star], &camera).unwrap();
        assert!((dusty.pixel(20, 15)[0] - 0.25 * centre).abs() < 1e-6);
        // Behind the eye: nothing.
        let mut behind = black(41, 31, 0.0);
        draw_field(&mut behind, &[FieldStar { direction: Vec3::Z, ..star }], &camera).unwrap();
        assert!(behind.pixels.iter().all(|p| p[0] == 0.0));
    }

    #[test]
    fn the_ionizing_star_is_dimmed_by_the_gas_in_front_only() {
        // Uniform alpha: the transmittance to a point is that of the gas before it.
        let n = 16;
        let emission = Emission(Volume::from_voxels(n, vec![[0.0, 0.0, 0.0, 0.5]; n * n * n]).unwrap());
        let eye = Vec3::new(0.0, 0.0, 3.0);
        let step = crate::params::THESIS_STEP;
        // From the face at z = 1 to the centre: 100 samples of 1 - 0.01.
        let t = transmittance(&emission, eye, Vec3::ZERO, step);
        assert!((t - 0.99f32.powi(100)).abs() < 1e-4, "{t}");
        assert_eq!(transmittance(&emission, eye, Vec3::new(0.0, 0.0, 2.0), step), 1.0);
        let camera = Camera { eye, target: Vec3::ZERO, ..Camera::default() };
        let mut image = black(21, 21, 0.0);
        draw_ionizing(&mut image, &[(Vec3::ZERO, t)], &camera).unwrap();
        let total: f32 = image.pixels.iter().map(|p| p[2]).sum();
        assert!((total - IONIZING_FLUX * t).abs() < 0.05 * IONIZING_FLUX * t, "{total}");
    }
}

//! Stars drawn into the picture as a camera records them: a seeded background field behind the
//! nebula, and the stars embedded in it (the ionizing stars and the young cluster around each),
//! each spread by the optics' point-spread function and dimmed and reddened by the dust in front.
//!
//! Both are composited into the linear image after the ray cast, as light arriving from behind
//! (or from inside) the gas: a background star at a pixel adds `(1 - A)` of its light, where `A`
//! is the opacity the ray through that pixel accumulated; an embedded star adds the transmittance
//! of the gas between the eye and the star. Either transmittance `t` is that of V; each channel
//! keeps `t^(A_λ / A_V)` (`params::extinction`), so stars seen through dust come out red.
//! Deterministic: the stars depend on their seed alone, and every star is drawn in a fixed order.
//!
//! The point-spread function is a Moffat profile (Moffat 1969, A&A 3, 455), the shape of
//! seeing- and optics-limited stellar images, `(β - 1) / (π α²) (1 + r²/α²)^-β`, as a core and a
//! faint wide halo (the scattered light of the optics). Its wings fall as a power of the radius,
//! so a brighter star shows over more pixels: bright stars are discs with a glow, faint ones
//! points.

use glam::Vec3;
use rayon::prelude::*;

use super::camera::RayGenerator;
use super::{Blend, Image};
use crate::error::Result;
use crate::gas::noise::SplitMix64;
use crate::grid::{Emission, intersect_cube};
use crate::params::colour::XYZ_TO_SRGB_ROWS;
use crate::params::extinction::{DISPLAY_NM, channel_extinction, reddened};
use crate::params::{Camera, Spikes};

/// Background stars over the whole sky: toward the Galactic plane, where H II regions lie, a
/// field holds thousands of stars per square degree to the depth of a long exposure.
pub const FIELD_STARS: usize = 1_000_000;
/// The faintest star's magnitude, relative to the brightest possible (0).
pub const FAINTEST: f32 = 10.0;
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

/// A Moffat profile: its width `alpha` in pixels, its power `beta` (> 1), and the share of the
/// star's light it holds.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Moffat {
    pub alpha: f32,
    pub beta: f32,
    pub share: f32,
}

impl Moffat {
    /// The profile's peak per unit light: `share (β - 1) / (π α²)`.
    pub fn peak(self) -> f32 {
        self.share * (self.beta - 1.0) / (std::f32::consts::PI * self.alpha * self.alpha)
    }

    /// Its value per unit light at squared distance `r2` (pixels²) from the centre.
    #[inline]
    pub fn at(self, r2: f32) -> f32 {
        self.peak() * (1.0 + r2 / (self.alpha * self.alpha)).powf(-self.beta)
    }

    /// The radius at which a star of `flux` falls to `floor`, in pixels (0 where it never
    /// reaches it).
    pub fn radius(self, flux: f32, floor: f32) -> f32 {
        let ratio = flux * self.peak() / floor;
        if ratio <= 1.0 { 0.0 } else { self.alpha * (ratio.powf(1.0 / self.beta) - 1.0).sqrt() }
    }
}

/// The core: FWHM `2 α (2^(1/β) - 1)^½` = 1.1 pixels, β = 2.5, within the 2.5 to 4.8 measured
/// for ground-based and space images (Trujillo et al. 2001, MNRAS 328, 977).
pub const PSF_CORE: Moffat = Moffat { alpha: 1.0, beta: 2.5, share: 0.95 };
/// The halo: the light the optics scatter, five times wider and shallower.
pub const PSF_HALO: Moffat = Moffat { alpha: 6.0, beta: 1.6, share: 0.05 };
/// The faintest light a star spreads, in the casters' linear units (below a display level
/// after the default stretch): its splat reaches as far as its profile stays above it.
pub const PSF_FLOOR: f32 = 4e-4;
/// The farthest a splat reaches, in pixels.
pub const MAX_REACH: i64 = 32;
/// The farthest a splat with diffraction spikes reaches, in pixels.
pub const MAX_SPIKE_REACH: i64 = 96;

/// The share of a star's light in each line of a telescope's diffraction spikes (a pair of
/// spikes, opposite each other). A thin strut across the aperture diffracts its light into a
/// line through the star, across the strut, falling as the inverse square of the distance
/// (Fraunhofer diffraction by a slit); struts a few percent of the aperture wide hold about
/// that share of the light.
pub const SPIKE_SHARE: f32 = 0.04;
/// A spike's width: the Gaussian σ across it, in pixels (the core's).
pub const SPIKE_WIDTH: f32 = 0.6;
/// The length over which a spike's profile is flat before it falls as the inverse square, in
/// pixels.
pub const SPIKE_CORE: f32 = 2.0;

/// The lines of `spikes` (direction cosines in the image, x right and y down, and each line's
/// share of the light). Hubble's spider is at 45° to WFC3's rows; Webb's six spikes are at
/// 30°, 90° and 150° from the rows, and its vertical strut adds a fainter horizontal pair
/// (a third as bright).
pub fn spike_lines(spikes: Spikes) -> Vec<[f32; 3]> {
    let line = |degrees: f32, share: f32| {
        let (sin, cos) = degrees.to_radians().sin_cos();
        [cos, sin, share]
    };
    match spikes {
        Spikes::None => Vec::new(),
        Spikes::Hst => vec![line(45.0, SPIKE_SHARE), line(135.0, SPIKE_SHARE)],
        Spikes::Jwst => vec![
            line(90.0, SPIKE_SHARE),
            line(30.0, SPIKE_SHARE),
            line(150.0, SPIKE_SHARE),
            line(0.0, SPIKE_SHARE / 3.0),
        ],
    }
}

/// The spikes' weight per unit light at offset (dx, dy) pixels from a star, for `lines`
/// ([`spike_lines`]): along each line a Lorentzian of half-width [`SPIKE_CORE`] (unit area),
/// across it a Gaussian of σ [`SPIKE_WIDTH`] (unit area). `stars.wgsl`'s `spikes` is its twin.
#[inline]
pub fn spike_weight(dx: f32, dy: f32, lines: &[[f32; 3]]) -> f32 {
    let across_norm = 1.0 / (SPIKE_WIDTH * (std::f32::consts::TAU).sqrt());
    let along_norm = SPIKE_CORE / std::f32::consts::PI;
    lines
        .iter()
        .map(|&[cos, sin, share]| {
            let along = dx * cos + dy * sin;
            let across = dy * cos - dx * sin;
            let a = (-across * across / (2.0 * SPIKE_WIDTH * SPIKE_WIDTH)).exp() * across_norm;
            share * a * along_norm / (SPIKE_CORE * SPIKE_CORE + along * along)
        })
        .sum()
}

/// How far a star of `flux` spreads its spikes (`lines`) above [`PSF_FLOOR`], in pixels: where
/// the brightest line's centre falls to it.
pub fn spike_radius(flux: f32, lines: &[[f32; 3]]) -> f32 {
    let share = lines.iter().fold(0.0f32, |m, l| m.max(l[2]));
    let peak =
        flux * share / (SPIKE_WIDTH * (std::f32::consts::TAU).sqrt()) * SPIKE_CORE / std::f32::consts::PI;
    let r2 = peak / PSF_FLOOR - SPIKE_CORE * SPIKE_CORE;
    if r2 > 0.0 { r2.sqrt() } else { 0.0 }
}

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
    let seed = seed ^ 0x5354_4152_4649_454c; // "STARFIEL"
    let norm = 10f32.powf(COUNT_SLOPE * FAINTEST) - 1.0;
    // Star i takes draws 5i to 5i + 4 of the stream: the same stars on any number of threads.
    const DRAWS: u64 = 5;
    (0..FIELD_STARS)
        .into_par_iter()
        .map(|i| {
            let mut rng = SplitMix64::after(seed, i as u64 * DRAWS);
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

/// A star inside the nebula: where it is, its light, its colour.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EmbeddedStar {
    pub position: Vec3,
    /// Linear light summed over the point-spread function, before any dimming.
    pub flux: f32,
    /// Linear RGB, the brightest channel 1.
    pub colour: [f32; 3],
}

/// Members of the young cluster around each ionizing star. H II regions are lit by the O stars
/// of young clusters of hundreds to thousands of members (Lada & Lada 2003, ARA&A 41, 57); these
/// are the brightest.
pub const CLUSTER_MEMBERS: usize = 48;
/// The cluster's Plummer radius, in cube units (the side is 2): a parsec-sized core in a
/// region tens of parsecs wide.
pub const CLUSTER_RADIUS: f32 = 0.05;
/// The members' luminosity function `dN/dL ∝ L^-1.5`, between these fluxes: Salpeter's mass
/// function `dN/dM ∝ M^-2.35` with `L ∝ M^3` for B and late-O stars gives `L^-1.45`.
const CLUSTER_SLOPE: f32 = 1.5;
const CLUSTER_FLUXES: (f32, f32) = (0.3, 25.0);

/// The stars embedded at `ionizing` (their positions), for the stars of `seed`: each ionizing
/// star, then its cluster's members, hot and blue-white, placed in a Plummer sphere around it.
pub fn embedded_stars(seed: u64, ionizing: &[Vec3]) -> Vec<EmbeddedStar> {
    let mut out = Vec::with_capacity(ionizing.len() * (CLUSTER_MEMBERS + 1));
    let hot = blackbody_rgb(IONIZING_KELVIN);
    for (k, &centre) in ionizing.iter().enumerate() {
        out.push(EmbeddedStar { position: centre, flux: IONIZING_FLUX, colour: hot });
        let mut rng = SplitMix64::new(seed ^ 0x434c_5553_5445_5200 ^ (k as u64).wrapping_mul(0x9e37_79b9));
        let (lo, hi) =
            (CLUSTER_FLUXES.0.powf(1.0 - CLUSTER_SLOPE), CLUSTER_FLUXES.1.powf(1.0 - CLUSTER_SLOPE));
        for _ in 0..CLUSTER_MEMBERS {
            // The Plummer sphere's radius at mass fraction u: a / sqrt(u^(-2/3) - 1).
            let u = rng.next_f32().clamp(1e-3, 0.98);
            let r = (CLUSTER_RADIUS / (u.powf(-2.0 / 3.0) - 1.0).sqrt()).min(0.4);
            let z = 2.0 * rng.next_f32() - 1.0;
            let phi = std::f32::consts::TAU * rng.next_f32();
            let ring = (1.0 - z * z).max(0.0).sqrt();
            let position = centre + Vec3::new(ring * phi.cos(), ring * phi.sin(), z) * r;
            let flux = (lo + rng.next_f32() * (hi - lo)).powf(1.0 / (1.0 - CLUSTER_SLOPE));
            let kelvin = 8000.0 + 7000.0 * rng.next_f32();
            out.push(EmbeddedStar { position, flux, colour: blackbody_rgb(kelvin) });
        }
    }
    out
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

/// One star as the image receives it: where it lands, its light, how far its light spreads,
/// and whether it lies behind the nebula (dimmed by each pixel's opacity) or has its dimming in
/// `light` already.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Splat {
    /// Pixel position (x right, y down, pixel centres at + 0.5).
    pub at: (f32, f32),
    /// Linear light summed over the point-spread function.
    pub light: [f32; 3],
    /// Pixels from its own that it reaches ([`splat_reach`]).
    pub reach: i64,
    /// Behind the gas: each pixel adds `(1 - A)` of it, reddened.
    pub behind: bool,
}

/// How far from its pixel a star of `light` reaches, in pixels: where the point-spread
/// function of its brightest channel falls below [`PSF_FLOOR`], at least 1, at most
/// [`MAX_REACH`].
pub fn splat_reach(light: [f32; 3], lines: &[[f32; 3]]) -> i64 {
    let flux = light[0].max(light[1]).max(light[2]);
    let r = PSF_CORE.radius(flux, PSF_FLOOR).max(PSF_HALO.radius(flux, PSF_FLOOR));
    let glow = (r.ceil() as i64).clamp(1, MAX_REACH);
    if lines.is_empty() {
        return glow;
    }
    glow.max((spike_radius(flux, lines).ceil() as i64).min(MAX_SPIKE_REACH))
}

/// The point-spread function's weight at pixel (i, j) for a star at `at`, with the spikes of
/// `lines` ([`spike_lines`]; none for a plain one).
#[inline]
pub fn psf(at: (f32, f32), i: i64, j: i64, lines: &[[f32; 3]]) -> f32 {
    let (dx, dy) = (i as f32 + 0.5 - at.0, j as f32 + 0.5 - at.1);
    let r2 = dx * dx + dy * dy;
    let glow = PSF_CORE.at(r2) + PSF_HALO.at(r2);
    if lines.is_empty() { glow } else { glow + spike_weight(dx, dy, lines) }
}

/// The pixel a star's flux is given for: the default image's, 768 rows over a 45° field.
pub const REFERENCE_PIXEL: f32 = 2.0 * 0.414_213_57 / 768.0;

/// What a star's flux becomes in an image whose pixels span `pixel` (on the image plane at
/// distance 1): a pixel holds the mean light over its solid angle, so a point's share of it
/// falls with the pixel's area. Light summed over the sky is the same at every resolution.
pub fn flux_scale(pixel: f32) -> f32 {
    let ratio = REFERENCE_PIXEL / pixel;
    if ratio.is_finite() { ratio * ratio } else { 1.0 }
}

/// The background stars and the embedded ones (each with the transmittance of the gas before
/// it, at V) as the image of `camera` receives them, field first, each list in order, each
/// star's light scaled to the image's pixels ([`flux_scale`]), each reaching as far as its glow
/// and its spikes (`lines`) do.
pub fn splats(
    field: &[FieldStar],
    embedded: &[(EmbeddedStar, f32)],
    camera: &Camera,
    (width, height): (u32, u32),
    lines: &[[f32; 3]],
) -> Result<Vec<Splat>> {
    let rays = RayGenerator::new(camera, width.max(1), height.max(1))?;
    let extinction = channel_extinction(DISPLAY_NM);
    let scale = flux_scale(2.0 * rays.basis().2.length() / height.max(1) as f32);
    // Splats wholly outside the image are left out (a star's reach is at most MAX_REACH).
    let margin = if lines.is_empty() { MAX_REACH } else { MAX_SPIKE_REACH } as f32 + 1.0;
    let inside = |(x, y): (f32, f32)| {
        x > -margin && y > -margin && x < width as f32 + margin && y < height as f32 + margin
    };
    // A million stars projected on every core, kept in the field's order.
    let mut out: Vec<Splat> = field
        .par_iter()
        .filter_map(|star| {
            let at = project(&rays, star.direction, width, height).filter(|&at| inside(at))?;
            let light = star.colour.map(|c| c * star.flux * scale);
            Some(Splat { at, light, reach: splat_reach(light, lines), behind: true })
        })
        .collect();
    for &(star, t) in embedded {
        let direction = (star.position - camera.eye).normalize_or_zero();
        if let Some(at) = project(&rays, direction, width, height).filter(|&at| inside(at)) {
            let kept = reddened(t, extinction);
            // The reach of the star undimmed: the GPU dims it after binning.
            let reach = splat_reach(star.colour.map(|c| c * star.flux * scale), lines);
            let light = std::array::from_fn(|c| star.colour[c] * star.flux * scale * kept[c]);
            out.push(Splat { at, light, reach, behind: false });
        }
    }
    Ok(out)
}

/// Adds the splats to the image in order, each spread by the point-spread function, the stars
/// behind the gas dimmed and reddened by each pixel's opacity, with the spikes of `lines`.
/// `nebula-gpu`'s `stars.wgsl` is its GPU twin.
pub fn draw_splats(image: &mut Image, splats: &[Splat], lines: &[[f32; 3]]) {
    let (width, height) = (i64::from(image.width), i64::from(image.height));
    let extinction = channel_extinction(DISPLAY_NM);
    // The splats each row receives, in order: rows are then drawn on every core, each pixel
    // still taking its splats in order, so the sums are the same whatever the thread count.
    let mut by_row: Vec<Vec<u32>> = vec![Vec::new(); height.max(0) as usize];
    for (k, s) in splats.iter().enumerate() {
        let cy = s.at.1.floor() as i64;
        for j in (cy - s.reach).max(0)..=(cy + s.reach).min(height - 1) {
            by_row[j as usize].push(k as u32);
        }
    }
    image.pixels.par_chunks_mut(image.width.max(1) as usize).zip(by_row).enumerate().for_each(
        |(j, (row, received))| {
            let j = j as i64;
            for s in received.iter().map(|&k| &splats[k as usize]) {
                let cx = s.at.0.floor() as i64;
                for i in (cx - s.reach).max(0)..=(cx + s.reach).min(width - 1) {
                    let pixel = &mut row[i as usize];
                    let dim = if s.behind { reddened(1.0 - pixel[3], extinction) } else { [1.0; 3] };
                    let w = psf(s.at, i, j, lines);
                    for c in 0..3 {
                        pixel[c] += w * dim[c] * s.light[c];
                    }
                }
            }
        },
    );
}

/// Draws the background field behind the nebula: each star dimmed by the opacity of its pixel,
/// with the spikes of `lines`.
pub fn draw_field(image: &mut Image, field: &[FieldStar], camera: &Camera, lines: &[[f32; 3]]) -> Result<()> {
    let splats = splats(field, &[], camera, (image.width, image.height), lines)?;
    draw_splats(image, &splats, lines);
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

/// Draws the embedded stars where they stand, each with the transmittance of the gas between it
/// and the eye (from [`transmittance`]).
pub fn draw_embedded(
    image: &mut Image,
    stars: &[(EmbeddedStar, f32)],
    camera: &Camera,
    lines: &[[f32; 3]],
) -> Result<()> {
    let splats = splats(&[], stars, camera, (image.width, image.height), lines)?;
    draw_splats(image, &splats, lines);
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::grid::Volume;

    /// The flux scale of an image `height` rows high through `camera`.
    fn pixel_scale(camera: &Camera, height: u32) -> f32 {
        flux_scale(2.0 * (camera.fov_y_degrees.to_radians() * 0.5).tan() / height as f32)
    }

    #[test]
    fn a_star_gives_the_same_light_at_every_resolution() {
        assert!((flux_scale(REFERENCE_PIXEL) - 1.0).abs() < 1e-6);
        assert!((flux_scale(2.0 * REFERENCE_PIXEL) - 0.25).abs() < 1e-6);
        let camera = Camera::default();
        let star =
            FieldStar { direction: (camera.target - camera.eye).normalize(), flux: 1.0, colour: [1.0; 3] };
        let sum = |w: u32, h: u32| {
            let mut image = black(w, h, 0.0);
            draw_field(&mut image, &[star], &camera, &[]).unwrap();
            // Light over the image, in units of the reference pixel's solid angle.
            image.pixels.iter().map(|p| p[0]).sum::<f32>() / pixel_scale(&camera, h)
        };
        let (small, large) = (sum(256, 192), sum(1024, 768));
        assert!((small / large - 1.0).abs() < 0.05, "{small} {large}");
    }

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
    fn a_star_lands_where_its_direction_points_and_dust_dims_and_reddens_it() {
        let camera = Camera { eye: Vec3::new(0.0, 0.0, 3.0), target: Vec3::ZERO, ..Camera::default() };
        let star = FieldStar { direction: Vec3::NEG_Z, flux: 1.0, colour: [1.0, 1.0, 1.0] };
        let mut clear = black(201, 151, 0.0);
        draw_field(&mut clear, &[star], &camera, &[]).unwrap();
        // The centre pixel holds the peak; the PSF within the splat's reach holds nearly all of
        // the flux (the Moffat core's share, less its wings past the reach).
        let centre = clear.pixel(100, 75)[0];
        assert!(clear.pixels.iter().all(|p| p[0] <= centre));
        let total: f32 = clear.pixels.iter().map(|p| p[0]).sum::<f32>() / pixel_scale(&camera, 151);
        assert!((0.92..=1.05).contains(&total), "{total}");
        let mut dusty = black(201, 151, 0.75);
        draw_field(&mut dusty, &[star], &camera, &[]).unwrap();
        let kept = reddened(0.25, channel_extinction(DISPLAY_NM));
        let p = dusty.pixel(100, 75);
        for c in 0..3 {
            assert!((p[c] - kept[c] * centre).abs() < 1e-6, "{p:?} {kept:?}");
        }
        assert!(p[0] > p[1] && p[1] > p[2], "reddened: {p:?}");
        // Behind the eye: nothing.
        let mut behind = black(201, 151, 0.0);
        draw_field(&mut behind, &[FieldStar { direction: Vec3::Z, ..star }], &camera, &[]).unwrap();
        assert!(behind.pixels.iter().all(|p| p[0] == 0.0));
    }

    #[test]
    fn spikes_run_along_their_struts_and_hold_their_share_of_the_light() {
        let hst = spike_lines(Spikes::Hst);
        let jwst = spike_lines(Spikes::Jwst);
        assert!(spike_lines(Spikes::None).is_empty());
        assert_eq!((hst.len(), jwst.len()), (2, 4));
        // Hubble's run diagonally: bright at 45°, nothing along the rows.
        let r = 20.0f32;
        let diagonal = spike_weight(r * 0.70710677, r * 0.70710677, &hst);
        assert!(diagonal > 100.0 * spike_weight(r, 0.0, &hst), "{diagonal}");
        // Webb's vertical pair is three times its horizontal one.
        let ratio = spike_weight(0.0, r, &jwst) / spike_weight(r, 0.0, &jwst);
        assert!((ratio - 3.0).abs() < 0.05, "{ratio}");
        // Summed over a wide square, each line holds nearly its share (the Lorentzian's tails
        // beyond it hold 2/π of atan's rest).
        let half = 2000i64;
        let sum: f64 = (-half..=half)
            .flat_map(|j| (-60..=60).map(move |i| (i, j)))
            .map(|(i, j)| f64::from(spike_weight(i as f32, j as f32, &[[0.0, 1.0, 1.0]])))
            .sum();
        assert!((sum - 1.0).abs() < 0.01, "{sum}");
        // A bright star's spikes reach farther than its glow; a faint one's do not.
        assert!(splat_reach([BRIGHTEST_FLUX; 3], &hst) > splat_reach([BRIGHTEST_FLUX; 3], &[]));
        assert_eq!(splat_reach([0.01; 3], &hst), splat_reach([0.01; 3], &[]));
    }

    #[test]
    fn brighter_stars_spread_over_more_pixels() {
        let reaches: Vec<i64> =
            [0.01, 1.0, 10.0, BRIGHTEST_FLUX].iter().map(|&f| splat_reach([f; 3], &[])).collect();
        assert!(reaches.windows(2).all(|w| w[0] < w[1]), "{reaches:?}");
        assert!(reaches[0] >= 1 && reaches[3] <= MAX_REACH);
        // Each profile's integral over the plane is its share (Moffat's normalisation): summed
        // in rings out to 4000 pixels, where the halo's wing (1 + r²/α²)^(1-β) has 0.2 % left.
        for m in [PSF_CORE, PSF_HALO] {
            let dr = 0.01f64;
            let sum: f64 = (0..400_000)
                .map(|k| {
                    let r = (k as f64 + 0.5) * dr;
                    std::f64::consts::TAU * r * dr * f64::from(m.at((r * r) as f32))
                })
                .sum();
            assert!((sum / f64::from(m.share) - 1.0).abs() < 0.01, "{m:?}: {sum}");
        }
    }

    #[test]
    fn a_cluster_surrounds_each_ionizing_star_and_is_seeded() {
        let ionizing = [Vec3::ZERO, Vec3::new(0.5, 0.0, 0.0)];
        let stars = embedded_stars(4, &ionizing);
        assert_eq!(stars, embedded_stars(4, &ionizing));
        assert_ne!(stars, embedded_stars(5, &ionizing));
        assert_eq!(stars.len(), 2 * (CLUSTER_MEMBERS + 1));
        assert_eq!((stars[0].position, stars[0].flux), (Vec3::ZERO, IONIZING_FLUX));
        let members = &stars[1..=CLUSTER_MEMBERS];
        // Half of a Plummer sphere's stars lie within 1.3 of its radius.
        let mut radii: Vec<f32> = members.iter().map(|s| s.position.length()).collect();
        radii.sort_by(f32::total_cmp);
        let median = radii[radii.len() / 2];
        assert!((0.5 * CLUSTER_RADIUS..2.5 * CLUSTER_RADIUS).contains(&median), "{median}");
        assert!(members.iter().all(|s| s.flux < IONIZING_FLUX && s.flux >= CLUSTER_FLUXES.0 * 0.999));
        // Most members are faint (the luminosity function falls).
        let faint = members.iter().filter(|s| s.flux < 3.0).count();
        assert!(faint > members.len() / 2, "{faint}");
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
        let mut image = black(41, 41, 0.0);
        let star = EmbeddedStar { position: Vec3::ZERO, flux: IONIZING_FLUX, colour: [1.0; 3] };
        draw_embedded(&mut image, &[(star, t)], &camera, &[]).unwrap();
        let kept = reddened(t, channel_extinction(DISPLAY_NM));
        for c in 0..3 {
            let total: f32 = image.pixels.iter().map(|p| p[c]).sum::<f32>() / pixel_scale(&camera, 41);
            let expected = IONIZING_FLUX * kept[c];
            assert!((total - expected).abs() < 0.05 * expected, "{total} {expected}");
        }
    }
}

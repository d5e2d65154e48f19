//! One parameter struct per pipeline stage. `Default` is the documented default and `validate`
//! is the one place that says what a valid value is; the front ends only translate.

pub mod animation;
mod emission;
pub mod extinction;
mod gas;
mod physical;
mod preset;
mod scene;
mod view;

use glam::Vec3;

pub mod colour;
pub use emission::{BakeMethod, EmissionParams, Palette, Ramp, Star, StarPlacement};
pub use gas::GasParams;
pub use physical::{
    HYDROGEN_CROSS_SECTION, MEGAYEAR_S, Model, O7V_PHOTONS, PARSEC_CM, PhysicalParams, case_b_recombination,
    front_radius, recombination_time, stromgren_radius,
};
pub use preset::{Preset, Ramps};
pub use scene::Scene;
pub use view::{Camera, Caster, Framing, RenderParams, Sky, Spikes, ToneMap, ToneParams};

/// Step of the thesis's ray caster: 1/200 of the cube's side.
pub const THESIS_STEP: f32 = 2.0 / 200.0;

/// Largest image side accepted, in pixels.
pub const MAX_IMAGE_SIDE: u32 = 16384;

/// Largest coordinate accepted for the eye, the target and the star, in cube units (the cube's
/// half-side is 1): far enough for any view, near enough that single precision keeps its step.
pub const MAX_COORDINATE: f32 = 1000.0;

/// Checks a point (the eye, the target, a star): finite and within ±[`MAX_COORDINATE`]. The error
/// names `name`.
pub fn check_coordinate(name: &'static str, v: Vec3) -> crate::Result<()> {
    if !(v.is_finite() && v.abs().max_element() <= MAX_COORDINATE) {
        return Err(crate::Error::invalid(
            name,
            format!("three numbers x,y,z within ±{MAX_COORDINATE}"),
            fmt_vec(v),
        ));
    }
    Ok(())
}

pub(crate) fn fmt_vec(v: Vec3) -> String {
    crate::error::compact_numbers(&format!("{},{},{}", v.x, v.y, v.z))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::error::Error;

    #[test]
    fn defaults_are_valid() {
        GasParams::default().validate().unwrap();
        EmissionParams::default().validate().unwrap();
        Camera::default().validate().unwrap();
        for preset in Preset::ALL {
            preset.render_params().validate().unwrap();
            preset.tone_params().validate().unwrap();
        }
    }

    #[test]
    fn ramp_peaks_in_the_middle_and_ends_at_zero() {
        for ramp in [Ramp::OXYGEN, Ramp::HYDROGEN, Ramp::SULFUR] {
            let mid = (ramp.a + ramp.b) / 2.0;
            assert_eq!(ramp.strength(mid), 1.0);
            assert_eq!(ramp.strength(ramp.a), 0.0);
            assert_eq!(ramp.strength(ramp.b), 0.0);
            assert_eq!(ramp.strength(ramp.a - 1.0), 0.0);
            assert_eq!(ramp.strength(ramp.b + 1.0), 0.0);
            // Three quarters of the way from the middle to an end: 1 - 0.75^2.
            let near_end = mid + 0.75 * (ramp.b - mid);
            assert!((ramp.strength(near_end) - 0.4375).abs() < 1e-5);
            assert!(ramp.strength(mid - 0.01) < 1.0 && ramp.strength(mid - 0.01) > 0.99);
        }
        // Oxygen already glows at the star, where x = 0: 1 - (0.1 / 0.3)^2.
        assert!((Ramp::OXYGEN.strength(0.0) - 8.0 / 9.0).abs() < 1e-6);
    }

    #[test]
    fn sharper_bands_are_flat_inside_and_steep_at_the_edges() {
        let ramp = Ramp::SULFUR;
        let mid = (ramp.a + ramp.b) / 2.0;
        let at = |u: f32| mid + u * (ramp.b - mid);
        for u in [-0.9f32, -0.5, 0.0, 0.3, 0.75, 0.99] {
            // Sharpness 2 is the thesis's band, bit for bit.
            assert_eq!(ramp.strength_with(at(u), 2.0), ramp.strength(at(u)));
            // Otherwise the closed form 1 - |u|^k.
            let k = 8.0;
            assert!((ramp.strength_with(at(u), k) - (1.0 - u.abs().powf(k))).abs() < 1e-4, "{u}");
        }
        // Half-way out the sharp band is still nearly full; the parabola is at three quarters.
        assert!(ramp.strength_with(at(0.5), 8.0) > 0.99 && (ramp.strength(at(0.5)) - 0.75).abs() < 1e-4);
        // Both are zero outside the band.
        assert_eq!(ramp.strength_with(ramp.b + 0.01, 8.0), 0.0);
        let e = |k: f32| EmissionParams { sharpness: k, ..EmissionParams::default() }.validate();
        assert!(e(2.0).is_ok() && e(32.0).is_ok());
        for bad in [1.9, 33.0, f32::NAN] {
            assert!(e(bad).is_err(), "{bad}");
        }
    }

    #[test]
    fn invalid_values_name_their_parameter() {
        let name = |e: Error| match e {
            Error::InvalidParameter { name, .. } => name,
            other => panic!("unexpected {other}"),
        };
        let gas = |f: fn(&mut GasParams)| {
            let mut p = GasParams::default();
            f(&mut p);
            name(p.validate().unwrap_err())
        };
        assert_eq!(gas(|p| p.size = 7), "size");
        assert_eq!(gas(|p| p.base_frequency = f32::NAN), "frequency");
        assert_eq!(gas(|p| p.base_frequency = 200.0), "frequency");
        assert_eq!(gas(|p| p.fade_radius = 2.0), "fade-radius");
        assert_eq!(gas(|p| p.density_scale[3] = -1.0), "density-scale");
        assert_eq!(gas(|p| p.gain = 0.0), "gain");
        assert_eq!(gas(|p| p.gain = 1.5), "gain");
        assert_eq!(gas(|p| p.gain = f32::NAN), "gain");
        assert_eq!(gas(|p| p.contrast = -1.0), "contrast");
        assert_eq!(gas(|p| p.contrast = 13.0), "contrast");

        let camera = |f: fn(&mut Camera)| {
            let mut c = Camera::default();
            f(&mut c);
            name(c.validate().unwrap_err())
        };
        assert_eq!(camera(|c| c.fov_y_degrees = 180.0), "fov");
        assert_eq!(camera(|c| c.fov_y_degrees = 0.0), "fov");
        assert_eq!(camera(|c| c.target = c.eye), "target");
        assert_eq!(camera(|c| c.up = c.target - c.eye), "up");
        assert_eq!(camera(|c| c.eye.x = f32::INFINITY), "eye");
        assert_eq!(camera(|c| c.eye.y = f32::NAN), "eye");
        assert_eq!(camera(|c| c.target.z = f32::NAN), "target");
        for star in [Vec3::new(f32::NAN, 0.0, 0.0), Vec3::new(0.0, 0.0, f32::NEG_INFINITY)] {
            let e = EmissionParams::default().with_star(star);
            assert_eq!(name(e.validate().unwrap_err()), "star");
        }
        let many =
            EmissionParams { stars: vec![Star::at(Vec3::ZERO); Star::MAX_COUNT + 1], ..Default::default() };
        assert_eq!(name(many.validate().unwrap_err()), "star");
        let none = EmissionParams { stars: Vec::new(), ..Default::default() };
        assert_eq!(name(none.validate().unwrap_err()), "star");
        for reach in [0.0, -1.0, 1e-30, f32::NAN, f32::INFINITY, Star::MAX_REACH * 2.0] {
            let e =
                EmissionParams { stars: vec![Star { position: Vec3::ZERO, reach }], ..Default::default() };
            assert_eq!(name(e.validate().unwrap_err()), "star");
        }

        let e = EmissionParams { hydrogen: Ramp { a: 0.4, b: 0.15 }, ..EmissionParams::default() };
        assert_eq!(name(e.validate().unwrap_err()), "hydrogen-ramp");
        // Each end finite, but the width overflows f32: refused before it blackens an image.
        let e = EmissionParams { oxygen: Ramp { a: -3e38, b: 3e38 }, ..EmissionParams::default() };
        assert_eq!(name(e.validate().unwrap_err()), "oxygen-ramp");
        let r = RenderParams { step: 0.0, ..RenderParams::default() };
        assert_eq!(name(r.validate().unwrap_err()), "step");
    }
}

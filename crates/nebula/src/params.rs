//! One parameter struct per pipeline stage. `Default` is the documented default and `validate`
//! is the one place that says what a valid value is; the front ends only translate.

use glam::Vec3;

use crate::error::{Error, Result};
use crate::volume::MIN_SIZE;

/// Step of the thesis's ray caster: 1/200 of the cube's side.
pub const THESIS_STEP: f32 = 2.0 / 200.0;

/// Largest image side accepted, in pixels.
pub const MAX_IMAGE_SIDE: u32 = 16384;

/// Gas generation.
#[derive(Debug, Clone, PartialEq)]
pub struct GasParams {
    /// Voxels per side of the cube (at least 8). Default 256, as in the thesis.
    pub size: usize,
    /// Picks the nebula; every seed gives a different one. Default 5 (chosen by eye: its star
    /// sits in a cavity, so the fronts light up around it).
    pub seed: u64,
    /// Noise cycles across the cube's side in the first octave. Default 3.
    pub base_frequency: f32,
    /// Distance from the centre (the cube's half-side is 1) at which the fade reaches zero, in
    /// (0, √3] so that the corners are dark. Default 1: the gas fills the inscribed sphere.
    pub fade_radius: f32,
    /// Multiplier per channel: hydrogen, oxygen, sulfur, neutral. Default 1 each.
    pub density_scale: [f32; 4],
}

impl Default for GasParams {
    fn default() -> Self {
        GasParams { size: 256, seed: 5, base_frequency: 3.0, fade_radius: 1.0, density_scale: [1.0; 4] }
    }
}

impl GasParams {
    /// The lowest base frequency: a hundredth of a cycle across the cube is already flat.
    pub const MIN_FREQUENCY: f32 = 0.01;

    /// Checks every field; the error names the first one at fault.
    pub fn validate(&self) -> Result<()> {
        if self.size < MIN_SIZE {
            return Err(Error::invalid("size", format!("an integer of at least {MIN_SIZE}"), self.size));
        }
        let max_frequency = self.size as f32 / 2.0;
        if !(self.base_frequency >= Self::MIN_FREQUENCY && self.base_frequency <= max_frequency) {
            return Err(Error::invalid(
                "frequency",
                format!(
                    "a number in [{}, {max_frequency}] (cycles across the cube; the first octave must span two voxels)",
                    Self::MIN_FREQUENCY
                ),
                self.base_frequency,
            ));
        }
        let corner = 3f32.sqrt();
        if !(self.fade_radius.is_finite() && self.fade_radius > 0.0 && self.fade_radius <= corner) {
            return Err(Error::invalid(
                "fade-radius",
                "a number in (0, 1.732] (zero by the cube's corners at √3)",
                self.fade_radius,
            ));
        }
        for (&scale, name) in self.density_scale.iter().zip(["hydrogen", "oxygen", "sulfur", "neutral"]) {
            if !(0.0..=1000.0).contains(&scale) {
                return Err(Error::invalid(
                    "density-scale",
                    format!("a number in [0, 1000] for {name}"),
                    scale,
                ));
            }
        }
        Ok(())
    }
}

/// The curved ramp of one element: strength 1 at the middle of (a, b), falling to 0 at its ends.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Ramp {
    /// Optical depth where the element starts to emit.
    pub a: f32,
    /// Optical depth where it stops.
    pub b: f32,
}

impl Ramp {
    /// Oxygen's band: (-0.2, 0.4). It already emits at the star.
    pub const OXYGEN: Ramp = Ramp { a: -0.2, b: 0.4 };
    /// Hydrogen's band: (0.15, 0.4).
    pub const HYDROGEN: Ramp = Ramp { a: 0.15, b: 0.4 };
    /// Sulfur's band: (0.16, 0.4), at the ionization front.
    pub const SULFUR: Ramp = Ramp { a: 0.16, b: 0.4 };

    /// Emission strength at optical depth `x`: `1 - ((x - (a + (b - a)/2)) * 2/(b - a))^2`
    /// for a < x < b, else 0.
    #[inline]
    pub fn strength(self, x: f32) -> f32 {
        if x > self.a && x < self.b {
            let u = (x - (self.a + (self.b - self.a) * 0.5)) * 2.0 / (self.b - self.a);
            1.0 - u * u
        } else {
            0.0
        }
    }

    fn validate(self, name: &'static str) -> Result<()> {
        if !(self.a.is_finite() && self.b.is_finite() && self.a < self.b) {
            return Err(Error::invalid(
                name,
                "two finite numbers a,b with a < b",
                format!("{},{}", self.a, self.b),
            ));
        }
        Ok(())
    }
}

/// Colours given to the elements.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Palette {
    /// False colours of the Hubble palette: sulfur red, hydrogen green, oxygen blue.
    #[default]
    Sho,
    /// Hydrogen alone, in its natural red.
    Hydrogen,
}

impl Palette {
    /// Every palette, in the order the help lists them.
    pub const ALL: [Palette; 2] = [Palette::Sho, Palette::Hydrogen];

    /// Its name on the command line and in files.
    pub fn name(self) -> &'static str {
        match self {
            Palette::Sho => "sho",
            Palette::Hydrogen => "hydrogen",
        }
    }

    /// Linear RGB colour of hydrogen, oxygen and sulfur, in that order.
    pub fn colours(self) -> [Vec3; 3] {
        match self {
            Palette::Sho => [Vec3::Y, Vec3::Z, Vec3::X],
            Palette::Hydrogen => [Vec3::X, Vec3::ZERO, Vec3::ZERO],
        }
    }
}

/// How the optical depth toward the star is computed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum BakeMethod {
    /// One O(N^3) sweep outward from the star by short characteristics (see `sweep`).
    #[default]
    Sweep,
    /// Integrate along each voxel's segment to the star with step h/2: the reference, O(N^4).
    Exact,
}

impl BakeMethod {
    /// Every method, in the order the help lists them.
    pub const ALL: [BakeMethod; 2] = [BakeMethod::Sweep, BakeMethod::Exact];

    /// Its name on the command line.
    pub fn name(self) -> &'static str {
        match self {
            BakeMethod::Sweep => "sweep",
            BakeMethod::Exact => "exact",
        }
    }
}

/// The emission bake.
#[derive(Debug, Clone, PartialEq)]
pub struct EmissionParams {
    /// The ionizing star in cube coordinates; it may lie outside the cube. Default (0, 0, 0).
    pub star: Vec3,
    /// Element colours. Default `sho`.
    pub palette: Palette,
    /// Oxygen's band. Default (-0.2, 0.4).
    pub oxygen: Ramp,
    /// Hydrogen's band. Default (0.15, 0.4).
    pub hydrogen: Ramp,
    /// Sulfur's band. Default (0.16, 0.4).
    pub sulfur: Ramp,
    /// Default `sweep`.
    pub method: BakeMethod,
}

impl Default for EmissionParams {
    fn default() -> Self {
        EmissionParams {
            star: Vec3::ZERO,
            palette: Palette::Sho,
            oxygen: Ramp::OXYGEN,
            hydrogen: Ramp::HYDROGEN,
            sulfur: Ramp::SULFUR,
            method: BakeMethod::Sweep,
        }
    }
}

impl EmissionParams {
    /// Checks every field; the error names the first one at fault.
    pub fn validate(&self) -> Result<()> {
        if !(self.star.is_finite() && self.star.abs().max_element() <= MAX_COORDINATE) {
            return Err(Error::invalid("star", coordinate_expectation(), fmt_vec(self.star)));
        }
        self.oxygen.validate("oxygen-ramp")?;
        self.hydrogen.validate("hydrogen-ramp")?;
        self.sulfur.validate("sulfur-ramp")
    }
}

/// A pinhole camera.
#[derive(Debug, Clone, PartialEq)]
pub struct Camera {
    /// Where the eye is. Default (1.3, 0.75, 2.2): a three-quarter view from outside, the gas
    /// filling the frame.
    pub eye: Vec3,
    /// The point looked at. Default the centre.
    pub target: Vec3,
    /// Which way is up. Default +y.
    pub up: Vec3,
    /// Vertical field of view in degrees, in (0, 180). Default 45.
    pub fov_y_degrees: f32,
}

impl Default for Camera {
    fn default() -> Self {
        Camera { eye: Vec3::new(1.3, 0.75, 2.2), target: Vec3::ZERO, up: Vec3::Y, fov_y_degrees: 45.0 }
    }
}

impl Camera {
    /// Checks every field; the error names the first one at fault. Written so that NaN fails
    /// every test.
    pub fn validate(&self) -> Result<()> {
        for (v, name) in [(self.eye, "eye"), (self.target, "target")] {
            if !(v.is_finite() && v.abs().max_element() <= MAX_COORDINATE) {
                return Err(Error::invalid(name, coordinate_expectation(), fmt_vec(v)));
            }
        }
        if !(self.up.is_finite() && self.up.length() > 1e-6) {
            return Err(Error::invalid("up", "a finite, non-zero direction x,y,z", fmt_vec(self.up)));
        }
        if !(self.fov_y_degrees > 0.0 && self.fov_y_degrees < 180.0) {
            return Err(Error::invalid("fov", "degrees in (0, 180)", self.fov_y_degrees));
        }
        let forward = self.target - self.eye;
        if !(forward.length() >= 1e-6) {
            return Err(Error::invalid("target", "a point different from the eye", fmt_vec(self.target)));
        }
        if !(forward.normalize().cross(self.up.normalize()).length() >= 1e-5) {
            return Err(Error::invalid(
                "up",
                "a direction not parallel to the view direction",
                fmt_vec(self.up),
            ));
        }
        Ok(())
    }
}

/// Largest coordinate accepted for the eye, the target and the star, in cube units (the cube's
/// half-side is 1): far enough for any view, near enough that single precision keeps its step.
pub const MAX_COORDINATE: f32 = 1000.0;

fn coordinate_expectation() -> String {
    format!("three numbers x,y,z within ±{MAX_COORDINATE}")
}

/// The ray caster.
#[derive(Debug, Clone, PartialEq)]
pub struct RenderParams {
    /// Image width in pixels. Default 1024.
    pub width: u32,
    /// Image height in pixels. Default 768.
    pub height: u32,
    /// Distance between samples along a ray, in cube units (the side is 2). The blending factors
    /// 0.016 and 0.02 belong to the thesis's step 2/200 and are rescaled for other steps.
    pub step: f32,
    /// Start each ray at a per-pixel pseudo-random fraction of a step instead of half a step,
    /// which trades the wood-grain pattern of regular sampling for fine, fixed noise.
    pub jitter: bool,
}

impl Default for RenderParams {
    fn default() -> Self {
        Preset::default().render_params()
    }
}

impl RenderParams {
    /// Smallest accepted step: finer gains nothing visible and makes rays very long.
    pub const MIN_STEP: f32 = 1e-4;

    /// Checks every field; the error names the first one at fault.
    pub fn validate(&self) -> Result<()> {
        for (v, name) in [(self.width, "width"), (self.height, "height")] {
            if v == 0 || v > MAX_IMAGE_SIDE {
                return Err(Error::invalid(name, format!("pixels in 1..={MAX_IMAGE_SIDE}"), v));
            }
        }
        if !(self.step >= Self::MIN_STEP && self.step <= 0.5) {
            return Err(Error::invalid(
                "step",
                format!("a number in [{}, 0.5] (cube units; the side is 2)", Self::MIN_STEP),
                self.step,
            ));
        }
        Ok(())
    }
}

/// The curve that maps exposed linear light to display values in [0, 1].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum ToneMap {
    /// Clip at 1, as the thesis does.
    Clamp,
    /// `1 - exp(-v)` on the brightest channel, the others scaled alike: bright cores roll off and keep their hue.
    #[default]
    Exponential,
    /// `v / (1 + v)` on the brightest channel, the others scaled alike: a softer, flatter roll-off.
    Reinhard,
}

impl ToneMap {
    /// Every curve, in the order the help lists them.
    pub const ALL: [ToneMap; 3] = [ToneMap::Clamp, ToneMap::Exponential, ToneMap::Reinhard];

    /// Its name on the command line.
    pub fn name(self) -> &'static str {
        match self {
            ToneMap::Clamp => "clamp",
            ToneMap::Exponential => "exponential",
            ToneMap::Reinhard => "reinhard",
        }
    }
}

/// From linear light to 8-bit pixels.
#[derive(Debug, Clone, PartialEq)]
pub struct ToneParams {
    /// Multiplies the light before the curve.
    pub exposure: f32,
    /// The curve.
    pub tone_map: ToneMap,
    /// Encode with the sRGB transfer function (what displays expect) instead of writing linear
    /// values.
    pub srgb: bool,
}

impl Default for ToneParams {
    fn default() -> Self {
        Preset::default().tone_params()
    }
}

impl ToneParams {
    /// Checks every field.
    pub fn validate(&self) -> Result<()> {
        if !(self.exposure.is_finite() && self.exposure > 0.0) {
            return Err(Error::invalid("exposure", "a finite number > 0", self.exposure));
        }
        Ok(())
    }
}

/// A named set of render and tone settings.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Preset {
    /// Step 2/400 with jittered starts, exposure 1.6, the exponential tone curve, linear output.
    /// The thesis tuned its constants by eye on linear output; sRGB encoding lifts the faint
    /// oxygen haze and washes the colours out, so it is an option, not the default.
    #[default]
    Default,
    /// The thesis exactly: step 2/200, samples at t0 + (k + 0.5) s, output round(255 clamp(C)),
    /// no gamma.
    Thesis,
}

impl Preset {
    /// Every preset, in the order the help lists them.
    pub const ALL: [Preset; 2] = [Preset::Default, Preset::Thesis];

    /// Its name on the command line.
    pub fn name(self) -> &'static str {
        match self {
            Preset::Default => "default",
            Preset::Thesis => "thesis",
        }
    }

    /// Ray-caster settings at the default image size.
    pub fn render_params(self) -> RenderParams {
        match self {
            Preset::Default => {
                RenderParams { width: 1024, height: 768, step: THESIS_STEP / 2.0, jitter: true }
            }
            Preset::Thesis => RenderParams { width: 1024, height: 768, step: THESIS_STEP, jitter: false },
        }
    }

    /// Tone settings.
    pub fn tone_params(self) -> ToneParams {
        match self {
            Preset::Default => ToneParams { exposure: 1.6, tone_map: ToneMap::Exponential, srgb: false },
            Preset::Thesis => ToneParams { exposure: 1.0, tone_map: ToneMap::Clamp, srgb: false },
        }
    }
}

fn fmt_vec(v: Vec3) -> String {
    format!("{},{},{}", v.x, v.y, v.z)
}

#[cfg(test)]
mod tests {
    use super::*;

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
            let e = EmissionParams { star, ..EmissionParams::default() };
            assert_eq!(name(e.validate().unwrap_err()), "star");
        }

        let e = EmissionParams { hydrogen: Ramp { a: 0.4, b: 0.15 }, ..EmissionParams::default() };
        assert_eq!(name(e.validate().unwrap_err()), "hydrogen-ramp");
        let r = RenderParams { step: 0.0, ..RenderParams::default() };
        assert_eq!(name(r.validate().unwrap_err()), "step");
    }
}

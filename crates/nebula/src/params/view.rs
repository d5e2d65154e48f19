//! What the picture is taken with: the camera, the ray caster and the tone curve.

use glam::Vec3;

use super::{MAX_IMAGE_SIDE, Preset, check_coordinate, fmt_vec};
use crate::error::{Error, Result};

/// A pinhole camera.
#[derive(Debug, Clone, PartialEq)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(default, deny_unknown_fields)
)]
pub struct Camera {
    /// Where the eye is. Default (1.3, 0.75, 2.2): a three-quarter view from outside, the gas
    /// filling the frame.
    pub eye: Vec3,
    /// The point looked at. Default the centre.
    pub target: Vec3,
    /// Which way is up. Default +y.
    pub up: Vec3,
    /// Vertical field of view in degrees, in (0, 180). Default 45.
    #[cfg_attr(feature = "serde", serde(rename = "fov"))]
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
        check_coordinate("eye", self.eye)?;
        check_coordinate("target", self.target)?;
        if !(self.up.is_finite() && self.up.length() > 1e-6) {
            return Err(Error::invalid("up", "a finite, non-zero direction x,y,z", fmt_vec(self.up)));
        }
        if !(self.fov_y_degrees > 0.0 && self.fov_y_degrees < 180.0) {
            return Err(Error::invalid("fov", "degrees in (0, 180)", self.fov_y_degrees));
        }
        let forward = self.target - self.eye;
        if !(forward.length() >= 1e-6) {
            return Err(Error::invalid(
                "target",
                format!("a point at least 1e-6 from the eye (at {})", fmt_vec(self.eye)),
                fmt_vec(self.target),
            ));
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

/// The ray caster.
#[derive(Debug, Clone, PartialEq)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(default, deny_unknown_fields)
)]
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
    /// Detail added at render time, finer than the volume holds (`render::detail`): its amount,
    /// in [0, 3]; 0 is off, as in the thesis. Default the default preset's, 1.6.
    pub detail: f32,
    /// Ionization fronts evaluated at every sample (`render::fronts`): 0 renders the bands as
    /// baked into the emission volume, as in the thesis; above 0 the caster applies them to the
    /// interpolated depth, shifted where the detail thickens or thins the gas by this many times
    /// [`crate::render::fronts::FRONT_LENGTH`]. In [0, 4]. Default the default preset's, 2.
    pub fronts: f32,
    /// How the CPU casts: [`Caster::Slices`] (plane by plane, faster; the default preset's) or
    /// [`Caster::Rays`] (the thesis's bits, and the reference).
    pub caster: Caster,
    /// How the dust reddens the gas's own light, in [0, 1]: each channel meets the neutral gas's
    /// opacity (taken at V) times `1 + reddening (A_λ / A_V - 1)` for the wavelength it holds
    /// (`params::extinction`, Cardelli et al. 1989), so [O III] behind a lane is dimmed more than
    /// Hα and [S II], and silhouettes come out red at their edges. 0 dims every channel alike, as
    /// in the thesis. Default the default preset's, 1 (left out of files at 0, as files written
    /// before it have it).
    #[cfg_attr(feature = "serde", serde(default, skip_serializing_if = "is_zero"))]
    pub reddening: f32,
    /// The wavelengths, in nm, that the three channels hold (`Palette::channel_nm`). The pipeline
    /// sets them from the palette; not in files.
    #[cfg_attr(feature = "serde", serde(skip, default = "line_channels"))]
    pub channel_nm: [f32; 3],
}

#[cfg(feature = "serde")]
fn is_zero(v: &f32) -> bool {
    *v == 0.0
}

#[cfg(feature = "serde")]
fn line_channels() -> [f32; 3] {
    super::extinction::LINE_NM
}

/// How the CPU caster walks the volume.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize), serde(rename_all = "lowercase"))]
pub enum Caster {
    /// Ray by ray, samples every `step` from where each ray enters: the `thesis` preset's
    /// exact pixels.
    #[default]
    Rays,
    /// Plane by plane (shear-warp, `render::fast::slices`): samples where rays cross the voxel
    /// planes across their dominant axis, and, for a shaded look (render-time fronts, detail,
    /// reddening), as many more between each two as `step` asks where a voxel is longer; so
    /// `jitter` does not apply, but dithers where the detail is read along the planes. Several
    /// times faster; as close as the rays to a converged image of the default look, within
    /// 45 dB of the reference renderer from 96^3 up for baked emission. The default preset's.
    Slices,
}

impl Caster {
    /// Every caster, in the order the help lists them.
    pub const ALL: [Caster; 2] = [Caster::Rays, Caster::Slices];

    /// The command line's name.
    pub fn name(self) -> &'static str {
        match self {
            Caster::Rays => "rays",
            Caster::Slices => "slices",
        }
    }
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
        Self::check_detail(self.detail)?;
        Self::check_fronts(self.fronts)?;
        check_amount("reddening", self.reddening, 1.0, "0 dims every channel alike")?;
        Ok(())
    }

    /// Per channel (red, green, blue, then opacity), the factor on the neutral gas's opacity:
    /// `1 + reddening (A_λ / A_V - 1)` at the channel's wavelength, and 1 for the opacity the
    /// image keeps (at V). All ones without reddening, which leaves every caster's bits as they
    /// were. Every caster takes them from here.
    pub fn channel_opacity(&self) -> [f32; 4] {
        if self.reddening == 0.0 {
            return [1.0; 4];
        }
        let [r, g, b] =
            super::extinction::channel_extinction(self.channel_nm).map(|k| 1.0 + self.reddening * (k - 1.0));
        [r, g, b, 1.0]
    }

    /// The largest fronts amount: beyond it the shift saturates at
    /// [`crate::render::fronts::MAX_SHIFT`] in all but the thinnest gas.
    pub const MAX_FRONTS: f32 = 4.0;

    /// Checks a fronts amount: a number in [0, MAX_FRONTS].
    pub fn check_fronts(amount: f32) -> Result<()> {
        check_amount("fronts", amount, Self::MAX_FRONTS, "0 renders the baked bands")
    }

    /// The largest detail amount: beyond it the brightest sheets are e^(2 a) = 400 times the mean
    /// and the picture is all speckle.
    pub const MAX_DETAIL: f32 = 3.0;

    /// Checks a detail amount: a number in [0, MAX_DETAIL].
    pub fn check_detail(amount: f32) -> Result<()> {
        check_amount("detail", amount, Self::MAX_DETAIL, "0 turns it off")
    }
}

/// An amount in [0, max], named `name`; `zero` says what 0 means.
fn check_amount(name: &'static str, amount: f32, max: f32, zero: &str) -> Result<()> {
    if (0.0..=max).contains(&amount) {
        Ok(())
    } else {
        Err(Error::invalid(name, format!("a number in [0, {max}] ({zero})"), amount))
    }
}

/// The curve that maps exposed linear light to display values in [0, 1].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize), serde(rename_all = "lowercase"))]
pub enum ToneMap {
    /// Clip at 1, as the thesis does.
    Clamp,
    /// `1 - exp(-v)` on the brightest channel, the others scaled alike: bright cores roll off and keep their hue.
    #[default]
    Exponential,
    /// `v / (1 + v)` on the brightest channel, the others scaled alike: a softer, flatter roll-off.
    Reinhard,
    /// `asinh(v / 0.1) / asinh(4 / 0.1)` on the brightest channel, the others scaled alike: the
    /// astronomers' stretch for colour composites (Lupton et al. 2004, PASP 116, 133), which lifts
    /// faint gas about twofold and reaches white only at 4.
    Asinh,
    /// The same asinh stretch on each channel apart, as a sensor's channels fill apart and as
    /// narrowband images are stretched: faint gas keeps its hue, bright gas runs toward white.
    #[cfg_attr(feature = "serde", serde(rename = "asinh-rgb"))]
    AsinhRgb,
}

impl ToneMap {
    /// Every curve, in the order the help lists them.
    pub const ALL: [ToneMap; 5] =
        [ToneMap::Clamp, ToneMap::Exponential, ToneMap::Reinhard, ToneMap::Asinh, ToneMap::AsinhRgb];

    /// Its name on the command line.
    pub fn name(self) -> &'static str {
        match self {
            ToneMap::Clamp => "clamp",
            ToneMap::Exponential => "exponential",
            ToneMap::Reinhard => "reinhard",
            ToneMap::Asinh => "asinh",
            ToneMap::AsinhRgb => "asinh-rgb",
        }
    }
}

/// What lies behind the nebula where no star does.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize), serde(rename_all = "lowercase"))]
pub enum Sky {
    /// Nothing: the picture is black where the gas is not, for compositing.
    #[default]
    Black,
    /// A faint sky (`render::sky`): airglow and the diffuse Hα of the Galaxy's warm ionized gas,
    /// seen through the nebula's dust, so that no part of a photograph is pure black.
    Faint,
}

impl Sky {
    /// Every sky, in the order the help lists them.
    pub const ALL: [Sky; 2] = [Sky::Faint, Sky::Black];

    /// Its name on the command line.
    pub fn name(self) -> &'static str {
        match self {
            Sky::Black => "black",
            Sky::Faint => "faint",
        }
    }

    /// Whether it is [`Sky::Black`] (left out of scene files).
    pub fn is_black(&self) -> bool {
        *self == Sky::Black
    }
}

/// The diffraction spikes a telescope puts on its bright stars: the light the struts holding
/// its secondary mirror diffract, in lines across each star (`render::stars::spike_lines`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize), serde(rename_all = "lowercase"))]
pub enum Spikes {
    /// None, as a refractor or a camera lens records stars.
    #[default]
    None,
    /// Hubble's: four spikes, from the four vanes of its secondary's spider.
    Hst,
    /// Webb's: six spikes from its hexagonal segments and three struts, and two fainter ones
    /// from the vertical strut.
    Jwst,
}

impl Spikes {
    /// Every kind, in the order the help lists them.
    pub const ALL: [Spikes; 3] = [Spikes::None, Spikes::Hst, Spikes::Jwst];

    /// Its name on the command line.
    pub fn name(self) -> &'static str {
        match self {
            Spikes::None => "none",
            Spikes::Hst => "hst",
            Spikes::Jwst => "jwst",
        }
    }

    /// Whether it is [`Spikes::None`] (left out of scene files).
    pub fn is_none(&self) -> bool {
        *self == Spikes::None
    }
}

/// How a framed camera crops the nebula.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize), serde(rename_all = "lowercase"))]
pub enum Framing {
    /// Closer in, as a photographer crops: the nebula's structure fills the frame and runs past
    /// its edges.
    #[default]
    Fill,
    /// The whole lit nebula inside the frame, with dark sky around it.
    Whole,
}

impl Framing {
    /// Every framing, in the order the help lists them.
    pub const ALL: [Framing; 2] = [Framing::Fill, Framing::Whole];

    /// Its name on the command line.
    pub fn name(self) -> &'static str {
        match self {
            Framing::Fill => "fill",
            Framing::Whole => "whole",
        }
    }
}

/// From linear light to 8-bit pixels.
#[derive(Debug, Clone, PartialEq)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(default, deny_unknown_fields)
)]
pub struct ToneParams {
    /// Multiplies the light before the curve.
    pub exposure: f32,
    /// The curve.
    pub tone_map: ToneMap,
    /// Encode with the sRGB transfer function (what displays expect) instead of writing linear
    /// values.
    pub srgb: bool,
    /// Ordered dither before rounding to 8 bits (`tonemap::to_rgb8`), against banding in smooth
    /// faint gas; 16-bit output needs none. On in the default preset, off in the thesis's.
    pub dither: bool,
    /// Meter the light on the picture's own highlights before `exposure` (`tonemap::metering_gain`),
    /// as a camera meters a scene: every nebula's bright fronts then reach the top of the range,
    /// however much light its stars and gas give. On in the default preset; off in the thesis's,
    /// and in scene files that do not say so (their exposure was set by hand).
    #[cfg_attr(feature = "serde", serde(default))]
    pub meter: bool,
}

impl Default for ToneParams {
    fn default() -> Self {
        Preset::default().tone_params()
    }
}

impl ToneParams {
    /// These parameters with the light scaled by a metered `gain` (`tonemap::metering_gain`) into
    /// the exposure, and the metering done.
    pub fn with_gain(&self, gain: f32) -> ToneParams {
        ToneParams { exposure: self.exposure * gain, meter: false, ..self.clone() }
    }

    /// Checks every field.
    pub fn validate(&self) -> Result<()> {
        if !(self.exposure.is_finite() && self.exposure > 0.0) {
            return Err(Error::invalid("exposure", "a finite number > 0", self.exposure));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reddening_dims_blue_light_more_and_none_dims_every_channel_alike() {
        let thesis = Preset::Thesis.render_params();
        assert_eq!(thesis.channel_opacity(), [1.0; 4], "the thesis's bits");
        let default = Preset::Default.render_params();
        let [s, h, o, v] = default.channel_opacity();
        // Cardelli et al. 1989 at R_V 3.1: 0.794, 0.818 and 1.12 of V's.
        assert!((s - 0.794).abs() < 0.004 && (h - 0.818).abs() < 0.004 && (o - 1.12).abs() < 0.004);
        assert_eq!(v, 1.0, "the image's opacity stays V's");
        let half = RenderParams { reddening: 0.5, ..default.clone() }.channel_opacity();
        assert!((half[2] - 1.06).abs() < 0.003, "{half:?}");
        for bad in [-0.1, 1.5, f32::NAN] {
            let error = RenderParams { reddening: bad, ..default.clone() }.validate().unwrap_err();
            assert!(error.to_string().starts_with("reddening"), "{error}");
        }
    }
}

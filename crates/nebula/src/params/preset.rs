//! Named sets of render and tone settings.

use super::extinction::LINE_NM;
use glam::Vec3;

use super::{
    Caster, EmissionParams, GasParams, Palette, Ramp, RenderParams, Sky, StarPlacement, THESIS_STEP, ToneMap,
    ToneParams,
};

/// The default preset's octave gain (see [`GasParams::gain`]).
const DEFAULT_GAIN: f32 = 0.6;
/// The default preset's density contrast (see [`GasParams::contrast`]).
const DEFAULT_CONTRAST: f32 = 6.0;
/// The default preset's channel coupling (see [`GasParams::coupling`]).
const DEFAULT_COUPLING: f32 = 0.8;
/// The default preset's ridged share of each octave (see [`GasParams::ridges`]): a little bounds
/// the lit region by sheets of dense gas, so that it is no longer round.
const DEFAULT_RIDGES: f32 = 0.1;

/// The default preset's exposure, after the metering (`tonemap::metering_gain`), which scales
/// each picture's highlight to the typical one's: the brightest fronts and the cluster reach the
/// top of the range (the 99.9th percentile of luminance 0.80 to 0.82 over seeds 1 to 8 and 17
/// to 24, in the 0.70 to 1.0 of photographs).
const DEFAULT_EXPOSURE: f32 = 3.9;

/// The three elements' bands of optical depth.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Ramps {
    /// Oxygen's.
    pub oxygen: Ramp,
    /// Hydrogen's.
    pub hydrogen: Ramp,
    /// Sulfur's.
    pub sulfur: Ramp,
}

/// The default preset's render-time detail amount (see [`RenderParams::detail`]).
/// The sculpted gas (`bake::sculpt`) carries the large structure; the detail adds the fine
/// grain of real frames, at full strength at the fronts and in the neutral gas and at
/// `render::fronts::DETAIL_INTERIOR` of it in the smooth ionized interior.
const DEFAULT_DETAIL: f32 = 1.7;
/// The default preset's render-time fronts amount (see [`RenderParams::fronts`]).
const DEFAULT_FRONTS: f32 = 2.0;
/// The default preset's band sharpness (see [`Preset::sharpness`]).
const DEFAULT_SHARPNESS: f32 = 8.0;

/// A named set of gas, star, render and tone settings.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize), serde(rename_all = "lowercase"))]
pub enum Preset {
    /// The star placed from the gas (`--star auto`), the gas sculpted by it with globules in
    /// its cavity, dust that reddens, the Hubble palette as processed, a faint sky, dense
    /// stars, step 2/200 (the thesis's) with jittered starts, metering, exposure 3.9, the asinh stretch
    /// on each channel (faint gas shows, bright fronts go white), linear output.
    /// The thesis tuned its constants by eye on linear output; sRGB encoding lifts the faint
    /// oxygen haze and washes the colours out, so it is an option, not the default.
    #[default]
    Default,
    /// The thesis exactly: the star at the centre, step 2/200, samples at t0 + (k + 0.5) s,
    /// output round(255 clamp(C)), no gamma.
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
            Preset::Default => RenderParams {
                width: 1024,
                height: 768,
                step: THESIS_STEP,
                jitter: true,
                detail: DEFAULT_DETAIL,
                fronts: DEFAULT_FRONTS,
                caster: Caster::Slices,
                reddening: 1.0,
                channel_nm: LINE_NM,
            },
            Preset::Thesis => RenderParams {
                width: 1024,
                height: 768,
                step: THESIS_STEP,
                jitter: false,
                detail: 0.0,
                fronts: 0.0,
                caster: Caster::Rays,
                reddening: 0.0,
                channel_nm: LINE_NM,
            },
        }
    }

    /// The gas: the thesis's is four independent linear fields with octaves of gain 1/2; the
    /// default's has more small-scale structure, log-normal-like contrast, one gas shared by the
    /// elements and the neutral gas, so that rims and shadows follow the same clumps, and a touch
    /// of ridged octaves. Only the shape (gain, contrast, coupling, ridges) differs; the other
    /// fields are [`GasParams::default`]'s.
    pub fn gas(self) -> GasParams {
        match self {
            Preset::Default => GasParams {
                gain: DEFAULT_GAIN,
                contrast: DEFAULT_CONTRAST,
                coupling: DEFAULT_COUPLING,
                ridges: DEFAULT_RIDGES,
                ..GasParams::default()
            },
            Preset::Thesis => GasParams::default(),
        }
    }

    /// The elements' bands. The thesis's give all three the same outer edge (0.4), so oxygen
    /// covers the whole lit region. The default's follow the ionization structure of a real
    /// H II region (Osterbrock & Ferland 2006, ch. 2 and 5): hydrogen glows wherever the gas is
    /// ionized, [O III] only in the inner, highly ionized zone, [S II] only in the partly ionized
    /// layer at the front. In the Hubble palette the inside comes out teal and the rims gold.
    pub fn ramps(self) -> Ramps {
        match self {
            Preset::Default => Ramps {
                oxygen: Ramp { a: -0.2, b: 0.25 },
                hydrogen: Ramp { a: -0.1, b: 0.45 },
                sulfur: Ramp { a: 0.25, b: 0.45 },
            },
            Preset::Thesis => Ramps { oxygen: Ramp::OXYGEN, hydrogen: Ramp::HYDROGEN, sulfur: Ramp::SULFUR },
        }
    }

    /// The bake's parameters with this preset's bands, sharpness and palette, and one star at
    /// the centre.
    pub fn emission_params(self) -> EmissionParams {
        let Ramps { oxygen, hydrogen, sulfur } = self.ramps();
        EmissionParams {
            oxygen,
            hydrogen,
            sulfur,
            sharpness: self.sharpness(),
            palette: self.palette(),
            sculpt: self.sculpt(),
            globules: self.globules(),
            ..EmissionParams::default()
        }
    }

    /// How far the stars shape their gas (`bake::sculpt`): fully, or not at all as in the thesis.
    pub fn sculpt(self) -> f32 {
        match self {
            Preset::Default => 1.0,
            Preset::Thesis => 0.0,
        }
    }

    /// How many globules the stars' cavity holds (`bake::globules`): none in the thesis.
    pub fn globules(self) -> u32 {
        match self {
            Preset::Default => 224,
            Preset::Thesis => 0,
        }
    }

    /// The palette: the Hubble palette as processed images show it, or the thesis's raw
    /// primaries.
    pub fn palette(self) -> Palette {
        match self {
            Preset::Default => Palette::Hubble,
            Preset::Thesis => Palette::Sho,
        }
    }

    /// Whether stars are drawn: the background field and the ionizing stars.
    pub fn stars(self) -> bool {
        matches!(self, Preset::Default)
    }

    /// What lies behind the gas: a faint sky, or black as in the thesis.
    pub fn sky(self) -> Sky {
        match self {
            Preset::Default => Sky::Faint,
            Preset::Thesis => Sky::Black,
        }
    }

    /// Whether the camera frames the lit nebula unless the eye or the target is given.
    pub fn framing(self) -> bool {
        matches!(self, Preset::Default)
    }

    /// Where the star goes unless placed: chosen from the gas, or at the centre as in the thesis.
    pub fn star(self) -> StarPlacement {
        match self {
            Preset::Default => StarPlacement::Auto,
            Preset::Thesis => StarPlacement::At(Vec3::ZERO),
        }
    }

    /// The bands' sharpness (`Ramp::strength_with`): the thesis's parabola, or a flatter band
    /// with steep edges, so that fronts in dense gas are crisp.
    pub fn sharpness(self) -> f32 {
        match self {
            Preset::Default => DEFAULT_SHARPNESS,
            Preset::Thesis => Ramp::THESIS_SHARPNESS,
        }
    }

    /// Tone settings.
    pub fn tone_params(self) -> ToneParams {
        match self {
            Preset::Default => ToneParams {
                exposure: DEFAULT_EXPOSURE,
                tone_map: ToneMap::AsinhRgb,
                srgb: false,
                dither: true,
                meter: true,
            },
            Preset::Thesis => ToneParams {
                exposure: 1.0,
                tone_map: ToneMap::Clamp,
                srgb: false,
                dither: false,
                meter: false,
            },
        }
    }
}

//! Named sets of render and tone settings.

use glam::Vec3;

use super::{GasParams, RenderParams, StarPlacement, THESIS_STEP, ToneMap, ToneParams};

/// The default preset's octave gain (see [`GasParams::gain`]).
const DEFAULT_GAIN: f32 = 0.6;
/// The default preset's density contrast (see [`GasParams::contrast`]).
const DEFAULT_CONTRAST: f32 = 0.0;

/// A named set of gas, star, render and tone settings.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize), serde(rename_all = "lowercase"))]
pub enum Preset {
    /// The star placed from the gas (`--star auto`), step 2/400 with jittered starts, exposure
    /// 1.6, the asinh stretch (faint outer gas shows, the centre does not clip), linear output.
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
            Preset::Default => {
                RenderParams { width: 1024, height: 768, step: THESIS_STEP / 2.0, jitter: true }
            }
            Preset::Thesis => RenderParams { width: 1024, height: 768, step: THESIS_STEP, jitter: false },
        }
    }

    /// The gas: the thesis's is linear with octaves of gain 1/2; the default's has more small-scale
    /// structure and log-normal-like contrast. Only the shape (gain and contrast) differs; the
    /// other fields are [`GasParams::default`]'s.
    pub fn gas(self) -> GasParams {
        match self {
            Preset::Default => {
                GasParams { gain: DEFAULT_GAIN, contrast: DEFAULT_CONTRAST, ..GasParams::default() }
            }
            Preset::Thesis => GasParams::default(),
        }
    }

    /// Whether stars are drawn: the background field and the ionizing stars.
    pub fn stars(self) -> bool {
        matches!(self, Preset::Default)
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

    /// Tone settings.
    pub fn tone_params(self) -> ToneParams {
        match self {
            Preset::Default => ToneParams { exposure: 1.6, tone_map: ToneMap::Asinh, srgb: false },
            Preset::Thesis => ToneParams { exposure: 1.0, tone_map: ToneMap::Clamp, srgb: false },
        }
    }
}

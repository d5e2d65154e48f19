//! A scene: every parameter that decides the picture, as one value. Scene files (TOML, through
//! `io::scene`) hold it, with the command line's names for the keys.

use super::animation::Animation;
use super::{Camera, EmissionParams, GasParams, RenderParams, Sky, Spikes, ToneParams};
use crate::error::Result;

/// Gas, light, camera, ray caster and tone: a whole picture.
#[derive(Debug, Clone, PartialEq, Default)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(default, deny_unknown_fields)
)]
pub struct Scene {
    /// `sky`: what lies behind the gas. Default black (as scene files written before it have
    /// it); left out of files when black.
    #[cfg_attr(feature = "serde", serde(skip_serializing_if = "Sky::is_black"))]
    pub sky: Sky,
    /// `spikes`: the telescope's diffraction spikes on bright stars. Default none; left out of
    /// files when none.
    #[cfg_attr(feature = "serde", serde(skip_serializing_if = "Spikes::is_none"))]
    pub spikes: Spikes,
    /// `[gas]`.
    pub gas: GasParams,
    /// `[emission]`.
    pub emission: EmissionParams,
    /// `[camera]`.
    pub camera: Camera,
    /// `[render]`.
    pub render: RenderParams,
    /// `[tone]`.
    pub tone: ToneParams,
    /// `[animation]`, for `nebula animate`; none in a still's scene.
    #[cfg_attr(feature = "serde", serde(skip_serializing_if = "Option::is_none"))]
    pub animation: Option<Animation>,
}

impl Scene {
    /// Checks every part; the error names the first parameter at fault.
    pub fn validate(&self) -> Result<()> {
        self.gas.validate()?;
        self.emission.validate()?;
        self.camera.validate()?;
        self.render.validate()?;
        self.tone.validate()?;
        match &self.animation {
            Some(animation) => animation.validate(self.emission.stars.len()),
            None => Ok(()),
        }
    }
}

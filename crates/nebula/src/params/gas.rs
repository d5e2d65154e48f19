//! Gas generation's parameters.

use crate::error::{Error, Result};
use crate::grid::MIN_SIZE;

/// Gas generation.
#[derive(Debug, Clone, PartialEq)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(default, deny_unknown_fields)
)]
pub struct GasParams {
    /// Voxels per side of the cube (at least 8). Default 256, as in the thesis.
    pub size: usize,
    /// Picks the nebula; every seed gives a different one. Default 5 (chosen by eye: its star
    /// sits in a cavity, so the fronts light up around it).
    pub seed: u64,
    /// Noise cycles across the cube's side in the first octave. Default 3.
    #[cfg_attr(feature = "serde", serde(rename = "frequency"))]
    pub base_frequency: f32,
    /// Distance from the centre (the cube's half-side is 1) at which the fade reaches zero, in
    /// (0, √3] so that the corners are dark. Default 1: the gas fills the inscribed sphere.
    pub fade_radius: f32,
    /// Multiplier per channel: hydrogen, oxygen, sulfur, neutral. Default 1 each.
    pub density_scale: [f32; 4],
    /// Amplitude of each octave relative to the one before, in (0, 1]. The thesis's 0.5 leaves
    /// the fine octaves nearly empty; more puts structure at small scales. Default 0.5.
    pub gain: f32,
    /// Contrast of the densities, in [0, 12]: each normalised value v becomes `v exp(c (v - 1/2))`,
    /// so that gas of middling density keeps it, denser gas grows exponentially and thinner gas
    /// thins, as in turbulent gas, whose density is close to log-normal (Vazquez-Semadeni 1994,
    /// ApJ 423, 681). 0 keeps v. Default 0.
    pub contrast: f32,
    /// How much the channels share one gas, in [0, 1]: each channel's octave sum moves this far
    /// toward hydrogen's before normalising. 0 keeps the thesis's four independent fields; 1 makes
    /// oxygen, sulfur and the neutral gas follow hydrogen's clumps, so that the elements glow
    /// where the gas is and differ only by the light reaching them, as in a real H II region,
    /// and the densest gas is the neutral, shadowing gas. Default 0.
    pub coupling: f32,
    /// How ridged each octave is, in [0, 1]: an octave's noise v becomes `v (1 - r) + r (1 - 2|v|)`,
    /// which at 1 turns the gas into thin sheets and filaments along the noise's zero sets
    /// (`gas::noise::Ridges`). 0 keeps the thesis's smooth octaves. Default 0.
    pub ridges: f32,
    /// Domain warping, in [0, 0.5] cube units: each voxel takes the octave sums found at its
    /// position moved by this much times a smooth random displacement (`gas::warp_target`), which
    /// bends the gas into swirls, folds and stretched filaments. 0 keeps the thesis's gas.
    /// Default 0.
    pub warp: f32,
}

impl Default for GasParams {
    fn default() -> Self {
        GasParams {
            size: 256,
            seed: 5,
            base_frequency: 3.0,
            fade_radius: 1.0,
            density_scale: [1.0; 4],
            gain: 0.5,
            contrast: 0.0,
            coupling: 0.0,
            ridges: 0.0,
            warp: 0.0,
        }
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
        if !(self.gain > 0.0 && self.gain <= 1.0) {
            return Err(Error::invalid("gain", "a number in (0, 1]", self.gain));
        }
        if !(self.contrast >= 0.0 && self.contrast <= Self::MAX_CONTRAST) {
            return Err(Error::invalid(
                "contrast",
                format!("a number in [0, {}]", Self::MAX_CONTRAST),
                self.contrast,
            ));
        }
        if !(0.0..=1.0).contains(&self.coupling) {
            return Err(Error::invalid("coupling", "a number in [0, 1]", self.coupling));
        }
        if !(0.0..=1.0).contains(&self.ridges) {
            return Err(Error::invalid("ridges", "a number in [0, 1]", self.ridges));
        }
        if !(0.0..=0.5).contains(&self.warp) {
            return Err(Error::invalid("warp", "a number in [0, 0.5] (cube units)", self.warp));
        }
        Ok(())
    }

    /// The largest contrast: the densest gas e^6 = 400 times denser than before is already
    /// beyond what any picture shows.
    pub const MAX_CONTRAST: f32 = 12.0;
}

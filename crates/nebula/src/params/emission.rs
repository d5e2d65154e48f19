//! The emission bake's parameters: the star, the elements' bands and colours, the method.

use glam::Vec3;

use super::check_coordinate;
use crate::error::{Error, Result};

/// The curved ramp of one element: strength 1 at the middle of (a, b), falling to 0 at its ends.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(from = "[f32; 2]", into = "[f32; 2]")
)]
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

/// A band as the pair `[a, b]`, as the command line writes it.
impl From<[f32; 2]> for Ramp {
    fn from([a, b]: [f32; 2]) -> Self {
        Ramp { a, b }
    }
}

impl From<Ramp> for [f32; 2] {
    fn from(r: Ramp) -> Self {
        [r.a, r.b]
    }
}

/// Colours given to the elements.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize), serde(rename_all = "lowercase"))]
pub enum Palette {
    /// False colours of the Hubble palette: sulfur red, hydrogen green, oxygen blue.
    #[default]
    Sho,
    /// Hydrogen alone, in its natural red.
    Hydrogen,
    /// The two-filter palette of amateur narrowband imaging: hydrogen (Hα) red, oxygen ([O III])
    /// green and blue, sulfur unseen.
    Hoo,
}

impl Palette {
    /// Every palette, in the order the help lists them.
    pub const ALL: [Palette; 3] = [Palette::Sho, Palette::Hydrogen, Palette::Hoo];

    /// Its name on the command line and in files.
    pub fn name(self) -> &'static str {
        match self {
            Palette::Sho => "sho",
            Palette::Hydrogen => "hydrogen",
            Palette::Hoo => "hoo",
        }
    }

    /// Linear RGB colour of hydrogen, oxygen and sulfur, in that order.
    pub fn colours(self) -> [Vec3; 3] {
        match self {
            Palette::Sho => [Vec3::Y, Vec3::Z, Vec3::X],
            Palette::Hydrogen => [Vec3::X, Vec3::ZERO, Vec3::ZERO],
            Palette::Hoo => [Vec3::X, Vec3::new(0.0, 1.0, 1.0), Vec3::ZERO],
        }
    }
}

/// Where the ionizing star goes.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum StarPlacement {
    /// Chosen from the gas: in a cavity near the centre (`bake::placement::auto_star`).
    Auto,
    /// At this point, in cube coordinates.
    At(Vec3),
}

/// How the optical depth toward the star is computed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize), serde(rename_all = "lowercase"))]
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
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(default, deny_unknown_fields)
)]
pub struct EmissionParams {
    /// The ionizing star in cube coordinates; it may lie outside the cube. Default (0, 0, 0).
    pub star: Vec3,
    /// Element colours. Default `sho`.
    pub palette: Palette,
    /// Oxygen's band. Default (-0.2, 0.4).
    #[cfg_attr(feature = "serde", serde(rename = "oxygen_ramp"))]
    pub oxygen: Ramp,
    /// Hydrogen's band. Default (0.15, 0.4).
    #[cfg_attr(feature = "serde", serde(rename = "hydrogen_ramp"))]
    pub hydrogen: Ramp,
    /// Sulfur's band. Default (0.16, 0.4).
    #[cfg_attr(feature = "serde", serde(rename = "sulfur_ramp"))]
    pub sulfur: Ramp,
    /// Default `sweep`.
    #[cfg_attr(feature = "serde", serde(rename = "bake"))]
    pub method: BakeMethod,
    /// Linear RGB colours of hydrogen, oxygen and sulfur, each channel in [0, 10], in place of
    /// the palette's. Default none.
    #[cfg_attr(feature = "serde", serde(skip_serializing_if = "Option::is_none"))]
    pub colours: Option<[[f32; 3]; 3]>,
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
            colours: None,
        }
    }
}

impl EmissionParams {
    /// The colours of hydrogen, oxygen and sulfur: the custom ones, or the palette's.
    pub fn element_colours(&self) -> [Vec3; 3] {
        self.colours.map_or(self.palette.colours(), |c| c.map(Vec3::from_array))
    }

    /// Checks every field; the error names the first one at fault.
    pub fn validate(&self) -> Result<()> {
        check_coordinate("star", self.star)?;
        if let Some(colours) = self.colours
            && !colours.iter().flatten().all(|c| (0.0..=10.0).contains(c))
        {
            return Err(Error::invalid(
                "colors",
                "three colours with channels in [0, 10]",
                format!("{colours:?}"),
            ));
        }
        self.oxygen.validate("oxygen-ramp")?;
        self.hydrogen.validate("hydrogen-ramp")?;
        self.sulfur.validate("sulfur-ramp")
    }
}

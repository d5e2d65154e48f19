//! The emission bake's parameters: the star, the elements' bands and colours, the method.

use glam::Vec3;

use super::check_coordinate;
use super::physical::{Model, PhysicalParams};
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
        self.strength_with(x, Self::THESIS_SHARPNESS)
    }

    /// The thesis's band shape: the parabola `1 - u^2`.
    pub const THESIS_SHARPNESS: f32 = 2.0;

    /// Emission strength at optical depth `x` for a band of sharpness `k`: `1 - |u|^k` with `u`
    /// as in [`Ramp::strength`], which it equals at k = 2. A larger k keeps the band near 1 over
    /// most of its width and drops it to 0 within its last stretch, so that where the depth
    /// climbs fast, in dense gas, the edge is a crisp front. `nebula-gpu`'s `shaders/bands.wgsl`
    /// (`band_strength`, which the GPU's bake and render-time fronts share) is its twin.
    #[inline]
    pub fn strength_with(self, x: f32, k: f32) -> f32 {
        if x > self.a && x < self.b {
            let u = (x - (self.a + (self.b - self.a) * 0.5)) * 2.0 / (self.b - self.a);
            let power = if k == Self::THESIS_SHARPNESS {
                u * u
            } else if k.fract() == 0.0 {
                whole_power(u.abs(), k as u32)
            } else {
                u.abs().powf(k)
            };
            1.0 - power
        } else {
            0.0
        }
    }

    /// The deepest band end taken: optical depths past it are black under any band, and within it
    /// the band's width, middle and 2/width, all derived in f32, stay finite.
    pub const MAX_DEPTH: f32 = 1e6;

    fn validate(self, name: &'static str) -> Result<()> {
        let width = self.b - self.a;
        let within = |v: f32| v.abs() <= Self::MAX_DEPTH;
        if !(within(self.a)
            && within(self.b)
            && self.a < self.b
            && width.is_finite()
            && (2.0 / width).is_finite())
        {
            return Err(Error::invalid(
                name,
                format!("two numbers a,b with a < b, each within ±{:e}", Self::MAX_DEPTH),
                format!("{},{}", self.a, self.b),
            ));
        }
        Ok(())
    }
}

/// `base^exponent` by repeated squaring, inline: a few multiplications where `powf` costs tens of
/// cycles, which counts where the casters evaluate bands at every sample (render-time fronts).
#[inline(always)]
fn whole_power(mut base: f32, mut exponent: u32) -> f32 {
    let mut power = 1.0f32;
    while exponent > 0 {
        if exponent & 1 == 1 {
            power *= base;
        }
        base *= base;
        exponent >>= 1;
    }
    power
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
    /// True colour: each element's lines through the CIE 1931 observer (`params::colour`).
    /// Baked as the Hubble palette's channels, turned into colour per pixel, then into gamut.
    Natural,
    /// The Hubble palette as processed images show it (`LineColours::hubble`): [S II] and Hα
    /// gold to red at the rims, [O III] teal inside, Hα's green cast removed. Baked as the
    /// Hubble palette's channels and balanced per pixel, as `Natural` is.
    Hubble,
}

impl Palette {
    /// Every palette, in the order the help lists them.
    pub const ALL: [Palette; 5] =
        [Palette::Sho, Palette::Hubble, Palette::Hydrogen, Palette::Hoo, Palette::Natural];

    /// Its name on the command line and in files.
    pub fn name(self) -> &'static str {
        match self {
            Palette::Sho => "sho",
            Palette::Hydrogen => "hydrogen",
            Palette::Hoo => "hoo",
            Palette::Natural => "natural",
            Palette::Hubble => "hubble",
        }
    }

    /// Linear RGB colour of hydrogen, oxygen and sulfur, in that order, as baked. The natural
    /// palette bakes the Hubble palette's channels (sulfur, hydrogen, oxygen in r, g, b), which
    /// [`EmissionParams::line_colours`] turns into true colour per pixel.
    pub fn colours(self) -> [Vec3; 3] {
        match self {
            Palette::Sho | Palette::Natural | Palette::Hubble => [Vec3::Y, Vec3::Z, Vec3::X],
            Palette::Hydrogen => [Vec3::X, Vec3::ZERO, Vec3::ZERO],
            Palette::Hoo => [Vec3::X, Vec3::new(0.0, 1.0, 1.0), Vec3::ZERO],
        }
    }

    /// The wavelength, in nm, of the light each baked channel (red, green, blue) holds, for the
    /// dust to redden it (`RenderParams::reddening`): [S II], Hα and [O III] where the channels
    /// are the Hubble palette's, Hα alone for hydrogen, Hα and [O III] for HOO.
    pub fn channel_nm(self) -> [f32; 3] {
        use super::extinction::LINE_NM;
        // As `EmissionParams::channel_nm` finds them from the colours: a dark channel says Hα.
        let [_, hydrogen, oxygen] = LINE_NM;
        match self {
            Palette::Sho | Palette::Natural | Palette::Hubble => LINE_NM,
            Palette::Hydrogen => [hydrogen; 3],
            Palette::Hoo => [hydrogen, oxygen, oxygen],
        }
    }
}

/// One ionizing star: where it is and how far its light reaches.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(try_from = "Vec<f32>", into = "[f32; 4]")
)]
pub struct Star {
    /// In cube coordinates; it may lie outside the cube.
    pub position: Vec3,
    /// Scales the optical depth the star's light reaches: a star of reach L lights gas as a star
    /// of reach 1 lights gas of 1/L its density. In [MIN_REACH, MAX_REACH]; 1 for a lone star.
    pub reach: f32,
}

impl Star {
    /// The most stars a bake takes: each costs one sweep (about a bake's time).
    pub const MAX_COUNT: usize = 8;
    /// The largest reach: beyond it one star outshines every other by far.
    pub const MAX_REACH: f32 = 100.0;
    /// The smallest reach: below it a star lights nothing a picture shows (and depths over it
    /// stay far from overflow).
    pub const MIN_REACH: f32 = 1e-3;

    /// A star of reach 1 at `position`.
    pub fn at(position: Vec3) -> Self {
        Star { position, reach: 1.0 }
    }

    fn validate(self) -> Result<()> {
        check_coordinate("star", self.position)?;
        if !(self.reach >= Self::MIN_REACH && self.reach <= Self::MAX_REACH) {
            return Err(Error::invalid(
                "star",
                format!("a reach L in [{}, {}] after x,y,z", Self::MIN_REACH, Self::MAX_REACH),
                self.reach,
            ));
        }
        Ok(())
    }
}

/// A star as `[x, y, z]` (reach 1) or `[x, y, z, reach]`, as scene files write it.
impl TryFrom<Vec<f32>> for Star {
    type Error = String;

    fn try_from(v: Vec<f32>) -> std::result::Result<Self, String> {
        match v[..] {
            [x, y, z] => Ok(Star::at(Vec3::new(x, y, z))),
            [x, y, z, reach] => Ok(Star { position: Vec3::new(x, y, z), reach }),
            _ => Err(format!("expected [x, y, z] or [x, y, z, reach], got {} numbers", v.len())),
        }
    }
}

impl From<Star> for [f32; 4] {
    fn from(s: Star) -> Self {
        [s.position.x, s.position.y, s.position.z, s.reach]
    }
}

/// `star = [x, y, z]` (one star) or `star = [[x, y, z], [x, y, z, reach], ...]`.
#[cfg(feature = "serde")]
fn one_or_more_stars<'de, D: serde::Deserializer<'de>>(d: D) -> std::result::Result<Vec<Star>, D::Error> {
    use serde::Deserialize;
    #[derive(Deserialize)]
    #[serde(untagged)]
    enum Written {
        One(Vec<f32>),
        More(Vec<Vec<f32>>),
    }
    let lists = match Written::deserialize(d)
        .map_err(|_| serde::de::Error::custom("expected [x, y, z], [x, y, z, reach] or a list of them"))?
    {
        Written::One(star) => vec![star],
        Written::More(stars) => stars,
    };
    lists.into_iter().map(|v| Star::try_from(v).map_err(serde::de::Error::custom)).collect()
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
    /// The ionizing stars, 1 to [`Star::MAX_COUNT`] of them. Each voxel glows by the star that
    /// reaches it best: its bands are read at the smallest of x_k / L_k, the optical depth toward
    /// star k over that star's reach. Default one star at (0, 0, 0). In files, `star` as on the
    /// command line: a list of `[x, y, z]` or `[x, y, z, reach]`, or one of them alone (as files
    /// written before there were several stars have it).
    #[cfg_attr(feature = "serde", serde(rename = "star", deserialize_with = "one_or_more_stars"))]
    pub stars: Vec<Star>,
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
    /// The bands' shape, in [2, 32] (`Ramp::strength_with`): 2 is the thesis's parabola, more
    /// is flatter inside and steeper at the edges. Default 2.
    pub sharpness: f32,
    /// How far the stars shape their gas (`bake::sculpt`), in [0, 1]: where the light wins, the
    /// gas becomes thin, smooth and free of dust; where dense gas holds it off, it stays. 0
    /// leaves the gas as generated, as in the thesis; the physical model ignores it. Default 0
    /// (left out of files).
    #[cfg_attr(feature = "serde", serde(skip_serializing_if = "is_zero"))]
    pub sculpt: f32,
    /// Dense neutral clumps left in the cavity (`bake::globules`), at most
    /// [`EmissionParams::MAX_GLOBULES`]: dark silhouettes with a bright rim on the star's side
    /// and a shadowed tail away from it. Seeded where the sculpted gas is ionized, so only with
    /// `sculpt` above 0. Default 0 (left out of files).
    #[cfg_attr(feature = "serde", serde(skip_serializing_if = "is_zero_count"))]
    pub globules: u32,
    /// Linear RGB colours of hydrogen, oxygen and sulfur, each channel in [0, 10], in place of
    /// the palette's. Default none.
    #[cfg_attr(feature = "serde", serde(skip_serializing_if = "Option::is_none"))]
    pub colours: Option<[[f32; 3]; 3]>,
    /// What turns the density into light. Default `thesis` (left out of files).
    #[cfg_attr(feature = "serde", serde(skip_serializing_if = "Model::is_thesis"))]
    pub model: Model,
    /// The physical model's inputs (`[emission.physical]`), read where `model` is `physical`;
    /// left out of files at their defaults.
    #[cfg_attr(feature = "serde", serde(skip_serializing_if = "PhysicalParams::is_default"))]
    pub physical: PhysicalParams,
}

impl Default for EmissionParams {
    fn default() -> Self {
        EmissionParams {
            stars: vec![Star::at(Vec3::ZERO)],
            palette: Palette::Sho,
            oxygen: Ramp::OXYGEN,
            hydrogen: Ramp::HYDROGEN,
            sulfur: Ramp::SULFUR,
            method: BakeMethod::Sweep,
            sharpness: Ramp::THESIS_SHARPNESS,
            sculpt: 0.0,
            globules: 0,
            colours: None,
            model: Model::Thesis,
            physical: PhysicalParams::default(),
        }
    }
}

impl EmissionParams {
    /// The sharpest bands: at 32 a band is within 2 % of 1 over 88 % of its width.
    pub const MAX_SHARPNESS: f32 = 32.0;
    /// The most globules a nebula may hold (`bake::globules`).
    pub const MAX_GLOBULES: u32 = 256;

    /// The parameters with one star of reach 1 at `position`.
    pub fn with_star(self, position: Vec3) -> Self {
        EmissionParams { stars: vec![Star::at(position)], ..self }
    }

    /// The wavelengths, in nm, the rendered channels hold: the palette's
    /// ([`Palette::channel_nm`]); with custom colours, in each channel the line of the element
    /// that colour gives the most of it (hydrogen where none does: the channel stays dark).
    pub fn channel_nm(&self) -> [f32; 3] {
        let Some(colours) = self.colours else { return self.palette.channel_nm() };
        use super::extinction::LINE_NM;
        // Hydrogen, oxygen and sulfur, in the colours' order.
        let lines = [LINE_NM[1], LINE_NM[2], LINE_NM[0]];
        std::array::from_fn(|c| {
            let (element, _) = colours.iter().enumerate().fold((0, 0.0f32), |best, (e, colour)| {
                if colour[c] > best.1 { (e, colour[c]) } else { best }
            });
            lines[element]
        })
    }

    /// How the rendered channels become colour where that happens per pixel (the natural and
    /// Hubble palettes): `None` where the bake has coloured them already.
    pub fn line_colours(&self) -> Option<super::colour::LineColours> {
        use super::colour::LineColours;
        match (self.palette, self.colours) {
            (Palette::Natural, None) => Some(LineColours::natural()),
            (Palette::Hubble, None) => Some(LineColours::hubble()),
            _ => None,
        }
    }

    /// The colours of hydrogen, oxygen and sulfur: the custom ones, or the palette's.
    pub fn element_colours(&self) -> [Vec3; 3] {
        self.colours.map_or(self.palette.colours(), |c| c.map(Vec3::from_array))
    }

    /// Checks every field; the error names the first one at fault.
    pub fn validate(&self) -> Result<()> {
        if self.stars.is_empty() || self.stars.len() > Star::MAX_COUNT {
            return Err(Error::invalid(
                "star",
                format!("1 to {} stars", Star::MAX_COUNT),
                format!("{} stars", self.stars.len()),
            ));
        }
        for star in &self.stars {
            star.validate()?;
        }
        if let Some(colours) = self.colours
            && !colours.iter().flatten().all(|c| (0.0..=10.0).contains(c))
        {
            return Err(Error::invalid(
                "colors",
                "three colours with channels in [0, 10]",
                format!("{colours:?}"),
            ));
        }
        if !(Ramp::THESIS_SHARPNESS..=Self::MAX_SHARPNESS).contains(&self.sharpness) {
            return Err(Error::invalid(
                "sharpness",
                format!("a number in [2, {}] (2: the thesis's parabola)", Self::MAX_SHARPNESS),
                self.sharpness,
            ));
        }
        if !(0.0..=1.0).contains(&self.sculpt) {
            return Err(Error::invalid("sculpt", "a number in [0, 1]", self.sculpt));
        }
        if self.globules > Self::MAX_GLOBULES {
            return Err(Error::invalid(
                "globules",
                format!("a count in 0..={}", Self::MAX_GLOBULES),
                self.globules,
            ));
        }
        self.oxygen.validate("oxygen-ramp")?;
        self.hydrogen.validate("hydrogen-ramp")?;
        self.sulfur.validate("sulfur-ramp")?;
        if self.model == Model::Physical {
            if self.method != BakeMethod::Sweep {
                return Err(Error::invalid(
                    "bake",
                    "sweep with --model physical (its transfer is the sweep's)",
                    self.method.name(),
                ));
            }
            self.physical.validate(self.stars.len())?;
        }
        Ok(())
    }
}

#[cfg(feature = "serde")]
fn is_zero_count(v: &u32) -> bool {
    *v == 0
}

#[cfg(feature = "serde")]
fn is_zero(v: &f32) -> bool {
    *v == 0.0
}

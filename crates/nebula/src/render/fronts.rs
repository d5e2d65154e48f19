//! Ionization fronts at render time: the elements' bands evaluated at every sample, from the
//! interpolated optical depth, instead of baked into the emission volume.
//!
//! A baked volume stores each voxel's light, and trilinear sampling blurs a front across the voxel
//! it falls in. Here the volume keeps the density and the smallest scaled depth `x` toward the
//! stars (`bake::scaled_depths`); the caster interpolates those, which vary smoothly, and applies
//! the bands, which do not. A front then lies where the interpolated depth crosses a band's edge:
//! an edge as thin as a sample, whatever the volume's resolution. Real ionization fronts are a
//! few photon mean free paths thick: 1/(n_H sigma) = 0.005 pc in neutral gas of n_H = 10 cm^-3,
//! with sigma = 6.3e-18 cm^2 at 13.6 eV (Osterbrock & Ferland 2006, section 2.3), far below a
//! voxel of a region parsecs wide.
//!
//! The render-time detail (`render::detail`) also moves the fronts. Where it multiplies the
//! opacity by m, the gas within a correlation length `l` of the sample holds (m - 1) times more
//! (or less) absorber, so the depth toward the star grows by about `l kappa (m - 1)`, with kappa
//! the sample's opacity per unit length (`bake::opacity::kappa`). Dense sheets of the detail then
//! push the front back and voids let it through: the rims take the detail's shape, at its scale.
//! The shift is bounded by [`MAX_SHIFT`], so depths beyond the bands need not be stored exactly.

use glam::Mat3;

pub use crate::bake::Bands;
use crate::bake::opacity::H;
use crate::grid::channel;

/// The detail's correlation length at fronts amount 1, in cube units (the side is 2): two texels
/// of the detail texture (`detail::TILES` x `detail::TEXELS` = 384 across the side), the width
/// of its sheets.
pub const FRONT_LENGTH: f32 = 2.0 * 2.0 / 384.0;

/// The share of the render-time detail that the fully ionized interior takes: ionized gas at
/// about 10^4 K is smooth, its pressure having evened it out (Spitzer 1978, ch. 12), and its
/// structure is sharp where it meets the neutral gas. The fronts and the neutral gas take all of
/// it.
pub const DETAIL_INTERIOR: f32 = 0.3;

/// The share of the detail that the fronts take beyond the interior's.
pub(crate) const DETAIL_EXTRA: f32 = 1.0 - DETAIL_INTERIOR;

/// The largest shift of the depth, either way: about a quarter of the default hydrogen band's width.
pub const MAX_SHIFT: f32 = 0.15;

/// Where a render volume's stored depths are capped: a little past [`depth_cap`], so that "at or
/// past the cap" is exact after quantisation. `bake.wgsl`'s `keep_depths` caps there too.
pub fn stored_depth_cap(bands: &Bands) -> f32 {
    depth_cap(bands) + 0.05
}

/// A depth past which no band glows, even shifted by [`MAX_SHIFT`]: depths are stored up to it,
/// and a sample whose corners all lie beyond it adds no light.
pub fn depth_cap(bands: &Bands) -> f32 {
    let last = bands.ramps.iter().fold(0.0f32, |m, r| m.max(r.b));
    last + MAX_SHIFT + 0.05
}

/// The bands prepared for evaluation at every sample: each element's ramp's ends, centre and
/// inverse half-width (so a sample costs no division), and the sharpness as a count of squarings
/// where it is a power of two (the default's 8 is three). Agrees with `Ramp::strength_with` to
/// rounding.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SampledBands {
    /// Per element (hydrogen, oxygen, sulfur): where each band starts and ends.
    pub(crate) start: [f32; 3],
    pub(crate) end: [f32; 3],
    pub(crate) centre: [f32; 3],
    pub(crate) inverse_half_width: [f32; 3],
    pub(crate) sharpness: f32,
    /// log2 of the sharpness where it is a whole power of two up to 32.
    pub(crate) squarings: Option<u32>,
    /// Columns: the colours of hydrogen, oxygen and sulfur.
    pub(crate) colours: Mat3,
    /// [`depth_cap`]: at or past it nothing glows, shifted or not.
    pub(crate) cap: f32,
    /// The partly ionized layer (`bake::sculpt::ionized_layer`): where the detail rises from
    /// its interior weight to full.
    pub(crate) layer: (f32, f32),
}

impl SampledBands {
    pub fn new(bands: &Bands) -> Self {
        let k = bands.sharpness;
        let whole = (1.0..=32.0).contains(&k) && k.fract() == 0.0 && (k as u32).is_power_of_two();
        let each = |f: fn(&crate::params::Ramp) -> f32| bands.ramps.each_ref().map(f);
        SampledBands {
            start: each(|r| r.a),
            end: each(|r| r.b),
            centre: each(|r| r.a + (r.b - r.a) * 0.5),
            inverse_half_width: each(|r| 2.0 / (r.b - r.a)),
            sharpness: k,
            squarings: whole.then(|| (k as u32).ilog2()),
            colours: Mat3::from_cols(bands.colours[0], bands.colours[1], bands.colours[2]),
            cap: depth_cap(bands),
            layer: crate::bake::sculpt::ionized_layer(bands),
        }
    }

    /// `u^k` for the bands' sharpness k, by squarings where k is a power of two.
    #[inline(always)]
    pub(crate) fn power(&self, u: f32) -> f32 {
        match self.squarings {
            Some(count) => (0..count).fold(u, |p, _| p * p),
            None => u.powf(self.sharpness),
        }
    }

    /// How much of the detail a sample at depth `x` takes: [`DETAIL_INTERIOR`] where the gas is
    /// fully ionized, all of it at the front and beyond (`bake::sculpt::ionized_share`).
    #[inline(always)]
    pub fn detail_weight(&self, x: f32) -> f32 {
        let ionized = crate::bake::sculpt::ionized_share_across(x, self.layer.0, self.layer.1);
        1.0 - DETAIL_EXTRA * ionized
    }

    /// The light of density `rho` at depth `x`: `bake::Bands::light` to rounding.
    #[inline(always)]
    pub fn light(&self, rho: [f32; 4], x: f32) -> [f32; 3] {
        self.light_with(|u| self.power(u), rho, x)
    }

    /// [`SampledBands::light`] with `power` as [`SampledBands::power`]: each element's band
    /// strength `1 - |u|^k` (0 outside the band) times its density, through the colours.
    #[inline(always)]
    fn light_with(&self, power: impl Fn(f32) -> f32, rho: [f32; 4], x: f32) -> [f32; 3] {
        let elements = [rho[channel::HYDROGEN], rho[channel::OXYGEN], rho[channel::SULFUR]];
        let lit: [f32; 3] = std::array::from_fn(|e| {
            let u = ((x - self.centre[e]) * self.inverse_half_width[e]).abs();
            let inside = x > self.start[e] && x < self.end[e];
            let strength = if inside { 1.0 - power(u) } else { 0.0 };
            strength * elements[e]
        });
        let c = &self.colours;
        // Summed as glam's `Mat3 * Vec3`: column by column, in order.
        std::array::from_fn(|k| c.x_axis[k] * lit[0] + c.y_axis[k] * lit[1] + c.z_axis[k] * lit[2])
    }

    /// One sample of [`shade`], the detail's factors given (1 and 1 without detail, which shift
    /// and scale nothing, exactly). Every value is worked out and the results chosen after, as
    /// vector lanes do it (`fast::x86::shade_lanes`).
    #[inline(always)]
    fn shade_one(
        &self,
        power: impl Fn(f32) -> f32,
        rho: [f32; 4],
        x: f32,
        (light_factor, opacity_factor): (f32, f32),
        length: f32,
    ) -> [f32; 4] {
        // Toward no modulation in the ionized interior; the mean of each factor stays 1.
        let w = self.detail_weight(x);
        let (light, opacity) = (1.0 + w * (light_factor - 1.0), 1.0 + w * (opacity_factor - 1.0));
        let [r, g, b] = self.light_with(power, rho, x + depth_shift(rho, opacity, length));
        // Behind the fronts nothing glows, shifted or not (the light is 0 there already), and
        // the gas takes all of the detail.
        let past = x >= self.cap;
        let light = if past { 0.0 } else { light };
        let opacity = if past { opacity_factor } else { opacity };
        [r * light, g * light, b * light, rho[channel::NEUTRAL] * opacity]
    }
}

/// The depth shift at a sample of density `rho` whose opacity the detail multiplies by
/// `opacity_factor`, for correlation length `length`.
#[inline(always)]
pub fn depth_shift(rho: [f32; 4], opacity_factor: f32, length: f32) -> f32 {
    (length * kappa_fast(rho) * (opacity_factor - 1.0)).clamp(-MAX_SHIFT, MAX_SHIFT)
}

/// `bake::opacity::kappa` with its divisions turned into multiplications (equal to rounding).
#[inline(always)]
pub(crate) fn kappa_fast(rho: [f32; 4]) -> f32 {
    let (per_element, per_neutral) = kappa_fast_constants();
    (rho[0] + rho[1] + rho[2]) * per_element + rho[3] * per_neutral
}

/// [`kappa_fast`]'s factors: per unit of the elements' density, and of the neutral density.
#[inline(always)]
pub(crate) const fn kappa_fast_constants() -> (f32, f32) {
    (1.0 / (1000.0 * H), 1.0 / (10.0 * H))
}

/// One sample's light and opacity: density `rho`, depth `x`, the detail's `(light, opacity)`
/// factors if any, and the correlation length. Without detail it is `bake::emit`, to rounding.
/// Every CPU caster calls this, or (the fast caster's vector levels) its lane-for-lane twin
/// `fast::x86::shade_lanes`, which gives the same bits; `render.wgsl`'s `front_sample` is its
/// GPU twin.
#[inline(always)]
pub fn shade(
    bands: &SampledBands,
    rho: [f32; 4],
    x: f32,
    detail: Option<(f32, f32)>,
    length: f32,
) -> [f32; 4] {
    bands.shade_one(|u| bands.power(u), rho, x, detail.unwrap_or((1.0, 1.0)), length)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::params::Preset;

    #[test]
    fn the_stored_depths_reach_past_the_sculpted_shell() {
        // Depths capped where a render volume stores them (as the GPU keeps them) sculpt the
        // same shell as depths that are not.
        let bands = Bands::of(&Preset::Default.emission_params());
        let end = bands.ramps[0].b + crate::bake::sculpt::SHELL_DEPTH;
        assert!(stored_depth_cap(&bands) >= end);
        assert_eq!(crate::bake::sculpt::shell_factor(stored_depth_cap(&bands), &bands), 1.0);
    }

    #[test]
    fn without_a_shift_the_light_is_the_bakes() {
        for preset in [Preset::Default, Preset::Thesis] {
            let params = preset.emission_params();
            let bands = SampledBands::new(&Bands::of(&params));
            let mut rng = crate::gas::noise::SplitMix64::new(3);
            let close = |a: [f32; 4], b: [f32; 4]| a.iter().zip(&b).all(|(p, q)| (p - q).abs() <= 1e-6);
            for _ in 0..20000 {
                let rho = [rng.next_f32(), rng.next_f32(), rng.next_f32(), rng.next_f32() * 0.1];
                let x = rng.next_f32() * 0.8 - 0.1;
                let baked = crate::bake::emit(rho, x, &params);
                let shaded = shade(&bands, rho, x, None, FRONT_LENGTH);
                assert!(close(shaded, baked), "{preset:?} at {x}: {shaded:?} vs {baked:?}");
                // Detail factors of 1 shift nothing.
                assert_eq!(shade(&bands, rho, x, Some((1.0, 1.0)), FRONT_LENGTH), shaded);
            }
        }
    }

    #[test]
    fn denser_detail_pushes_the_front_back() {
        let params = Preset::Default.emission_params();
        let bands = SampledBands::new(&Bands::of(&params));
        let rho = [0.5, 0.5, 0.5, 0.3];
        // Opacity per unit length of this gas, and the shift for twice the mean opacity.
        let shift = depth_shift(rho, 2.0, FRONT_LENGTH);
        let kappa = crate::bake::opacity::kappa(rho);
        assert!((shift - FRONT_LENGTH * kappa).abs() < 1e-6 && shift > 0.0);
        assert!(depth_shift(rho, 0.0, FRONT_LENGTH) < 0.0);
        assert_eq!(depth_shift(rho, 1e6, FRONT_LENGTH), MAX_SHIFT);
        assert_eq!(depth_shift(rho, 1.0, FRONT_LENGTH), 0.0);
        // Just inside hydrogen's outer edge, a dense sheet of the detail darkens the sample and a
        // void keeps it lit.
        let x = params.hydrogen.b - 0.5 * shift;
        let plain = shade(&bands, rho, x, Some((1.0, 1.0)), FRONT_LENGTH);
        let sheet = shade(&bands, rho, x, Some((1.0, 2.0)), FRONT_LENGTH);
        assert!(plain[1] > 0.1 && sheet[1] == 0.0, "{plain:?} {sheet:?}");
    }

    #[test]
    fn nothing_glows_past_the_depth_cap() {
        for preset in [Preset::Default, Preset::Thesis] {
            let plain = Bands::of(&preset.emission_params());
            let (x, bands) = (depth_cap(&plain), SampledBands::new(&plain));
            for opacity in [0.0, 0.5, 1.0, 50.0] {
                let [r, g, b, _] = shade(&bands, [1.0, 1.0, 1.0, 1.0], x, Some((1.0, opacity)), FRONT_LENGTH);
                assert_eq!([r, g, b], [0.0; 3], "{preset:?}, opacity factor {opacity}");
            }
        }
    }
}

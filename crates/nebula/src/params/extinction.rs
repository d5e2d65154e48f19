//! Interstellar extinction: how much more dust dims one wavelength than another.
//!
//! Cardelli, Clayton & Mathis 1989 (ApJ 345, 245, eqs. 3a and 3b), the optical and near-infrared
//! branch (1.1 to 3.3 inverse microns, 303 to 909 nm), for the mean Galactic R_V = A_V / E(B - V)
//! of 3.1. The neutral gas's opacity in the casters is taken at V (550 nm); light of wavelength
//! λ meets `A_λ / A_V` times that optical depth, so red light passes where blue is dimmed and
//! dust reddens what it dims.

/// The mean Galactic ratio of total to selective extinction (Cardelli et al. 1989).
pub const R_V: f32 = 3.1;

/// `A_λ / A_V` at `nm` nanometres for `r_v`, by Cardelli, Clayton & Mathis's polynomial in
/// y = 1/λ[μm] - 1.82; wavelengths outside 303 to 909 nm are clamped to that range.
pub fn ccm89(nm: f32, r_v: f32) -> f32 {
    let x = (1000.0 / f64::from(nm)).clamp(1.1, 3.3);
    let y = x - 1.82;
    let a = [1.0, 0.17699, -0.50447, -0.02427, 0.72085, 0.01979, -0.77530, 0.32999];
    let b = [0.0, 1.41338, 2.28305, 1.07233, -5.38434, -0.62251, 5.30260, -2.09002];
    let poly = |c: [f64; 8]| c.iter().rev().fold(0.0, |sum, &k| sum * y + k);
    (poly(a) + poly(b) / f64::from(r_v)) as f32
}

/// Where the casters' three channels sit for reddening, in nm: the lines the palettes that
/// colour per pixel bake there ([S II] 671.6 in red, Hα 656.3 in green, [O III] 500.7 in blue,
/// `params::colour`). Light drawn in display colour (the sky, the stars) uses [`DISPLAY_NM`].
pub const LINE_NM: [f32; 3] = [671.64, 656.28, 500.68];

/// The effective wavelengths of the sRGB primaries, in nm (the dominant wavelengths of the red,
/// green and blue primaries of IEC 61966-2-1: 611, 549 and 464 nm).
pub const DISPLAY_NM: [f32; 3] = [611.0, 549.0, 464.0];

/// `A_λ / A_V` for each of three channels at `nm`, at [`R_V`].
pub fn channel_extinction(nm: [f32; 3]) -> [f32; 3] {
    nm.map(|l| ccm89(l, R_V))
}

/// Light that crossed gas of transmittance `t` at V, per channel: `t^(A_λ / A_V)`.
#[inline]
pub fn reddened(t: f32, extinction: [f32; 3]) -> [f32; 3] {
    let t = t.clamp(0.0, 1.0);
    if t <= 0.0 {
        return [0.0; 3];
    }
    let depth = -t.ln();
    extinction.map(|k| (-depth * k).exp())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_lines_are_dimmed_by_the_published_ratios() {
        // A_λ / A_V from Cardelli et al. 1989 at R_V = 3.1, as the look issue quotes them.
        for (nm, expected) in [(671.64, 0.794), (656.28, 0.818), (500.68, 1.12), (486.13, 1.164)] {
            let found = ccm89(nm, R_V);
            assert!((found - expected).abs() < 0.004, "{nm} nm: {found}, expected {expected}");
        }
        // V itself is 1 by definition (to the fit's accuracy), and B - V is 1 / R_V.
        assert!((ccm89(549.0, R_V) - 1.0).abs() < 0.01);
        assert!((ccm89(440.0, R_V) - ccm89(549.0, R_V) - 1.0 / R_V).abs() < 0.02);
    }

    #[test]
    fn dust_reddens_what_it_dims() {
        let [r, g, b] = reddened(0.25, channel_extinction(DISPLAY_NM));
        assert!(r > g && g > b, "{r} {g} {b}");
        assert!((g - 0.25).abs() < 0.01);
        assert_eq!(reddened(1.0, channel_extinction(DISPLAY_NM)), [1.0; 3]);
        assert_eq!(reddened(0.0, channel_extinction(DISPLAY_NM)), [0.0; 3]);
    }
}

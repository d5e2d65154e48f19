//! True colour: the emission lines' colours through the CIE 1931 observer, in linear sRGB.
//!
//! The lines and their ratios:
//! - hydrogen: Hα 656.28 nm and Hβ 486.13 nm at Hα/2.86, the case-B Balmer decrement at 10^4 K
//!   (Osterbrock & Ferland 2006, *Astrophysics of Gaseous Nebulae*, table 4.2);
//! - oxygen: [O III] 500.68 nm and 495.89 nm at 1/2.98 of it (Storey & Zeippen 2000, MNRAS 312,
//!   813);
//! - sulfur: [S II] 671.64 and 673.08 nm, equal, their ratio near 500 electrons per cm³
//!   (Osterbrock & Ferland 2006, fig. 5.8).
//!
//! A line's tristimulus values are the CIE 1931 2° colour-matching functions at its wavelength
//! (the CIE's 5 nm table, interpolated linearly), and XYZ goes to linear sRGB by the matrix of
//! IEC 61966-2-1. Every line lies outside the sRGB gamut (pure spectral colours do), so the
//! colours have negative channels; the final pixel is brought into gamut ([`gamut_map`]), not
//! each line, so that mixtures keep the hue they really have.

use glam::{Mat3, Vec3};

/// CIE 1931 2° colour-matching functions (x̄, ȳ, z̄), every 5 nm, where the lines fall.
const CMF_BLUE: (f32, [[f32; 3]; 7]) = (
    480.0,
    [
        [0.09564, 0.13902, 0.81295],
        [0.05795, 0.16930, 0.61620],
        [0.03201, 0.20802, 0.46518],
        [0.01470, 0.25860, 0.35330],
        [0.00490, 0.32300, 0.27200],
        [0.00240, 0.40730, 0.21230],
        [0.00930, 0.50300, 0.15820],
    ],
);
const CMF_RED: (f32, [[f32; 3]; 8]) = (
    645.0,
    [
        [0.35510, 0.13400, 0.0],
        [0.28350, 0.10700, 0.0],
        [0.21490, 0.08160, 0.0],
        [0.16490, 0.06100, 0.0],
        [0.12120, 0.04458, 0.0],
        [0.08740, 0.03200, 0.0],
        [0.06360, 0.02320, 0.0],
        [0.04677, 0.01700, 0.0],
    ],
);

/// The colour-matching functions at `nm` in [480, 510] or [645, 680].
pub fn cie_1931(nm: f32) -> Vec3 {
    fn lerp<const K: usize>((start, table): (f32, [[f32; 3]; K]), nm: f32) -> Option<Vec3> {
        let at = (nm - start) / 5.0;
        if !(0.0..=(K - 1) as f32).contains(&at) {
            return None;
        }
        let i = (at as usize).min(K - 2);
        let t = at - i as f32;
        Some(Vec3::from_array(table[i]).lerp(Vec3::from_array(table[i + 1]), t))
    }
    lerp(CMF_BLUE, nm).or_else(|| lerp(CMF_RED, nm)).unwrap_or(Vec3::ZERO)
}

/// XYZ (D65) to linear sRGB, IEC 61966-2-1, row by row, in double precision (for colours worked
/// in f64, as `render::stars::blackbody_rgb` does).
pub const XYZ_TO_SRGB_ROWS: [[f64; 3]; 3] =
    [[3.2406, -1.5372, -0.4986], [-0.9689, 1.8758, 0.0415], [0.0557, -0.2040, 1.0570]];

/// XYZ (D65) to linear sRGB, IEC 61966-2-1: [`XYZ_TO_SRGB_ROWS`] in single precision (each entry
/// rounds to the same f32 as its decimal does).
pub const XYZ_TO_SRGB: Mat3 = {
    let [r, g, b] = XYZ_TO_SRGB_ROWS;
    Mat3::from_cols(
        Vec3::new(r[0] as f32, g[0] as f32, b[0] as f32),
        Vec3::new(r[1] as f32, g[1] as f32, b[1] as f32),
        Vec3::new(r[2] as f32, g[2] as f32, b[2] as f32),
    )
};

/// One element's lines: (wavelength in nm, relative photon energy flux).
pub const HYDROGEN_LINES: [(f32, f32); 2] = [(656.28, 1.0), (486.13, 1.0 / 2.86)];
/// [O III]'s lines.
pub const OXYGEN_LINES: [(f32, f32); 2] = [(500.68, 1.0), (495.89, 1.0 / 2.98)];
/// [S II]'s lines.
pub const SULFUR_LINES: [(f32, f32); 2] = [(671.64, 1.0), (673.08, 1.0)];

/// The linear sRGB colour of a set of lines, scaled so that its brightest channel is 1 (the
/// elements' strengths come from the bake; the colour only says which hue).
pub fn line_colour(lines: &[(f32, f32)]) -> Vec3 {
    let rgb = line_light(lines);
    rgb / rgb.max_element()
}

/// The linear sRGB light of a set of lines, each of the energy flux its weight says: the eye
/// sees 500 nm about four times as bright as 656 nm for the same energy.
pub fn line_light(lines: &[(f32, f32)]) -> Vec3 {
    let xyz: Vec3 = lines.iter().map(|&(nm, weight)| cie_1931(nm) * weight).sum();
    XYZ_TO_SRGB * xyz
}

/// [O III] λ5007 over Hα, in energy flux: [O III] λ5007/Hβ runs from about 0.5 in low-excitation
/// H II regions to 6 in high-excitation ones (Osterbrock & Ferland 2006, ch. 5, on the observed
/// spectra of H II regions; near 4 in Orion's inner region, Baldwin et al. 1991, ApJ 374, 580),
/// and Hβ is Hα/2.86 (case B). 1 over 2.86: a region of low to middling excitation, as the
/// large Galactic regions photographed in true colour are.
pub const OXYGEN_TO_HALPHA: f32 = 1.0 / 2.86;
/// [S II] λλ6716, 6731 over Hα: 0.05 to 0.2 in the ionized interior of H II regions, rising at
/// the fronts, where sulfur is singly ionized and hydrogen only partly (Osterbrock & Ferland
/// 2006, ch. 5). The bake's bands already put [S II] at the fronts; this is its level.
pub const SULFUR_TO_HALPHA: f32 = 0.15;

/// Linear light of the baked channels (sulfur, hydrogen and oxygen in r, g and b, the Hubble
/// palette's order) in true colour: each channel times its element's [`line_colour`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LineColours {
    /// Columns: the colours of sulfur, hydrogen and oxygen.
    pub matrix: Mat3,
}

impl LineColours {
    /// The natural palette's: each element's lines at their energy flux relative to Hα's in
    /// a typical H II region ([`OXYGEN_TO_HALPHA`], [`SULFUR_TO_HALPHA`]), in one common scale
    /// (hydrogen's brightest channel 1). The bake's channels hold each element's share of its
    /// own lines, so these ratios are what makes Hα's red-pink dominate, with teal only where
    /// [O III] is strong, as in true-colour photographs of Orion or the Lagoon.
    pub fn natural() -> Self {
        let hydrogen = line_light(&HYDROGEN_LINES);
        let scale = 1.0 / hydrogen.max_element();
        LineColours {
            matrix: Mat3::from_cols(
                line_light(&SULFUR_LINES) * (SULFUR_TO_HALPHA * scale),
                hydrogen * scale,
                line_light(&OXYGEN_LINES) * (OXYGEN_TO_HALPHA * scale),
            ),
        }
    }

    /// The Hubble palette as processed: each line's channel mixed over red, green and blue
    /// rather than given one primary. Processed Hubble-palette images (the Pillars of Creation,
    /// Hester & Scowen 1995 and the 2015 reprocessing; amateur SHO work) balance the channels
    /// so that Hα, by far the strongest line, does not paint the picture green: hydrogen comes
    /// out pale gold, sulfur, where it joins hydrogen at the fronts, deepens it to orange and
    /// red, and oxygen is teal, so that the ionized interior, where hydrogen and oxygen mix,
    /// is nearly neutral in hue. Preset values, chosen against the real images'
    /// statistics (`../shared/tools/photo_stats.py`).
    pub fn hubble() -> Self {
        LineColours {
            matrix: Mat3::from_cols(
                Vec3::new(1.0, 0.22, 0.05),
                Vec3::new(0.80, 0.56, 0.16),
                Vec3::new(0.02, 0.52, 0.86),
            ),
        }
    }

    /// One pixel's baked channels to linear sRGB, brought into gamut.
    #[inline]
    pub fn apply(&self, rgb: [f32; 3]) -> [f32; 3] {
        gamut_map(self.matrix * Vec3::from_array(rgb)).to_array()
    }
}

/// Brings a linear sRGB colour with negative channels into gamut by mixing in white at its own
/// luminance (Rec. 709 weights) until the lowest channel is 0: luminance and hue angle are kept,
/// saturation goes. A colour of luminance <= 0 is black. `shaders/tonemap.wgsl`'s `gamut_map` is
/// its twin.
#[inline]
pub fn gamut_map(rgb: Vec3) -> Vec3 {
    let low = rgb.min_element();
    if low >= 0.0 {
        return rgb;
    }
    let y = rgb.dot(Vec3::new(0.2126, 0.7152, 0.0722));
    if y <= 0.0 {
        return Vec3::ZERO;
    }
    let t = y / (y - low);
    (Vec3::splat(y) + (rgb - Vec3::splat(y)) * t).max(Vec3::ZERO)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Wyman, Sloan & Shirley (2013), "Simple analytic approximations to the CIE XYZ colour
    /// matching functions", JCGT 2(2): the multi-lobe fit, independent of the table above.
    fn wyman(nm: f32) -> Vec3 {
        let g = |mu: f32, s1: f32, s2: f32| {
            let s = if nm < mu { s1 } else { s2 };
            (-0.5 * ((nm - mu) / s).powi(2)).exp()
        };
        Vec3::new(
            1.056 * g(599.8, 37.9, 31.0) + 0.362 * g(442.0, 16.0, 26.7) - 0.065 * g(501.1, 20.4, 26.2),
            0.821 * g(568.8, 46.9, 40.5) + 0.286 * g(530.9, 16.3, 31.1),
            1.217 * g(437.0, 11.8, 36.0) + 0.681 * g(459.0, 26.0, 13.8),
        )
    }

    fn chromaticity(xyz: Vec3) -> (f32, f32) {
        let sum = xyz.x + xyz.y + xyz.z;
        (xyz.x / sum, xyz.y / sum)
    }

    #[test]
    fn line_colours_match_the_cie_observer_computed_independently() {
        for lines in [HYDROGEN_LINES, OXYGEN_LINES, SULFUR_LINES] {
            let table: Vec3 = lines.iter().map(|&(nm, w)| cie_1931(nm) * w).sum();
            let fit: Vec3 = lines.iter().map(|&(nm, w)| wyman(nm) * w).sum();
            let (a, b) = (chromaticity(table), chromaticity(fit));
            // The fit is good to about 2 % of the functions' peaks (ȳ peaks at 1), so the
            // chromaticities agree where the functions are large; in the far red, where they are
            // small, only the tristimulus values are compared.
            assert!((table - fit).abs().max_element() < 0.02, "{lines:?}: XYZ {table} vs {fit}");
            if table.y > 0.1 {
                assert!((a.0 - b.0).abs() < 0.01 && (a.1 - b.1).abs() < 0.01, "{lines:?}: {a:?} vs {b:?}");
            }
        }
        // At the table's own wavelengths the interpolation returns the table.
        assert_eq!(cie_1931(500.0), Vec3::new(0.00490, 0.32300, 0.27200));
        assert_eq!(cie_1931(655.0), Vec3::new(0.21490, 0.08160, 0.0));
    }

    #[test]
    fn the_lines_have_the_hues_of_real_nebulae() {
        let [h, o, s] =
            [line_colour(&HYDROGEN_LINES), line_colour(&OXYGEN_LINES), line_colour(&SULFUR_LINES)];
        // Hα red, turned pink by Hβ's blue (the colour of H II regions in true-colour photographs);
        // [O III] teal-green; [S II] a deeper red than Hα.
        assert!(h.x == 1.0 && h.z > h.y && h.z < 0.8, "hydrogen {h}");
        assert!(o.y == 1.0 && o.z > 0.2 && o.x < 0.0, "oxygen {o}: out of gamut in red");
        assert!(s.x == 1.0 && s.y < h.y, "sulfur {s}");
        // White goes to white: the matrix rows sum to the D65 white point's sRGB (1, 1, 1).
        let white = XYZ_TO_SRGB * Vec3::new(0.95047, 1.0, 1.08883);
        assert!((white - Vec3::ONE).abs().max_element() < 2e-3, "{white}");
    }

    #[test]
    fn gamut_mapping_keeps_luminance_and_clears_negatives() {
        let weights = Vec3::new(0.2126, 0.7152, 0.0722);
        for rgb in [Vec3::new(-0.3, 1.0, 0.4), Vec3::new(1.0, -0.05, -0.02), Vec3::new(0.2, 0.3, -0.5)] {
            let mapped = gamut_map(rgb);
            assert!(mapped.min_element() >= 0.0, "{rgb} -> {mapped}");
            assert!((mapped.dot(weights) - rgb.dot(weights)).abs() < 1e-5, "{rgb} -> {mapped}");
            // Closest to 0 is the channel that was lowest.
            assert!(mapped.min_element() < 1e-6);
        }
        let inside = Vec3::new(0.1, 0.5, 0.2);
        assert_eq!(gamut_map(inside), inside);
        assert_eq!(gamut_map(Vec3::new(-1.0, 0.1, 0.0)), Vec3::ZERO);
    }
}

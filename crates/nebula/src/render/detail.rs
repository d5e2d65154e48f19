//! Detail at render time: structure finer than the stored volume can hold, evaluated per sample.
//!
//! The thesis proposes computing values each frame instead of storing them; Schneider's Nubis
//! clouds (SIGGRAPH 2015, "The real-time volumetric cloudscapes of Horizon Zero Dawn") do it with a
//! small tiling noise texture that modulates the stored density at every sample. Here a periodic
//! 64^3 texture of ridged gradient noise tiles [`TILES`] times across the cube: its texels are
//! 1/384 of the cube's side (a 256^3 volume's voxels are 1/256), and the structure it adds is not
//! stored anywhere: memory stays that of the volume.
//!
//! A sample's detail value d (zero mean, unit variance over the texture) multiplies its light by
//! `exp(a d) / E[exp(a d)]` and its opacity by `exp(2 a d) / E[exp(2 a d)]`: log-normal
//! modulation, as turbulent density is close to log-normal (Vazquez-Semadeni 1994, ApJ 423, 681),
//! that keeps the mean light and opacity of each region. The ridged noise is a foam of sheets
//! (filaments in projection) cut by narrow creases and voids, its long tail of low values;
//! opacity takes twice the contrast, so dense sheets shadow crisply what lies behind them.
//!
//! Every caster uses this one texture and these factors: the reference and fast casters sample
//! it with [`DetailField::sample`]; `nebula-gpu`'s `render.wgsl` (`detail_at`) is its GPU twin.

use std::sync::OnceLock;

use crate::error::Result;
use crate::gas::noise::ImprovedNoise;
use crate::params::RenderParams;

/// Texels per side of the detail texture (a power of two: wrapping is a mask).
pub const TEXELS: usize = 64;
/// How many times the texture tiles across the cube's side.
pub const TILES: f32 = 6.0;
/// The texture's noise octaves: lattice periods 4, 8, 16 and 32 over the 64 texels.
const OCTAVES: [usize; 4] = [4, 8, 16, 32];
/// Amplitude of each octave relative to the one before: 0.85, a 3D power spectrum near k^-3.5
/// (power per octave 0.85^2 = 2^-0.47 against 2^-3 for the volume element), so that the finest
/// octave still carries weight after the line of sight averages it.
const OCTAVE_GAIN: f32 = 0.85;
/// Four tiles, in texels: [`DetailField::sample`] floors by truncation above minus this.
pub(crate) const WRAP_FLOOR: f32 = 4.0 * TEXELS as f32;
/// The seed of the texture's noise; fixed, so the texture is the same in every run and caster.
const SEED: u64 = 0x6e65_6275_6c61_0001;

/// The periodic detail texture: [`TEXELS`]^3 values, x fastest, zero mean and unit variance.
#[derive(Debug)]
pub struct DetailField {
    texels: Vec<f32>,
    /// The texels in 16 bits: texel i's code in the low half of `pairs[i]`, the code of its
    /// neighbour along x (wrapping) in the high half, so that one 32-bit read fetches both of a
    /// sample's x corners. Each texel is `decode(code)` exactly ([`DetailField::decode`]).
    pairs: Vec<u32>,
    /// The codes' scale: value = lowest + code * step.
    lowest: f32,
    step: f32,
    /// The texels' values in [`LEVELS`] bins of equal width: each bin's mean value and its share
    /// of the texels, so that E[exp(a d)] costs a thousand `exp`s rather than a quarter million
    /// (the viewer asks for it every frame).
    levels: Vec<(f64, f64)>,
}

/// Bins of the texels' histogram. Within a bin of width w, exp(a d) differs from its value at the
/// bin's mean only to second order: a relative error under (a w)^2 / 8, 1e-4 at a = 6.
const LEVELS: usize = 1024;

impl DetailField {
    /// The texture, built once per process.
    pub fn shared() -> &'static DetailField {
        static FIELD: OnceLock<DetailField> = OnceLock::new();
        FIELD.get_or_init(DetailField::build)
    }

    fn build() -> Self {
        let noise = ImprovedNoise::from_seed(SEED);
        let n = TEXELS;
        let mut raw: Vec<f32> = (0..n * n * n)
            .map(|i| {
                let (x, y, z) = (i % n, (i / n) % n, i / (n * n));
                let mut sum = 0.0f32;
                let mut amplitude = 1.0f32;
                for (o, &period) in OCTAVES.iter().enumerate() {
                    // Texel centres, in lattice cells of this octave; each octave shifted by a
                    // different fraction so the lattices do not line up.
                    let scale = period as f32 / n as f32;
                    let shift = 0.37 * (o + 1) as f32;
                    let at = |c: usize| (c as f32 + 0.5) * scale + shift;
                    sum += amplitude * noise.sample_periodic(at(x), at(y), at(z), period);
                    amplitude *= OCTAVE_GAIN;
                }
                sum
            })
            .collect();
        // Ridges: 1 - |v| / v_max is 1 on the field's zero set, a foam of sheets; squaring deepens
        // the creases between them, where |v| peaks.
        let peak = raw.iter().fold(0.0f32, |m, v| m.max(v.abs()));
        for v in &mut raw {
            let r = 1.0 - v.abs() / peak;
            *v = r * r;
        }
        let (mean, deviation) = moments(&raw);
        for v in &mut raw {
            *v = (*v - mean) / deviation;
        }
        // Stored in 16 bits (steps of about 1e-4 of a unit deviation: exp(a d) moves by 7e-4 a
        // step at a = 6), and every caster reads the decoded values.
        let (lowest, highest) = raw.iter().fold((f32::MAX, f32::MIN), |(lo, hi), &v| (lo.min(v), hi.max(v)));
        let step = (highest - lowest) / f32::from(u16::MAX);
        let codes: Vec<u16> = raw
            .iter()
            .map(|&v| ((v - lowest) / step).round().clamp(0.0, f32::from(u16::MAX)) as u16)
            .collect();
        let texels: Vec<f32> = codes.iter().map(|&q| Self::decode(lowest, step, q)).collect();
        let pairs = (0..codes.len())
            .map(|i| {
                let next = (i & !(n - 1)) | ((i + 1) & (n - 1));
                u32::from(codes[i]) | (u32::from(codes[next]) << 16)
            })
            .collect();
        let levels = histogram(&texels);
        DetailField { texels, pairs, lowest, step, levels }
    }

    /// A texel's value from its 16-bit code: the one formula every caster decodes with.
    #[inline(always)]
    pub fn decode(lowest: f32, step: f32, code: u16) -> f32 {
        lowest + f32::from(code) * step
    }

    /// The texels' 16-bit codes, in pairs along x ([`DetailField::decode`] gives their values),
    /// and the codes' lowest value and step.
    pub fn pairs(&self) -> (&[u32], f32, f32) {
        (&self.pairs, self.lowest, self.step)
    }

    /// The texels, x fastest (uploaded as they are by the GPU renderer).
    pub fn texels(&self) -> &[f32] {
        &self.texels
    }

    /// The detail value at `q`, in texels (texel centres at i + 1/2), trilinear and wrapping:
    /// blended along z, then y, then x.
    #[inline]
    pub fn sample(&self, q: [f32; 3]) -> f32 {
        let mask = TEXELS - 1;
        let mut corner = [0usize; 3];
        let mut fraction = [0.0f32; 3];
        for a in 0..3 {
            // Shifted by whole tiles so that truncation is the floor for every q >= -WRAP_FLOOR
            // (casters only ask for q >= 0); below that the value is wrong but in range.
            let g = (q[a] - 0.5 + WRAP_FLOOR).max(0.0);
            let floor = g as usize;
            fraction[a] = g - floor as f32;
            corner[a] = floor & mask;
        }
        let [x0, y0, z0] = corner;
        let (x1, y1, z1) = ((x0 + 1) & mask, (y0 + 1) & mask, (z0 + 1) & mask);
        let t = &self.texels;
        let at = |x: usize, y: usize, z: usize| t[x + TEXELS * (y + TEXELS * z)];
        let [fx, fy, fz] = fraction;
        let lerp = |a: f32, b: f32, f: f32| a + f * (b - a);
        let r00 = lerp(at(x0, y0, z0), at(x0, y0, z1), fz);
        let r10 = lerp(at(x1, y0, z0), at(x1, y0, z1), fz);
        let r01 = lerp(at(x0, y1, z0), at(x0, y1, z1), fz);
        let r11 = lerp(at(x1, y1, z0), at(x1, y1, z1), fz);
        lerp(lerp(r00, r01, fy), lerp(r10, r11, fy), fx)
    }
}

/// e^x to within 3e-7 relative, for x in [-87, 88] (clamped there), by arithmetic alone: the
/// same operations whether a caster runs it on one sample or on a batch of them in vector lanes,
/// so the vector caster gives the scalar caster's bits (libm's `expf` is a call, which keeps a
/// loop over lanes from vectorising). x = n ln 2 + r with |r| <= ln 2 / 2 (Cody and Waite 1980,
/// "Software Manual for the Elementary Functions": ln 2 split in two so that n ln 2 is exact);
/// e^r by its Taylor series to degree 6, whose remainder is under r^7 / 7! = 1.2e-7; 2^n put into
/// the exponent's bits.
#[inline(always)]
pub fn exp_in_lanes(x: f32) -> f32 {
    let x = x.clamp(EXP_LOWEST, EXP_HIGHEST);
    let n = (x * std::f32::consts::LOG2_E + 0.5).floor();
    let r = (x - n * LN2_HI) - n * LN2_LO;
    let p = EXP_SERIES[1..].iter().fold(EXP_SERIES[0], |p, &c| c + r * p);
    // n is in [-126, 127] after the clamp: a normal power of two.
    p * f32::from_bits(((n as i32 + 127) as u32) << 23)
}

/// [`exp_in_lanes`]'s clamp.
pub(crate) const EXP_LOWEST: f32 = -87.0;
pub(crate) const EXP_HIGHEST: f32 = 88.0;
/// ln 2's leading bits (exact times any n up to 2^8) and the rest.
pub(crate) const LN2_HI: f32 = f32::from_bits(0x3f31_8000); // 0.693359375
pub(crate) const LN2_LO: f32 = -2.121_944_4e-4;
/// e^r's Taylor coefficients from degree 6 down, for Horner's rule.
pub(crate) const EXP_SERIES: [f32; 7] = [1.0 / 720.0, 1.0 / 120.0, 1.0 / 24.0, 1.0 / 6.0, 0.5, 1.0, 1.0];

fn histogram(values: &[f32]) -> Vec<(f64, f64)> {
    let (lo, hi) = values.iter().fold((f32::MAX, f32::MIN), |(lo, hi), &v| (lo.min(v), hi.max(v)));
    let width = f64::from(hi - lo).max(f64::MIN_POSITIVE) / LEVELS as f64;
    let mut bins = vec![(0.0f64, 0usize); LEVELS];
    for &v in values {
        let k = ((f64::from(v - lo) / width) as usize).min(LEVELS - 1);
        bins[k] = (bins[k].0 + f64::from(v), bins[k].1 + 1);
    }
    let total = values.len() as f64;
    bins.into_iter()
        .filter(|b| b.1 > 0)
        .map(|(sum, count)| (sum / count as f64, count as f64 / total))
        .collect()
}

impl DetailField {
    /// E[exp(a d)] over the texels, from their histogram.
    fn mean_exp(&self, a: f32) -> f32 {
        self.levels.iter().map(|&(value, share)| share * (f64::from(a) * value).exp()).sum::<f64>() as f32
    }
}

fn moments(values: &[f32]) -> (f32, f32) {
    let count = values.len() as f64;
    let mean = values.iter().map(|&v| f64::from(v)).sum::<f64>() / count;
    let variance = values.iter().map(|&v| (f64::from(v) - mean).powi(2)).sum::<f64>() / count;
    (mean as f32, variance.sqrt() as f32)
}

/// The per-sample modulation for one detail amount: what a caster needs, set up once per render.
#[derive(Debug, Clone, Copy)]
pub struct Modulation {
    /// The detail amount a.
    pub amount: f32,
    /// 1 / E[exp(a d)] over the texture: keeps the mean light.
    pub light_norm: f32,
    /// 1 / E[exp(2 a d)]: keeps the mean opacity.
    pub opacity_norm: f32,
    /// Texels per unit of cube coordinates.
    pub texels_per_unit: f32,
}

impl Modulation {
    /// The modulation of amount `amount`; `None` for 0 (off).
    pub fn new(amount: f32) -> Result<Option<Self>> {
        RenderParams::check_detail(amount)?;
        if amount == 0.0 {
            return Ok(None);
        }
        let field = DetailField::shared();
        Ok(Some(Modulation {
            amount,
            light_norm: 1.0 / field.mean_exp(amount),
            opacity_norm: 1.0 / field.mean_exp(2.0 * amount),
            texels_per_unit: TILES * TEXELS as f32 / 2.0,
        }))
    }

    /// The light and opacity factors at a point in cube coordinates ([-1, 1]^3).
    #[inline]
    pub fn factors_at(&self, p: [f32; 3]) -> (f32, f32) {
        self.factors(p.map(|c| (c + 1.0) * self.texels_per_unit))
    }

    /// The light and opacity factors at `q`, in texels.
    #[inline]
    pub fn factors(&self, q: [f32; 3]) -> (f32, f32) {
        self.factors_of(DetailField::shared().sample(q))
    }

    /// The light and opacity factors of the detail value `d` (a [`DetailField::sample`]).
    #[inline]
    pub fn factors_of(&self, d: f32) -> (f32, f32) {
        let u = exp_in_lanes(self.amount * d);
        (u * self.light_norm, u * u * self.opacity_norm)
    }

    /// Texels per voxel of a volume of side `size`, whose voxel centres sit at grid coordinates
    /// 0..size: q = (g + 1/2) times this.
    pub fn texels_per_voxel(&self, size: usize) -> f32 {
        self.texels_per_unit * 2.0 / size as f32
    }
}

/// The neutral density (the gas's units) up to which the detail modulates in full: above the
/// sculpted cloud's densest walls (the generated gas peaks near 4.3, and a shell is compressed
/// `bake::sculpt::SHELL_COMPRESSION` = 3 times), so that the cloud keeps all of it.
pub const DENSE_START: f32 = 16.0;
/// The neutral density past which the detail does not modulate at all: a globule's core
/// (`bake::globules::NEUTRAL_PEAK`, 240 to 400). A clump that dense is one cold, self-gravitating
/// body with a smooth surface (Reipurth 1983, A&A 117, 183); the detail's fluctuations, sized for
/// the turbulent diffuse gas, would tear its silhouette into pixel lace and light specks inside
/// it, since a factor of a few moves such gas across every front at once.
pub const DENSE_END: f32 = 64.0;

/// The detail's `(light, opacity)` factors at a sample whose neutral density is `neutral`:
/// unchanged up to [`DENSE_START`] (the same bits), eased to 1 at [`DENSE_END`] and past it.
/// Every caster applies it where it applies the factors; `fast::x86::shade_lanes` does the same
/// lane for lane, and `render.wgsl`'s `damped_detail` is its GPU twin.
#[inline(always)]
pub fn damped_in_dense_gas((light, opacity): (f32, f32), neutral: f32) -> (f32, f32) {
    let share = ((DENSE_END - neutral) * (1.0 / (DENSE_END - DENSE_START))).clamp(0.0, 1.0);
    let eased = (1.0 + share * (light - 1.0), 1.0 + share * (opacity - 1.0));
    if neutral <= DENSE_START { (light, opacity) } else { eased }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn dense_gas_eases_the_detail_away() {
        let factors = (2.5, 0.2);
        // The diffuse gas, the cloud's walls included, keeps the factors bit for bit.
        for n in [0.0, 4.3, 14.0, DENSE_START] {
            assert_eq!(damped_in_dense_gas(factors, n), factors, "n = {n}");
        }
        // A globule's core takes none of it.
        for n in [DENSE_END, 240.0, 400.0] {
            assert_eq!(damped_in_dense_gas(factors, n), (1.0, 1.0), "n = {n}");
        }
        // Halfway, half of each factor's departure from 1; and it never overshoots between.
        let (l, o) = damped_in_dense_gas(factors, 0.5 * (DENSE_START + DENSE_END));
        assert!((l - 1.75).abs() < 1e-6 && (o - 0.6).abs() < 1e-6, "{l} {o}");
        let mut last = factors;
        for k in 1..=96 {
            let n = DENSE_START + k as f32 * (DENSE_END - DENSE_START) / 96.0;
            let now = damped_in_dense_gas(factors, n);
            assert!(now.0 <= last.0 && now.1 >= last.1 && now.0 >= 1.0 && now.1 <= 1.0, "n = {n}");
            last = now;
        }
        // No detail stays no detail.
        assert_eq!(damped_in_dense_gas((1.0, 1.0), 30.0), (1.0, 1.0));
    }

    #[test]
    fn exp_in_lanes_is_exp_to_a_few_ulps() {
        let mut worst = 0.0f64;
        for i in -87_000..=88_000 {
            // Within the clamp (88 000 * 1e-3 is 88.00001 in f32).
            let x = (i as f32 * 1e-3).clamp(EXP_LOWEST, EXP_HIGHEST);
            let exact = f64::from(x).exp();
            worst = worst.max(((f64::from(exp_in_lanes(x)) - exact) / exact).abs());
        }
        assert!(worst < 3e-7, "worst relative error {worst}");
        assert_eq!(exp_in_lanes(0.0), 1.0);
        // Clamped, not infinite or zero, far out.
        assert!(exp_in_lanes(1e6).is_finite() && exp_in_lanes(-1e6) > 0.0);
    }

    #[test]
    fn the_pairs_hold_each_texel_and_its_neighbour_along_x() {
        let field = DetailField::shared();
        let (pairs, lowest, step) = field.pairs();
        let texels = field.texels();
        assert_eq!(pairs.len(), texels.len());
        for (i, &pair) in pairs.iter().enumerate() {
            let (x, row) = (i % TEXELS, i - i % TEXELS);
            let next = row + (x + 1) % TEXELS;
            assert_eq!(DetailField::decode(lowest, step, pair as u16), texels[i]);
            assert_eq!(DetailField::decode(lowest, step, (pair >> 16) as u16), texels[next]);
        }
    }

    #[test]
    fn the_texture_has_zero_mean_unit_variance_and_ridges() {
        let texels = DetailField::shared().texels();
        assert_eq!(texels.len(), TEXELS.pow(3));
        let (mean, deviation) = moments(texels);
        assert!(mean.abs() < 1e-4 && (deviation - 1.0).abs() < 1e-4, "{mean} {deviation}");
        // Ridged: most texels lie on the sheets, a little above the mean; the creases are a long
        // tail of low values. Plain gradient noise would be symmetric.
        let (lo, hi) = texels.iter().fold((f32::MAX, f32::MIN), |(lo, hi), &v| (lo.min(v), hi.max(v)));
        assert!(-lo > 1.5 * hi, "range [{lo}, {hi}]");
        let above = texels.iter().filter(|&&v| v > 0.0).count();
        assert!(above > texels.len() / 2, "{above} of {} above the mean", texels.len());
    }

    #[test]
    fn sampling_hits_texel_centres_wraps_and_interpolates() {
        let field = DetailField::shared();
        let t = field.texels();
        let n = TEXELS as f32;
        for (x, y, z) in [(0usize, 0usize, 0usize), (5, 63, 17), (63, 63, 63)] {
            let centre = [x as f32 + 0.5, y as f32 + 0.5, z as f32 + 0.5];
            let want = t[x + TEXELS * (y + TEXELS * z)];
            assert_eq!(field.sample(centre), want);
            // One tile over, in any direction, is the same place.
            assert!((field.sample([centre[0] + n, centre[1] - n, centre[2] + 2.0 * n]) - want).abs() < 1e-5);
        }
        // Halfway between two texels along x: their mean.
        let mid = field.sample([1.0, 0.5, 0.5]);
        assert!((mid - 0.5 * (t[0] + t[1])).abs() < 1e-6);
        // Across the seam: between the last texel and the first.
        let seam = field.sample([64.0, 0.5, 0.5]);
        assert!((seam - 0.5 * (t[63] + t[0])).abs() < 1e-6);
    }

    #[test]
    fn modulation_keeps_the_mean_and_doubles_the_opacity_contrast() {
        assert!(Modulation::new(0.0).unwrap().is_none());
        let m = Modulation::new(0.7).unwrap().unwrap();
        // Over one whole tile of texel centres the factors average to 1.
        let unit = 1.0 / m.texels_per_unit;
        let (mut light, mut opacity) = (0.0f64, 0.0f64);
        let n = TEXELS;
        for i in 0..n * n * n {
            let c = [i % n, (i / n) % n, i / (n * n)].map(|k| (k as f32 + 0.5) * unit - 1.0);
            let (l, o) = m.factors_at(c);
            assert!((o - l * l * m.opacity_norm / (m.light_norm * m.light_norm)).abs() < 1e-3 * o);
            light += f64::from(l);
            opacity += f64::from(o);
        }
        let count = (n * n * n) as f64;
        assert!((light / count - 1.0).abs() < 1e-3, "{}", light / count);
        assert!((opacity / count - 1.0).abs() < 1e-3, "{}", opacity / count);
    }

    #[test]
    fn the_histogram_gives_the_mean_of_the_exponential() {
        let field = DetailField::shared();
        for a in [0.3f32, 1.6, 6.0] {
            let exact = field.texels.iter().map(|&d| f64::from((a * d).exp())).sum::<f64>()
                / field.texels.len() as f64;
            let binned = f64::from(field.mean_exp(a));
            assert!((binned / exact - 1.0).abs() < 2e-4, "a = {a}: {binned} vs {exact}");
        }
    }

    #[test]
    fn amounts_out_of_range_are_refused() {
        for bad in [-0.1, RenderParams::MAX_DETAIL + 0.01, f32::NAN, f32::INFINITY] {
            assert!(Modulation::new(bad).is_err(), "{bad}");
        }
    }
}

//! Perlin's improved gradient noise (SIGGRAPH 2002) and its sum over octaves.
//!
//! The permutation is derived from a 64-bit seed rather than fixed, so that every seed gives a
//! different field. (Adding the seed to the coordinates, as the thesis does, repeats every 256
//! lattice cells: seeds 0 and 256 would give the same gas.)

/// SplitMix64: a small, well-mixed generator used only to derive permutations and offsets from seeds.
#[derive(Debug, Clone)]
pub struct SplitMix64(u64);

impl SplitMix64 {
    /// A generator whose stream is fixed by `seed`.
    pub fn new(seed: u64) -> Self {
        SplitMix64(seed)
    }

    /// The generator of `seed` after `draws` draws: its state moves by a fixed increment a
    /// draw, so any part of a stream can be made on its own (and in parallel) with the same
    /// numbers.
    pub fn after(seed: u64, draws: u64) -> Self {
        SplitMix64(seed.wrapping_add(draws.wrapping_mul(Self::INCREMENT)))
    }

    /// The state's increment a draw: 2^64 over the golden ratio (Steele, Lea and Flood 2014).
    const INCREMENT: u64 = 0x9e37_79b9_7f4a_7c15;

    /// The next 64 random bits.
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(Self::INCREMENT);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    }

    /// A uniform number in [0, 1) with 24 bits of precision.
    pub fn next_f32(&mut self) -> f32 {
        (self.next_u64() >> 40) as f32 * (1.0 / (1u64 << 24) as f32)
    }

    /// A uniform integer in [0, bound), free of modulo bias; 0 when `bound` is 0.
    pub fn below(&mut self, bound: u32) -> u32 {
        if bound == 0 {
            return 0;
        }
        // Lemire's multiply-shift; the rejection keeps it exactly uniform.
        let threshold = bound.wrapping_neg() % bound;
        loop {
            let product = (self.next_u64() >> 32) * u64::from(bound);
            if (product as u32) >= threshold {
                return (product >> 32) as u32;
            }
        }
    }
}

/// One improved-noise field: a permutation of 0..=255, doubled so that lookups never wrap.
#[derive(Clone)]
pub struct ImprovedNoise {
    perm: [u8; 512],
}

impl std::fmt::Debug for ImprovedNoise {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ImprovedNoise").field("perm", &&self.perm[..8]).finish_non_exhaustive()
    }
}

impl ImprovedNoise {
    /// A field whose permutation is a Fisher–Yates shuffle driven by `seed`.
    pub fn from_seed(seed: u64) -> Self {
        let mut rng = SplitMix64::new(seed);
        let mut table: [u8; 256] = std::array::from_fn(|i| i as u8);
        for i in (1..256).rev() {
            let j = rng.below(i as u32 + 1) as usize;
            table.swap(i, j);
        }
        let mut perm = [0u8; 512];
        perm[..256].copy_from_slice(&table);
        perm[256..].copy_from_slice(&table);
        ImprovedNoise { perm }
    }

    /// The permutation table (the first 256 entries; the rest repeat them).
    pub fn permutation(&self) -> &[u8] {
        &self.perm[..256]
    }

    /// The permutation repeated twice, so that `perm[a + b]` needs no wrap for a, b <= 255.
    pub fn permutation_doubled(&self) -> &[u8; 512] {
        &self.perm
    }

    /// Noise at a point. Zero at every integer lattice point; continuous with continuous first and
    /// second derivatives; roughly within [-1, 1].
    pub fn sample(&self, x: f32, y: f32, z: f32) -> f32 {
        let (xf, yf, zf) = (x.floor(), y.floor(), z.floor());
        // Wrapping to 0..=255 keeps the lookups in range for any finite input.
        let xi = (xf as i64 & 255) as usize;
        let yi = (yf as i64 & 255) as usize;
        let zi = (zf as i64 & 255) as usize;
        let (x, y, z) = (x - xf, y - yf, z - zf);
        let (u, v, w) = (fade(x), fade(y), fade(z));

        let p = &self.perm;
        let a = p[xi] as usize + yi;
        let aa = p[a] as usize + zi;
        let ab = p[a + 1] as usize + zi;
        let b = p[xi + 1] as usize + yi;
        let ba = p[b] as usize + zi;
        let bb = p[b + 1] as usize + zi;

        lerp(
            w,
            lerp(
                v,
                lerp(u, grad(p[aa], x, y, z), grad(p[ba], x - 1.0, y, z)),
                lerp(u, grad(p[ab], x, y - 1.0, z), grad(p[bb], x - 1.0, y - 1.0, z)),
            ),
            lerp(
                v,
                lerp(u, grad(p[aa + 1], x, y, z - 1.0), grad(p[ba + 1], x - 1.0, y, z - 1.0)),
                lerp(u, grad(p[ab + 1], x, y - 1.0, z - 1.0), grad(p[bb + 1], x - 1.0, y - 1.0, z - 1.0)),
            ),
        )
    }
}

impl ImprovedNoise {
    /// Noise that repeats every `period` lattice cells along each axis (a power of two up to
    /// 256): the lattice corners are wrapped before hashing, so the field tiles seamlessly.
    pub fn sample_periodic(&self, x: f32, y: f32, z: f32, period: usize) -> f32 {
        debug_assert!(period.is_power_of_two() && period <= 256);
        let mask = period as i64 - 1;
        let (xf, yf, zf) = (x.floor(), y.floor(), z.floor());
        let corner = |f: f32| ((f as i64 & mask) as usize, ((f as i64 + 1) & mask) as usize);
        let ((x0, x1), (y0, y1), (z0, z1)) = (corner(xf), corner(yf), corner(zf));
        let (x, y, z) = (x - xf, y - yf, z - zf);
        let (u, v, w) = (fade(x), fade(y), fade(z));
        let p = &self.perm;
        let hash = |i: usize, j: usize, k: usize| p[p[p[i] as usize + j] as usize + k];
        lerp(
            w,
            lerp(
                v,
                lerp(u, grad(hash(x0, y0, z0), x, y, z), grad(hash(x1, y0, z0), x - 1.0, y, z)),
                lerp(u, grad(hash(x0, y1, z0), x, y - 1.0, z), grad(hash(x1, y1, z0), x - 1.0, y - 1.0, z)),
            ),
            lerp(
                v,
                lerp(u, grad(hash(x0, y0, z1), x, y, z - 1.0), grad(hash(x1, y0, z1), x - 1.0, y, z - 1.0)),
                lerp(
                    u,
                    grad(hash(x0, y1, z1), x, y - 1.0, z - 1.0),
                    grad(hash(x1, y1, z1), x - 1.0, y - 1.0, z - 1.0),
                ),
            ),
        )
    }
}

/// The quintic 6t^5 - 15t^4 + 10t^3 of the 2002 paper: zero first and second derivative at 0 and 1.
#[inline]
fn fade(t: f32) -> f32 {
    t * t * t * (t * (t * 6.0 - 15.0) + 10.0)
}

#[inline]
fn lerp(t: f32, a: f32, b: f32) -> f32 {
    a + t * (b - a)
}

/// Dot product with one of the 12 cube-edge gradients (16 cases, four repeated), as in the paper.
#[inline]
pub(crate) fn grad(hash: u8, x: f32, y: f32, z: f32) -> f32 {
    let h = hash & 15;
    let u = if h < 8 { x } else { y };
    let v = if h < 4 {
        y
    } else if h == 12 || h == 14 {
        x
    } else {
        z
    };
    (if h & 1 == 0 { u } else { -u }) + (if h & 2 == 0 { v } else { -v })
}

/// A sum of noise octaves: octave k has frequency `2^k` times the base and amplitude `gain^k`
/// (the thesis's gain is 1/2).
/// Each octave is shifted by its own random offset so that the octaves' lattices do not line up
/// (aligned lattices would make the sum zero on every base lattice point).
#[derive(Debug, Clone)]
pub struct Fbm {
    noise: ImprovedNoise,
    offsets: Vec<[f32; 3]>,
    gain: f32,
    ridges: Ridges,
}

/// The shape each octave's noise value v takes before it is added: `v (1 - r) + r (1 - 2|v|)`.
/// At r = 1 the octave is ridged: 1 on the noise's zero set, a network of thin sheets (filaments
/// where they meet), falling to -1 away from it (Musgrave's ridged multifractal, in Ebert et al.,
/// *Texturing and Modeling*, 3rd ed., 2003, ch. 16, without the weighting between octaves).
/// At 0 it is v itself. The grid kernels and `shaders/generate.wgsl`'s `ridged` compute it in
/// this order.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Ridges {
    keep: f32,
    r: f32,
}

impl Ridges {
    /// The shape for a ridge weight `r` in [0, 1].
    pub fn new(r: f32) -> Self {
        Ridges { keep: 1.0 - r, r }
    }

    /// The weight r.
    pub fn weight(self) -> f32 {
        self.r
    }

    /// `v`, shaped.
    #[inline]
    pub fn apply(self, v: f32) -> f32 {
        if self.r == 0.0 { v } else { v * self.keep + (1.0 - v.abs() * 2.0) * self.r }
    }
}

impl Fbm {
    /// `octaves` octaves of a field whose permutation and offsets derive from `seed`.
    pub fn new(seed: u64, octaves: usize) -> Self {
        let noise = ImprovedNoise::from_seed(seed);
        let mut rng = SplitMix64::new(seed ^ 0x6a09_e667_f3bc_c908);
        let offsets = (0..octaves).map(|_| std::array::from_fn(|_| rng.next_f32() * 256.0)).collect();
        Fbm { noise, offsets, gain: 0.5, ridges: Ridges::new(0.0) }
    }

    /// A field from a noise and one offset per octave.
    pub fn from_parts(noise: ImprovedNoise, offsets: Vec<[f32; 3]>) -> Self {
        Fbm { noise, offsets, gain: 0.5, ridges: Ridges::new(0.0) }
    }

    /// The same field with another octave gain.
    pub fn with_gain(self, gain: f32) -> Self {
        Fbm { gain, ..self }
    }

    /// The same field with its octaves shaped by `ridges`.
    pub fn with_ridges(self, ridges: Ridges) -> Self {
        Fbm { ridges, ..self }
    }

    /// How each octave is shaped.
    pub fn ridges(&self) -> Ridges {
        self.ridges
    }

    /// Each octave's amplitude relative to the one before.
    pub fn gain(&self) -> f32 {
        self.gain
    }

    /// The underlying noise field.
    pub fn noise(&self) -> &ImprovedNoise {
        &self.noise
    }

    /// Each octave's offset, in that octave's lattice units.
    pub fn offsets(&self) -> &[[f32; 3]] {
        &self.offsets
    }

    /// The number of octaves summed.
    pub fn octaves(&self) -> usize {
        self.offsets.len()
    }

    /// The octave sum at `p`, where `p` is in units of the base wavelength.
    pub fn sample(&self, p: [f32; 3]) -> f32 {
        let mut sum = 0.0;
        let mut frequency = 1.0;
        let mut amplitude = 1.0;
        for offset in &self.offsets {
            sum += amplitude
                * self.ridges.apply(self.noise.sample(
                    p[0] * frequency + offset[0],
                    p[1] * frequency + offset[1],
                    p[2] * frequency + offset[2],
                ));
            frequency *= 2.0;
            amplitude *= self.gain;
        }
        sum
    }
}

/// How many octaves a grid of `size` voxels holds at `base_frequency` cycles across the cube:
/// octaves are added while the wavelength is at least two voxels.
pub fn octave_count(size: usize, base_frequency: f32) -> usize {
    if !(base_frequency > 0.0) {
        return 0;
    }
    let mut count = 0;
    let mut wavelength = size as f64 / f64::from(base_frequency);
    while wavelength >= 2.0 {
        count += 1;
        wavelength /= 2.0;
    }
    count
}

#[cfg(test)]
mod tests {
    use super::*;

    fn points(count: usize, seed: u64, scale: f32) -> impl Iterator<Item = [f32; 3]> {
        let mut rng = SplitMix64::new(seed);
        (0..count).map(move |_| std::array::from_fn(|_| (rng.next_f32() - 0.5) * scale))
    }

    #[test]
    fn values_stay_in_range_and_use_it() {
        let noise = ImprovedNoise::from_seed(7);
        let (mut lo, mut hi) = (f32::MAX, f32::MIN);
        for [x, y, z] in points(200_000, 1, 64.0) {
            let v = noise.sample(x, y, z);
            lo = lo.min(v);
            hi = hi.max(v);
        }
        // Improved noise stays within about [-1, 1]; a broken gradient or fade leaves that range
        // or collapses it.
        assert!(lo >= -1.05 && hi <= 1.05, "range [{lo}, {hi}]");
        assert!(lo < -0.6 && hi > 0.6, "range [{lo}, {hi}] is too narrow");
    }

    #[test]
    fn periodic_noise_tiles_and_is_the_plain_noise_at_period_256() {
        let noise = ImprovedNoise::from_seed(11);
        for [x, y, z] in points(2000, 3, 40.0) {
            // Offsets of whole periods along each axis leave the value as it was.
            let v = noise.sample_periodic(x, y, z, 8);
            for (dx, dy, dz) in [(8.0, 0.0, 0.0), (0.0, -16.0, 0.0), (0.0, 0.0, 24.0)] {
                let w = noise.sample_periodic(x + dx, y + dy, z + dz, 8);
                assert!((v - w).abs() < 1e-4, "({x}, {y}, {z}): {v} vs {w}");
            }
            assert_eq!(noise.sample_periodic(x, y, z, 256), noise.sample(x, y, z));
        }
        // A shorter period is a different field, not a copy.
        assert_ne!(noise.sample_periodic(3.3, 1.7, 2.2, 4), noise.sample(3.3, 1.7, 2.2));
    }

    #[test]
    fn ridges_fold_the_noise_about_zero() {
        let (plain, full, half) = (Ridges::new(0.0), Ridges::new(1.0), Ridges::new(0.5));
        for v in [-0.9f32, -0.3, 0.0, 0.2, 0.75] {
            assert_eq!(plain.apply(v), v);
            assert_eq!(full.apply(v), 1.0 - 2.0 * v.abs());
            assert!((half.apply(v) - (0.5 * v + 0.5 * (1.0 - 2.0 * v.abs()))).abs() < 1e-6);
        }
        // One fully ridged octave peaks (at 1) exactly where the noise is zero: on its lattice.
        let fbm = Fbm::from_parts(ImprovedNoise::from_seed(3), vec![[0.0; 3]]).with_ridges(full);
        assert_eq!(fbm.sample([2.0, 5.0, 7.0]), 1.0);
        assert!(fbm.sample([2.3, 5.6, 7.2]) < 1.0);
    }

    #[test]
    fn zero_at_lattice_points() {
        let noise = ImprovedNoise::from_seed(42);
        for x in -5..5 {
            for y in -5..5 {
                for z in -5..5 {
                    assert_eq!(noise.sample(x as f32, y as f32, z as f32), 0.0);
                }
            }
        }
        // ...but not in between.
        assert!(noise.sample(0.5, 0.3, 0.7).abs() > 1e-4);
    }

    #[test]
    fn continuous_across_cell_boundaries() {
        let noise = ImprovedNoise::from_seed(3);
        // The gradient is bounded (|dn/dx| < 4), so tiny steps make tiny changes, also where a
        // step crosses a lattice plane and different gradients take over.
        let eps = 1e-3;
        for [x, y, z] in points(20_000, 9, 16.0) {
            let v = noise.sample(x, y, z);
            for d in [[eps, 0.0, 0.0], [0.0, eps, 0.0], [0.0, 0.0, eps]] {
                let w = noise.sample(x + d[0], y + d[1], z + d[2]);
                assert!((v - w).abs() < 4.0 * eps, "jump {v} -> {w} at ({x}, {y}, {z})");
            }
        }
        for k in -3..3 {
            let plane = k as f32;
            let below = noise.sample(plane - 1e-4, 0.37, 0.61);
            let above = noise.sample(plane + 1e-4, 0.37, 0.61);
            assert!((below - above).abs() < 1e-3);
        }
    }

    #[test]
    fn a_seed_gives_the_same_noise_in_every_build() {
        // Recorded values: a change to the permutation shuffle, the hash or the gradients breaks
        // every saved scene, and must show here. (Comparing two fresh instances could not fail.)
        let noise = ImprovedNoise::from_seed(123);
        assert_eq!(&noise.permutation()[..8], &[123, 37, 223, 117, 67, 74, 158, 128]);
        let samples = [[0.3f32, 1.7, -2.2], [10.5, 0.25, 3.75], [-7.1, -0.9, 100.3]]
            .map(|[x, y, z]| noise.sample(x, y, z));
        assert_eq!(samples.map(f32::to_bits), [0xbed1_3c88, 0x3e4c_5f20, 0x3e47_dfbd], "{samples:?}");
        assert_eq!(Fbm::new(123, 5).sample([0.3, 1.7, -2.2]).to_bits(), 0x3e99_e40b);
        assert_ne!(ImprovedNoise::from_seed(124).permutation(), noise.permutation());
    }

    #[test]
    fn permutation_is_a_permutation() {
        let noise = ImprovedNoise::from_seed(99);
        let mut seen = [false; 256];
        for &v in noise.permutation() {
            assert!(!seen[v as usize]);
            seen[v as usize] = true;
        }
    }

    #[test]
    fn seeds_0_and_256_differ() {
        let a = Fbm::new(0, 4);
        let b = Fbm::new(256, 4);
        assert_ne!(a.noise.permutation(), b.noise.permutation());
        let differing = points(1000, 11, 8.0).filter(|&p| (a.sample(p) - b.sample(p)).abs() > 1e-3);
        assert!(differing.count() > 900);
    }

    #[test]
    fn octaves_stop_below_two_voxels() {
        // 256 voxels at 4 cycles: wavelengths 64, 32, 16, 8, 4, 2 voxels.
        assert_eq!(octave_count(256, 4.0), 6);
        assert_eq!(octave_count(256, 2.0), 7);
        assert_eq!(octave_count(8, 4.0), 1);
        assert_eq!(octave_count(8, 5.0), 0);
    }

    #[test]
    fn octave_sum_has_zero_mean_and_unit_scale() {
        let fbm = Fbm::new(5, 6);
        let values: Vec<f32> = points(50_000, 2, 20.0).map(|p| fbm.sample(p)).collect();
        let mean = values.iter().sum::<f32>() / values.len() as f32;
        let max = values.iter().fold(0.0f32, |m, v| m.max(v.abs()));
        assert!(mean.abs() < 0.05, "mean {mean}");
        assert!(max < 2.0 && max > 0.5, "max {max}");
    }
}

//! Globules: dense neutral clumps left inside the cavity the stars have carved.
//!
//! H II regions hold small, dense clouds that the ionizing light has not yet burnt away: Bok
//! globules and cometary globules, 0.05 to 0.5 pc across, seen as dark silhouettes against the
//! bright cavity behind them (the Rosette's and the Lagoon's; Herbig 1974, Lick Obs. Bull. 658;
//! Reipurth 1983, A&A 117, 183). Each is dense enough to shield its own gas and the gas behind
//! it: the light eats only its star-facing skin (a thin bright rim) and its shadow keeps the
//! gas behind it neutral, a tail pointing away from the stars (Bertoldi 1989, ApJ 346, 735;
//! Gritschneder et al. 2010, ApJ 723, 971).
//!
//! So: with the depths toward the stars taken through the gas as generated, [`seed`] places
//! clumps where the gas is ionized but not right beside a star, and the depths are then taken
//! again through them ([`super::sculpt::shape`]): the shadows, the tails and the rims come from
//! the same bake as every other front.

use glam::Vec3;

use super::Bands;
use super::sculpt::ionized_share;
use crate::gas::noise::{ImprovedNoise, SplitMix64};
use crate::grid::{Density, channel, voxel_centre};

/// The smallest and largest globule radius, in cube units (the side is 2): at 256^3, 1 to 2.6
/// voxels; for a region 10 pc across, 0.04 to 0.1 pc, so 0.08 to 0.2 pc across, the small end
/// of Reipurth's (1983) and the Rosette's (Herbig 1974). Larger ones, once their detail was
/// damped to a smooth surface (`render::detail::DENSE_START`), put so much of the picture's
/// power into a few black discs that the luminance spectrum's slope fell below the real range
/// (-2.85 to -2.94 over 8 seeds at 0.035 and 0.025, against at least -2.83).
pub const RADIUS: (f32, f32) = (0.008, 0.02);
/// The least globule radius in voxels: a smaller one cannot be drawn by a grid that coarse (at
/// 32^3 most would be a fifth of a voxel, one dense voxel seen as a point), so it is drawn as
/// small as the grid allows, in the same place, and thinner so that it keeps its mass. No change
/// from 256^3 up.
pub const LEAST_RADIUS_VOXELS: f32 = 1.0;
/// A globule's tail, away from its star, in radii: from the least to the most. Cometary globules
/// are a round head toward the star and a tail tapering away from it (Reipurth 1983), the gas
/// that the head shadows.
pub const TAIL: (f32, f32) = (1.5, 5.0);
/// How far a globule's surface strays from its ellipsoid, as a share of the radius: real ones
/// are lumpy, not spheres.
pub const LUMPINESS: f32 = 0.25;
/// The neutral density at a globule's centre, in the gas's units (the generated gas's neutral
/// channel peaks near 14): several optical depths at V across a globule in the casters, so that
/// it shows as a silhouette even with the cavity's light in front of it.
pub const NEUTRAL_PEAK: f32 = 400.0;
/// The elements' density in a globule's skin, which the light ionizes: the dense flow
/// photoevaporating off its surface (Bertoldi 1989), a bright rim on the star's side. Added
/// after the gas is sculpted, so that the sculpting does not thin it.
pub const SKIN_PEAK: f32 = 2.5;
/// The skin's outer radius over the core's: it wraps the neutral core.
pub const SKIN_RADIUS: f32 = 1.2;
/// How far behind a globule its shadow reaches, in radii past its tail: the diffuse field of the
/// region's own recombinations, which comes from every side, fills a clump's shadow in within a
/// few clump radii (Cantó et al. 1998, ApJ 502, 695).
pub const SHADOW: f32 = 6.0;
/// The least and the most of a globule's density over the peaks'.
pub const DENSITY_SPREAD: (f32, f32) = (0.6, 1.0);
/// How close to a star a globule may lie, in cube units: the cluster's own wind and light have
/// cleared the gas nearest it.
pub const CLEARING: f32 = 0.15;
/// A globule lies where the scaled depth toward its star is at least this share of where the
/// ionized gas ends: out toward the cavity's walls, where the real ones are.
const DEEPEST_SHARE: f32 = 0.5;
/// Tries per globule wanted before giving up (a cavity may be too small to hold them all).
const TRIES: usize = 200;

/// One globule: where, how large, and which way its star lies.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Globule {
    pub centre: Vec3,
    pub radius: f32,
    /// The unit vector from the nearest star to the centre.
    pub axis: Vec3,
    /// The tail's length in radii, in [`TAIL`].
    pub tail: f32,
    /// Where in the lumps' noise this globule lies.
    pub lumps: Vec3,
    /// Its density over the peaks', in [`DENSITY_SPREAD`]: some globules are silhouettes, some
    /// only brown veils. Less where a coarse grid draws it wider than it is
    /// ([`LEAST_RADIUS_VOXELS`]).
    pub density: f32,
}

impl Globule {
    /// The farthest any part of it lies from its centre, lumps included.
    pub fn reach(&self) -> f32 {
        self.radius * self.tail.max(1.0) * (1.0 + 2.2 * LUMPINESS)
    }

    /// The distance from the centre to `p` in units of the radius, squared, and the tail's width
    /// there (1 in the head): a sphere toward the star, a cone tapering to nothing `tail` radii
    /// away from it, the surface moved by the lumps at `p`.
    #[inline]
    fn distance2(&self, p: Vec3, noise: &ImprovedNoise) -> (f32, f32) {
        let r = p - self.centre;
        let along = r.dot(self.axis);
        let across2 = (r.length_squared() - along * along).max(0.0);
        let (width, head) =
            if along > 0.0 { (1.0 - along / (self.tail * self.radius), 0.0) } else { (1.0, along) };
        if width <= 0.0 {
            return (f32::INFINITY, 0.0);
        }
        let d2 = (across2 / (width * width) + head * head) / (self.radius * self.radius);
        // Beyond the skin whatever the lumps (improved noise stays within ±1.1): no noise to
        // evaluate for the many voxels of a globule's box that it does not touch.
        let beyond = SKIN_RADIUS * (1.0 + 2.2 * LUMPINESS);
        if d2 >= beyond * beyond {
            return (f32::INFINITY, width);
        }
        // Lumps a few to a radius and finer ones on them: the surface moves in and out by up
        // to LUMPINESS.
        let q = self.lumps + r * (2.5 / self.radius);
        let fine = q * 3.0 + Vec3::splat(17.0);
        let lump = 1.0
            + LUMPINESS * (noise.sample(q.x, q.y, q.z) * 1.4 + noise.sample(fine.x, fine.y, fine.z) * 0.6);
        (d2 / (lump * lump).max(0.05), width)
    }

    /// The core's share of its peak at `p`: `(1 - d^2)^3` inside it, 0 outside
    /// ([`Globule::distance2`]), thinning along the tail as it narrows.
    #[inline]
    pub fn core(&self, p: Vec3, noise: &ImprovedNoise) -> f32 {
        let (d2, width) = self.distance2(p, noise);
        if d2 >= 1.0 {
            return 0.0;
        }
        let s = 1.0 - d2;
        s * s * s * width
    }

    /// The skin's share of its peak at `p`: a shell peaking at the core's edge and ending at
    /// [`SKIN_RADIUS`] times it, 0 deep inside.
    #[inline]
    pub fn skin(&self, p: Vec3, noise: &ImprovedNoise) -> f32 {
        let d = self.distance2(p, noise).0.sqrt();
        let t = (d - 1.0) / (SKIN_RADIUS - 1.0);
        if !(-1.0..1.0).contains(&t) {
            return 0.0;
        }
        let s = 1.0 - t * t;
        s * s
    }
}

/// The noise that makes globules lumpy: fixed, the same in every run.
pub fn lump_noise() -> ImprovedNoise {
    ImprovedNoise::from_seed(0x6c75_6d70_7321)
}

/// Chooses up to `count` globules in `density` from its depths toward `stars` (scaled, one per
/// voxel in storage order): at voxels fully ionized, at least [`DEEPEST_SHARE`] of the way to the
/// front and [`CLEARING`] from every star, apart from each other and inside the cube. The choice
/// is fixed by `seed`.
pub fn choose(
    density: &Density,
    depths: &[f32],
    bands: &Bands,
    stars: &[Vec3],
    count: usize,
    seed: u64,
) -> Vec<Globule> {
    let n = density.0.size();
    let [hydrogen, _, sulfur] = bands.ramps;
    let ionized_end = sulfur.a.min(hydrogen.b);
    let mut rng = SplitMix64::new(seed ^ 0x676c_6f62_756c_6573);
    let mut chosen: Vec<Globule> = Vec::with_capacity(count);
    let voxels = (n * n * n) as u32;
    for _ in 0..count * TRIES {
        if chosen.len() == count {
            break;
        }
        // Every draw of a try made first, whatever becomes of it: a candidate taken or refused
        // (its depth a rounding either side of a threshold, on the CPU or a device) leaves the
        // others as they were.
        let i = rng.below(voxels) as usize;
        let [u, v, w, t, lx, ly, lz, d] = std::array::from_fn(|_| rng.next_f32());
        let x = depths[i];
        if ionized_share(x, bands) < 1.0 || x < DEEPEST_SHARE * ionized_end {
            continue;
        }
        let wanted = RADIUS.0 * (RADIUS.1 / RADIUS.0).powf(u);
        let radius = wanted.max(LEAST_RADIUS_VOXELS * 2.0 / n as f32);
        let jitter = |a: f32| (a - 0.5) * 2.0 / n as f32;
        let centre = Vec3::new(
            voxel_centre(i % n, n) + jitter(v),
            voxel_centre((i / n) % n, n) + jitter(w),
            voxel_centre(i / (n * n), n),
        );
        let tail = TAIL.0 + (TAIL.1 - TAIL.0) * t;
        let reach = radius * tail;
        if centre.abs().max_element() > 1.0 - reach {
            continue;
        }
        let Some(star) =
            stars.iter().copied().min_by(|a, b| a.distance(centre).total_cmp(&b.distance(centre)))
        else {
            break;
        };
        if star.distance(centre) < CLEARING.max(3.0 * reach)
            || chosen.iter().any(|g| g.centre.distance(centre) < 1.2 * (reach + g.radius * g.tail))
        {
            continue;
        }
        let axis = (centre - star).normalize_or(Vec3::Z);
        let lumps = Vec3::new(lx, ly, lz) * 64.0;
        // Drawn wider than it is, a globule keeps its mass: thinner by the ratio of volumes, so
        // that a coarse grid shows it as the faint smudge it would be (exactly 1 where drawn
        // as it is).
        let thinned = (wanted / radius).powi(3);
        let density = (DENSITY_SPREAD.0 + (DENSITY_SPREAD.1 - DENSITY_SPREAD.0) * d) * thinned;
        chosen.push(Globule { centre, radius, axis, tail, lumps, density });
    }
    chosen
}

/// The depths once the globules' shadows are filled in: `depths` (taken without the globules)
/// become `through` (taken through them) near each globule, and return to `depths` over
/// [`SHADOW`] radii behind it, both taken at most `cap` (`render::fronts::stored_depth_cap`, where
/// a device caps the depths it keeps, and past which nothing glows or is sculpted). Where the
/// globules change nothing, `depths` stay as they are.
pub fn fill_shadows(depths: &mut [f32], through: Vec<f32>, n: usize, globules: &[Globule], cap: f32) {
    use rayon::prelude::*;
    // Each globule's shadow lies within this distance of its centre.
    let extent = |g: &Globule| g.reach() + SHADOW * g.radius;
    let index = |c: f32| (((c + 1.0) * 0.5 * n as f32) - 0.5).clamp(0.0, (n - 1) as f32);
    depths.par_chunks_mut(n * n).zip(through.par_chunks(n * n)).enumerate().for_each(
        |(z, (slice, through))| {
            let pz = voxel_centre(z, n);
            // How much of the shadow each voxel of the slice keeps: the most any globule leaves it,
            // each globule visiting only the voxels within its shadow's reach.
            let mut kept = vec![0.0f32; n * n];
            for g in globules {
                let e = extent(g);
                let dz = g.centre.z - pz;
                if dz.abs() >= e {
                    continue;
                }
                let half = (e * e - dz * dz).sqrt();
                let rows =
                    index(g.centre.y - half).floor() as usize..=index(g.centre.y + half).ceil() as usize;
                let columns =
                    index(g.centre.x - half).floor() as usize..=index(g.centre.x + half).ceil() as usize;
                for y in rows {
                    let py = voxel_centre(y, n);
                    for x in columns.clone() {
                        let p = Vec3::new(voxel_centre(x, n), py, pz);
                        let behind = (p.distance(g.centre) - g.reach()) / (SHADOW * g.radius);
                        let k = &mut kept[x + n * y];
                        *k = k.max(1.0 - behind.clamp(0.0, 1.0));
                    }
                }
            }
            for ((depth, &shadowed), &k) in slice.iter_mut().zip(through).zip(&kept) {
                if shadowed > *depth && k > 0.0 {
                    // Both at most `cap`, as a device keeps them: past it nothing differs.
                    let (lit, shadowed) = (depth.min(cap), shadowed.min(cap));
                    *depth = lit + (shadowed - lit).max(0.0) * k;
                }
            }
        },
    );
}

/// Adds the globules' cores to `density`: each voxel centre gains [`NEUTRAL_PEAK`] times each
/// core's share there, and the elements as much as the gas around them.
pub fn deposit_cores(density: &mut Density, globules: &[Globule]) {
    let noise = lump_noise();
    deposit(density, globules, 1.0, |g, p, voxel| {
        let share = g.core(p, &noise) * g.density;
        voxel[channel::NEUTRAL] += NEUTRAL_PEAK * share;
        for c in [channel::HYDROGEN, channel::OXYGEN, channel::SULFUR] {
            voxel[c] += SKIN_PEAK * share;
        }
    });
}

/// Adds the globules' ionized skins to `density`: the elements gain [`SKIN_PEAK`] times each
/// skin's share at each voxel centre.
pub fn deposit_skins(density: &mut Density, globules: &[Globule]) {
    let noise = lump_noise();
    deposit(density, globules, SKIN_RADIUS, |g, p, voxel| {
        let share = g.skin(p, &noise) * g.density;
        for c in [channel::HYDROGEN, channel::OXYGEN, channel::SULFUR] {
            voxel[c] += SKIN_PEAK * share;
        }
    });
}

/// Calls `add` at every voxel within `scale` times each globule's reach (lumps included).
fn deposit(
    density: &mut Density,
    globules: &[Globule],
    scale: f32,
    add: impl Fn(&Globule, Vec3, &mut [f32; 4]),
) {
    let n = density.0.size();
    let voxels = density.0.voxels_mut();
    let index = |c: f32| (((c + 1.0) * 0.5 * n as f32) - 0.5).clamp(0.0, (n - 1) as f32);
    for g in globules {
        let reach = g.reach() * scale;
        let (lo, hi) = (g.centre - Vec3::splat(reach), g.centre + Vec3::splat(reach));
        let range = |a: usize| (index(lo[a]).floor() as usize)..=(index(hi[a]).ceil() as usize);
        for z in range(2) {
            for y in range(1) {
                for x in range(0) {
                    let p = Vec3::new(voxel_centre(x, n), voxel_centre(y, n), voxel_centre(z, n));
                    add(g, p, &mut voxels[x + n * (y + n * z)]);
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::params::Preset;

    fn bands() -> Bands {
        Bands::of(&Preset::Default.emission_params())
    }

    #[test]
    fn a_globule_is_a_head_toward_its_star_and_a_tail_away_from_it() {
        let noise = lump_noise();
        let g = Globule {
            centre: Vec3::ZERO,
            radius: 0.1,
            axis: Vec3::X,
            tail: 3.0,
            lumps: Vec3::ZERO,
            density: 1.0,
        };
        assert_eq!(g.core(Vec3::ZERO, &noise), 1.0);
        assert_eq!(g.skin(Vec3::ZERO, &noise), 0.0);
        // Past its reach (lumps and skin included), nothing.
        let far = g.reach() * SKIN_RADIUS;
        for axis in [Vec3::X, Vec3::Y, Vec3::Z, Vec3::NEG_X] {
            assert_eq!(g.core(axis * far, &noise), 0.0);
            assert_eq!(g.skin(axis * far, &noise), 0.0);
        }
        // The tail reaches farther away from the star than the head toward it.
        let extent =
            |axis: Vec3| (0..=200).filter(|&k| g.core(axis * (far * k as f32 / 200.0), &noise) > 0.0).max();
        assert!(
            extent(Vec3::X) > extent(Vec3::NEG_X).map(|k| 2 * k),
            "{:?} {:?}",
            extent(Vec3::X),
            extent(Vec3::NEG_X)
        );
        // Along each ray out of the centre, the core falls off and the skin rises past it.
        for axis in [Vec3::NEG_X, Vec3::Y, Vec3::Z, Vec3::new(-1.0, 1.0, -1.0).normalize()] {
            let (mut last, mut peak_skin) = (1.0, 0.0f32);
            for k in 0..=200 {
                let p = axis * (far * k as f32 / 200.0);
                let core = g.core(p, &noise);
                assert!((0.0..=1.0).contains(&core));
                last = core.min(last);
                peak_skin = peak_skin.max(g.skin(p, &noise));
            }
            assert_eq!(last, 0.0);
            assert!(peak_skin > 0.9, "{axis}: {peak_skin}");
        }
    }

    #[test]
    fn globules_lie_in_the_ionized_gas_away_from_the_star_and_apart() {
        let n = 48;
        let density = crate::bake::uniform(n, [0.1, 0.1, 0.1, 0.0]);
        // Ionized within 0.7 of the centre, neutral beyond; the depth grows with the distance.
        let b = bands();
        let end = b.ramps[2].a.min(b.ramps[0].b);
        let depths: Vec<f32> = (0..n * n * n)
            .map(|i| {
                let p = Vec3::new(
                    voxel_centre(i % n, n),
                    voxel_centre((i / n) % n, n),
                    voxel_centre(i / (n * n), n),
                );
                let r = p.length();
                if r < 0.7 { end * r / 0.7 } else { 10.0 }
            })
            .collect();
        let chosen = choose(&density, &depths, &b, &[Vec3::ZERO], 12, 5);
        assert!(chosen.len() >= 6, "{} globules", chosen.len());
        for g in &chosen {
            let r = g.centre.length();
            assert!((CLEARING..0.71).contains(&r), "at {r}");
            // From 256^3 up the least radius changes nothing; at 48^3 a voxel's radius (0.042)
            // is above every drawn one: none is smaller.
            assert!(LEAST_RADIUS_VOXELS * 2.0 / 256.0 <= RADIUS.0);
            let least = LEAST_RADIUS_VOXELS * 2.0 / n as f32;
            assert!((RADIUS.0.max(least)..=RADIUS.1.max(least)).contains(&g.radius), "{}", g.radius);
            // Drawn at the least radius, each is thinned to keep a globule's mass.
            let wanted_most = (RADIUS.1 / g.radius).powi(3) * DENSITY_SPREAD.1;
            assert!(g.density > 0.0 && g.density <= wanted_most * 1.0001, "{}", g.density);
            assert!((g.axis - g.centre.normalize()).length() < 1e-5, "points away from the star");
        }
        for (i, a) in chosen.iter().enumerate() {
            for b in &chosen[i + 1..] {
                assert!(a.centre.distance(b.centre) > a.radius + b.radius);
            }
        }
        assert_eq!(chosen, choose(&density, &depths, &b, &[Vec3::ZERO], 12, 5), "fixed by the seed");
        assert_ne!(chosen, choose(&density, &depths, &b, &[Vec3::ZERO], 12, 6));
    }

    #[test]
    fn shadows_are_kept_near_their_globules_and_filled_in_far_behind() {
        let n = 16;
        let g = Globule {
            centre: Vec3::ZERO,
            radius: 0.05,
            axis: Vec3::X,
            tail: 2.0,
            lumps: Vec3::ZERO,
            density: 1.0,
        };
        let mut depths = vec![0.1f32; n * n * n];
        let through = vec![5.0f32; n * n * n];
        fill_shadows(&mut depths, through, n, &[g], 10.0);
        let at = |x: usize, y: usize, z: usize| depths[x + n * (y + n * z)];
        // The voxel next to the centre keeps the globule's shadow; a corner, far behind, does not.
        assert_eq!(at(8, 8, 8), 5.0);
        assert_eq!(at(0, 0, 0), 0.1);
        // Where the globule changes nothing, nothing changes.
        let mut same = vec![0.3f32; n * n * n];
        fill_shadows(&mut same, vec![0.3; n * n * n], n, &[g], 10.0);
        assert!(same.iter().all(|&d| d == 0.3));
    }

    #[test]
    fn a_deposited_globule_is_dense_neutral_gas_where_it_lies_only() {
        let n = 32;
        let mut density = crate::bake::uniform(n, [0.1, 0.1, 0.1, 0.0]);
        let centre = Vec3::splat(1.0 / 32.0);
        let g = Globule { centre, radius: 0.2, axis: Vec3::Y, tail: 1.0, lumps: Vec3::ZERO, density: 1.0 };
        deposit_cores(&mut density, &[g]);
        let middle = density.0.voxels()[16 + n * (16 + n * 16)];
        assert!((middle[channel::NEUTRAL] - NEUTRAL_PEAK).abs() < 1e-3, "{middle:?}");
        assert!((middle[channel::HYDROGEN] - 0.1 - SKIN_PEAK).abs() < 1e-3);
        assert_eq!(density.0.voxels()[0], [0.1, 0.1, 0.1, 0.0], "far away, untouched");
        // The skin adds elements around the core, none to the neutral gas.
        let before = density.clone();
        deposit_skins(&mut density, &[g]);
        let (a, b) = (before.0.voxels(), density.0.voxels());
        assert!(a.iter().zip(b).all(|(p, q)| p[channel::NEUTRAL] == q[channel::NEUTRAL]));
        assert!(a.iter().zip(b).any(|(p, q)| q[channel::HYDROGEN] > p[channel::HYDROGEN] + 1.0));
        assert_eq!(b[16 + n * (16 + n * 16)], a[16 + n * (16 + n * 16)], "not deep inside");
    }
}

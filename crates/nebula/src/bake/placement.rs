//! Where the ionizing star goes when the user leaves it to the program (`--star auto`): in a
//! cavity of the gas near the centre, from which its light reaches far before the gas stops it,
//! so that the ionized region is large and its fronts fall inside the cloud.
//!
//! The gas is averaged into coarse cells of about 2/32 of the cube (from every other voxel per
//! axis in large volumes). From every cell centre within
//! [`SEARCH_RADIUS`] of the centre, [`DIRECTIONS`] rays march through the coarse opacity until
//! their optical depth reaches [`FRONT_DEPTH`], where the bands end (the front). A ray that
//! reaches the front inside the cube scores its length; one that leaves the cube first lights
//! nothing beyond it and scores half its length. A cell's score is the rays' mean less a pull
//! toward the centre; the best cell wins (every other cell is tried, then the neighbours of the
//! best of those), the first in storage order on a tie. Independent
//! of the thread count: every cell is scored on its own and the maximum is taken in a fixed order.

use glam::Vec3;
use rayon::prelude::*;

use super::opacity::kappa;
use crate::grid::{Density, voxel_centre};

/// Coarse cells per side (at most the volume's own size).
pub const COARSE: usize = 32;
/// Candidate positions lie within this distance of the centre (the cube's half-side is 1).
pub const SEARCH_RADIUS: f32 = 0.55;
/// The optical depth at which a ray has met the front: the end of the default bands (0.4).
pub const FRONT_DEPTH: f32 = 0.4;
/// Rays per candidate: toward the 26 neighbours of a cell.
pub const DIRECTIONS: usize = 26;
/// How much a unit of distance from the centre costs, in units of mean reach.
const CENTRE_PULL: f32 = 0.25;

/// The coarse opacity grid: the mean kappa of each block of voxels.
struct Coarse {
    n: usize,
    kappa: Vec<f32>,
}

impl Coarse {
    fn new(density: &Density) -> Coarse {
        let volume = &density.0;
        let size = volume.size();
        let n = COARSE.min(size);
        // Every other voxel per axis where cells hold 4^3 voxels or more: an eighth of the reads,
        // and still 8 samples a cell.
        let stride = if size >= 4 * n { 2 } else { 1 };
        let sampled: Vec<usize> = (0..size).step_by(stride).collect();
        // Voxel i belongs to coarse cell i * n / size: blocks of equal size, give or take one.
        let cell_of = |i: usize| i * n / size;
        let cells: Vec<usize> = sampled.iter().map(|&i| cell_of(i)).collect();
        let mut count = vec![0u32; n];
        for &c in &cells {
            count[c] += 1;
        }
        let slabs: Vec<Vec<f32>> = (0..n)
            .into_par_iter()
            .map(|cz| {
                let mut sums = vec![0.0f64; n * n];
                let mut row_sums = vec![0.0f32; n];
                for &z in sampled.iter().filter(|&&z| cell_of(z) == cz) {
                    for (&y, &cy) in sampled.iter().zip(&cells) {
                        let row = &volume.voxels()[size * (y + size * z)..][..size];
                        row_sums.fill(0.0);
                        for (&c, &rho) in cells.iter().zip(row.iter().step_by(stride)) {
                            row_sums[c] += kappa(rho);
                        }
                        let at = n * cy;
                        for (sum, &r) in sums[at..at + n].iter_mut().zip(&row_sums) {
                            *sum += f64::from(r);
                        }
                    }
                }
                (0..n * n)
                    .map(|c| {
                        let voxels = f64::from(count[c % n]) * f64::from(count[c / n]) * f64::from(count[cz]);
                        (sums[c] / voxels) as f32
                    })
                    .collect()
            })
            .collect();
        Coarse { n, kappa: slabs.concat() }
    }

    /// The coarse opacity at a point of the cube (nearest cell; zero outside).
    fn at(&self, p: Vec3) -> f32 {
        if p.abs().max_element() >= 1.0 {
            return 0.0;
        }
        let cell = ((p + 1.0) * (self.n as f32 * 0.5)).as_uvec3().min(glam::UVec3::splat(self.n as u32 - 1));
        self.kappa[cell.x as usize + self.n * (cell.y as usize + self.n * cell.z as usize)]
    }

    /// How far light from `from` gets along `dir` (unit) before the front, and whether the front
    /// was met inside the cube.
    fn reach(&self, from: Vec3, dir: Vec3) -> (f32, bool) {
        let step = 1.0 / self.n as f32; // half a coarse cell
        let mut depth = 0.0f32;
        let mut travelled = 0.0f32;
        loop {
            let p = from + dir * (travelled + 0.5 * step);
            if p.abs().max_element() >= 1.0 {
                return (travelled, false);
            }
            depth += self.at(p) * step;
            travelled += step;
            if depth >= FRONT_DEPTH {
                return (travelled, true);
            }
        }
    }
}

/// The 26 unit directions toward a cell's neighbours, in a fixed order.
fn directions() -> Vec<Vec3> {
    let mut out = Vec::with_capacity(DIRECTIONS);
    for z in -1i32..=1 {
        for y in -1i32..=1 {
            for x in -1i32..=1 {
                if (x, y, z) != (0, 0, 0) {
                    out.push(Vec3::new(x as f32, y as f32, z as f32).normalize());
                }
            }
        }
    }
    out
}

/// The star's position for `density`, in cube coordinates: deterministic, and within
/// [`SEARCH_RADIUS`] of the centre. Candidates are every other coarse cell first, then the
/// cells around the best of those.
pub fn auto_star(density: &Density) -> Vec3 {
    let coarse = Coarse::new(density);
    centre(coarse.n, best_cell(&coarse, &directions()))
}

/// A small cluster of `count` stars for `density` (at least one): the star of [`auto_star`]
/// first, then companions two coarse cells (1/8 of the cube's half-side) from it in the
/// directions where the gas is most open, best first. Deterministic.
pub fn auto_cluster(density: &Density, count: usize) -> Vec<Vec3> {
    let coarse = Coarse::new(density);
    let n = coarse.n;
    let dirs = directions();
    let main = best_cell(&coarse, &dirs);
    let mut stars = vec![centre(n, main)];
    let shell: Vec<[usize; 3]> = (0..27)
        .filter(|&k| k != 13)
        .map(|k| [k % 3, k / 3 % 3, k / 9].map(|d| 2 * (d as isize - 1)))
        .map(|d| std::array::from_fn(|a| main[a] as isize + d[a]))
        .filter(|c: &[isize; 3]| c.iter().all(|&v| v >= 0 && v < n as isize))
        .map(|c| c.map(|v| v as usize))
        .collect();
    let scores: Vec<f32> = shell.par_iter().map(|&c| score(&coarse, &dirs, centre(n, c))).collect();
    let mut order: Vec<usize> = (0..shell.len()).collect();
    // Best first; among equals the first in order (a stable sort keeps it).
    order.sort_by(|&a, &b| scores[b].total_cmp(&scores[a]));
    stars.extend(order.into_iter().take(count.saturating_sub(1)).map(|k| centre(n, shell[k])));
    stars
}

/// A coarse cell's centre in cube coordinates.
fn centre(n: usize, [x, y, z]: [usize; 3]) -> Vec3 {
    Vec3::new(voxel_centre(x, n), voxel_centre(y, n), voxel_centre(z, n))
}

/// How good a star at `p` is: the mean reach of its rays (half for a ray that leaves the gas
/// without being stopped), less a pull toward the centre.
fn score(coarse: &Coarse, dirs: &[Vec3], p: Vec3) -> f32 {
    let total: f32 = dirs
        .iter()
        .map(|&d| match coarse.reach(p, d) {
            (length, true) => length,
            (length, false) => 0.5 * length,
        })
        .sum();
    total / dirs.len() as f32 - CENTRE_PULL * p.length()
}

/// The best coarse cell for the star within [`SEARCH_RADIUS`]: every other cell first, then the
/// cells around the best of those. The centre cell's neighbourhood where none is within.
fn best_cell(coarse: &Coarse, dirs: &[Vec3]) -> [usize; 3] {
    let n = coarse.n;
    let score = |p: Vec3| score(coarse, dirs, p);
    let centre = |c: [usize; 3]| centre(n, c);
    let within = |c: &[usize; 3]| centre(*c).length() <= SEARCH_RADIUS;
    let coarse_cells: Vec<[usize; 3]> = (0..n * n * n)
        .map(|i| [i % n, i / n % n, i / (n * n)])
        .filter(|c| c.iter().all(|&v| v % 2 == 0) && within(c))
        .collect();
    let Some(first) = best(&coarse_cells, |c| score(centre(*c))) else {
        return [n / 2; 3];
    };
    let around: Vec<[usize; 3]> = (0..27)
        .map(|k| [k % 3, k / 3 % 3, k / 9].map(|d| d as isize - 1))
        .map(|d| std::array::from_fn(|a| first[a] as isize + d[a]))
        .filter(|c: &[isize; 3]| c.iter().all(|&v| v >= 0 && v < n as isize))
        .map(|c| c.map(|v| v as usize))
        .filter(within)
        .collect();
    best(&around, |c| score(centre(*c))).unwrap_or(first)
}

/// The cell of highest score, the first in order among equals; `None` for no cells.
fn best(cells: &[[usize; 3]], score: impl Fn(&[usize; 3]) -> f32 + Sync) -> Option<[usize; 3]> {
    let scores: Vec<f32> = cells.par_iter().map(&score).collect();
    // `max_by` keeps the last of equals: search from the end.
    scores.iter().enumerate().rev().max_by(|a, b| a.1.total_cmp(b.1)).map(|(i, _)| cells[i])
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::grid::Volume;

    #[test]
    fn the_star_goes_into_the_cavity() {
        // Dense neutral gas everywhere but a clear bubble around (0.3, -0.2, 0.1).
        let n = 32;
        let bubble = Vec3::new(0.3, -0.2, 0.1);
        let mut volume = Volume::try_zeroed(n).unwrap();
        for i in 0..n * n * n {
            let p = volume.centre(i % n, i / n % n, i / (n * n));
            let neutral = if (p - bubble).length() < 0.3 { 0.0 } else { 0.05 };
            volume.voxels_mut()[i] = [0.2, 0.2, 0.2, neutral];
        }
        let star = auto_star(&Density(volume));
        assert!((star - bubble).length() < 0.15, "the star at {star}, the bubble at {bubble}");
    }

    #[test]
    fn a_cluster_starts_at_the_auto_star_and_spreads_around_it() {
        let density = crate::generate(
            &crate::GasParams { size: 48, seed: 3, ..crate::GasParams::default() },
            &crate::Silent,
        )
        .unwrap();
        let main = auto_star(&density);
        let cluster = crate::sys::same_on_one_thread_and_three(|| auto_cluster(&density, 4));
        assert_eq!(cluster.len(), 4);
        assert_eq!(cluster[0], main);
        for (k, &s) in cluster.iter().enumerate().skip(1) {
            let d = (s - main).length();
            // Two coarse cells (1/16 of the cube's side each) away, along an axis or a diagonal.
            assert!(d > 0.1 && d < 0.25, "companion {k} at {d}");
            assert!(cluster[..k].iter().all(|&t| t != s), "companion {k} repeats");
        }
        assert_eq!(auto_cluster(&density, 1), vec![main]);
    }

    #[test]
    fn uniform_gas_keeps_the_star_at_the_centre() {
        let density = crate::bake::uniform(24, [0.3, 0.3, 0.3, 0.02]);
        let star = auto_star(&density);
        assert!(star.length() < 0.1, "{star}");
    }

    #[test]
    fn deterministic_whatever_the_thread_count() {
        let gas = crate::generate(
            &crate::GasParams { size: 40, seed: 4, ..crate::GasParams::default() },
            &crate::Silent,
        )
        .unwrap();
        let star = crate::sys::same_on_one_thread_and_three(|| auto_star(&gas));
        assert!(star.length() <= SEARCH_RADIUS);
    }
}

//! The physical model: the stars' ionizing photons carried outward through the gas, and hydrogen's
//! ionized fraction from the balance of photoionization and recombination.
//!
//! **Method.** Photon-conserving transfer on the sweep's short characteristics (`sweep`), as in
//! C2-Ray (Mellema et al. 2006, New Astron. 11, 374). Per star, the voxels are visited outward,
//! octant by octant. A voxel p's ray from the star enters it with optical depth
//! `tau_in = tau(q) + k_q ds / 2`, where q is where the ray crosses the plane of voxel centres one
//! layer nearer the star, `tau(q)` and `k_q` are interpolated from the four voxels around q (all
//! done; weighted toward the thinnest, [`interpolate_at_q`]), and `ds = |p - q|` is the path
//! across p. The photons absorbed in p per neutral atom are
//!
//! ```text
//! Gamma = Q sigma / (4 pi r^2) e^(-tau_in) (1 - e^(-dtau)) / dtau,   dtau = n_H y sigma ds,
//! ```
//!
//! so that the photons a voxel removes from its solid angle are exactly those the next layer no
//! longer sees: summed over a layer, what is absorbed equals what the beam loses (the voxel's
//! solid angle seen from the star is `ds`-weighted: `V / (r^2 ds)`). The balance of one voxel,
//! with neutral fraction y and electrons from hydrogen alone (n_e = n_H (1 - y)), is
//!
//! ```text
//! dy/dt = -Gamma(y) y + n_H alpha_B (1 - y)^2,
//! ```
//!
//! the on-the-spot approximation: case-B recombination, each recombination to the ground state
//! giving a photon absorbed where it is made. Because a voxel's `tau_in` depends only on voxels
//! nearer the star, each voxel is solved on its own once they are done: at equilibrium one sweep
//! per star is the whole answer. With an age the balance is integrated in time steps of at most a
//! tenth of a recombination time, each voxel's step solved as C2-Ray does: with Gamma and n_e held
//! at their means over the step the equation is linear, so y(t) is an exponential toward its
//! equilibrium, and the mean neutral fraction over the step (which also sets the opacity seen
//! downstream) is found by a bracketed root search. Several stars add their rates per voxel; each
//! star's sweep holds the others' rates from the latest sweeps, and the stars are swept again
//! until no voxel's mean neutral hydrogen moves by [`TOLERANCE`] (at most [`ITERATION_CAP`]
//! rounds).
//!
//! **Limits.** One frequency (13.6 eV, sigma = 6.3e-18 cm²: grey, no hardening of the spectrum),
//! hydrogen only, a fixed temperature, static gas (no expansion, no pressure), no diffuse field
//! beyond on-the-spot, and the star's own voxels (within one voxel of it on every axis) take the
//! ray straight to the star without entering depth. [O III] and [S II] are not computed from their
//! own ionization balance; see [`emit`].
//!
//! Units inside: lengths in voxels, times in recombination times of density N0 (`1 / (N0 alpha_B)`),
//! rates per neutral atom in the inverse of that time, densities as the hydrogen channel rho_H.

use glam::Vec3;
use rayon::prelude::*;

use super::sweep::{Octant, Side, cell_update, dominant_axis, layout};
use crate::error::{Error, Result};
use crate::grid::{Density, Volume, channel};
use crate::params::{EmissionParams, HYDROGEN_CROSS_SECTION, MEGAYEAR_S, PARSEC_CM, PhysicalParams};
use crate::sys::progress::{Progress, Stage};

/// How far no voxel's mean neutral hydrogen density (the mean neutral fraction times rho_H, so
/// in units of N0) may move between rounds for several stars to have converged. Where their
/// regions overlap, the rounds move a shared front about a voxel each at first (a voxel is
/// optically thick, and each star's flux, held from its last sweep, stops at its old front), then
/// settle geometrically: tens of rounds for a close cluster (BENCHMARKS.md).
pub const TOLERANCE: f32 = 1e-3;
/// The most rounds of sweeps over several stars; more is an error, not a hang.
pub const ITERATION_CAP: usize = 200;
/// The longest time step, in recombination times of density N0 (C2-Ray's scheme stays accurate
/// to about a tenth; Mellema et al. 2006, §4).
pub const MAX_STEP: f64 = 0.1;
/// The fewest time steps of an age, so that a young front is followed too.
pub const MIN_STEPS: usize = 20;
/// The most iterations of one voxel's root search (it brackets the root, so it always ends).
const ROOT_ITERATIONS: usize = 60;

/// The model's inputs in the bake's units, for a grid of `size` voxels per side.
#[derive(Debug, Clone, PartialEq)]
pub struct Units {
    /// Optical depth of one voxel length of neutral hydrogen where rho_H = 1: N0 sigma h.
    pub voxel_depth: f32,
    /// Per star, `Q sigma / (4 pi h^2 N0 alpha_B)`: the photoionization rate per neutral atom one
    /// voxel from the star, unattenuated.
    pub strengths: Vec<f32>,
    /// The age in recombination times of density N0; none for the equilibrium.
    pub age: Option<f64>,
}

impl Units {
    /// The units of `params` for `stars` stars on a grid of `size`. Refuses inputs whose rates or
    /// depths single precision cannot hold.
    pub fn new(params: &PhysicalParams, stars: usize, size: usize) -> Result<Self> {
        params.validate(stars)?;
        let h = params.cube_size_pc * PARSEC_CM / size as f64;
        let alpha = params.recombination();
        let n0 = params.hydrogen_density;
        let voxel_depth = n0 * HYDROGEN_CROSS_SECTION * h;
        let representable = |v: f64| v.is_finite() && v < 1e30 && v > 1e-30;
        if !representable(voxel_depth) {
            return Err(Error::invalid(
                "hydrogen-density",
                "a density and cube size whose voxel optical depth N0 sigma h lies in [1e-30, 1e30]",
                format!("{voxel_depth:.3e} for N0 = {n0} cm^-3 and {} pc", params.cube_size_pc),
            ));
        }
        let strengths = (0..stars)
            .map(|k| {
                let s = params.photons(k) * HYDROGEN_CROSS_SECTION
                    / (4.0 * std::f64::consts::PI * h * h * n0 * alpha);
                if representable(s) {
                    Ok(s as f32)
                } else {
                    Err(Error::invalid(
                        "ionizing-photons",
                        "photon rates whose rate per atom over the recombination rate lies in [1e-30, 1e30]",
                        format!("{s:.3e} for Q = {}", params.photons(k)),
                    ))
                }
            })
            .collect::<Result<Vec<_>>>()?;
        let age = params.age.map(|a| a * MEGAYEAR_S / params.recombination_time());
        Ok(Units { voxel_depth: voxel_depth as f32, strengths, age })
    }

    /// The time steps of the age: their count and length; one step of infinite length for the
    /// equilibrium.
    pub fn steps(&self) -> (usize, f32) {
        match self.age {
            None => (1, f32::INFINITY),
            Some(0.0) => (1, 0.0),
            Some(age) => {
                let count = ((age / MAX_STEP).ceil() as usize).max(MIN_STEPS);
                (count, (age / count as f64) as f32)
            }
        }
    }
}

/// What one voxel's balance needs beside its own state, for one star's ray through it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Cell {
    /// rho_H: the hydrogen density in units of N0.
    pub hydrogen: f32,
    /// The optical depth across the voxel along the ray, were its hydrogen all neutral.
    pub depth: f32,
    /// The rate per neutral atom this star gives in the optically thin limit: `S e^(-tau_in) / r^2`.
    pub flux: f32,
    /// The rate per neutral atom from the other stars.
    pub others: f32,
}

/// `(1 - e^(-t)) / t`, the fraction of a beam a layer of depth t absorbs, per unit depth; 1 at
/// t = 0. `shaders/photoionization.wgsl`'s `absorbed_per_depth` is its twin.
#[inline]
pub fn absorbed_per_depth(t: f32) -> f32 {
    if t < 1e-3 { 1.0 - t * (0.5 - t * (1.0 / 6.0)) } else { -(-t).exp_m1() / t }
}

impl Cell {
    /// The photoionization rate per neutral atom at neutral fraction `y`.
    #[inline]
    pub fn rate(self, y: f32) -> f32 {
        self.others + self.flux * absorbed_per_depth(self.depth * y)
    }

    /// The neutral fraction at the end of a step of `dt` from `start`, and its mean over the
    /// step, with the rate and the electron density held at that mean.
    #[inline]
    fn evolve(self, start: f32, dt: f32, mean: f32) -> (f32, f32) {
        let electrons = self.hydrogen * (1.0 - mean);
        let lambda = self.rate(mean) + electrons;
        if lambda <= 0.0 {
            return (start, start);
        }
        let balance = electrons / lambda;
        if dt == f32::INFINITY {
            return (balance, balance);
        }
        let decay = lambda * dt;
        let end = balance + (start - balance) * (-decay).exp();
        (end, balance + (start - balance) * absorbed_per_depth(decay))
    }

    /// One time step of `dt` (infinite: to equilibrium) from neutral fraction `start`: the neutral
    /// fraction at its end and its mean over the step, which is the root in [0, 1] of
    /// `mean(y) - y`, found by the Illinois form of false position. `shaders/photoionization.wgsl`'s
    /// `cell_step` is its twin.
    pub fn step(self, start: f32, dt: f32) -> (f32, f32) {
        let gap = |y: f32| self.evolve(start, dt, y).1 - y;
        let (mut a, mut fa) = (0.0f32, gap(0.0));
        if fa <= 0.0 {
            return self.evolve(start, dt, 0.0);
        }
        let (mut b, mut fb) = (1.0f32, gap(1.0));
        if fb >= 0.0 {
            return self.evolve(start, dt, 1.0);
        }
        for _ in 0..ROOT_ITERATIONS {
            let c = b - fb * (b - a) / (fb - fa);
            let fc = gap(c);
            if fc * fb < 0.0 {
                (a, fa) = (b, fb);
            } else {
                fa *= 0.5;
            }
            (b, fb) = (c, fc);
            if fc == 0.0 || (b - a).abs() <= 1e-6 * b + 1e-12 {
                break;
            }
        }
        self.evolve(start, dt, b)
    }
}

/// Hydrogen's ionization state: per voxel, in storage order.
#[derive(Debug, Clone, PartialEq)]
pub struct Ionization {
    pub size: usize,
    /// The neutral fraction y = 1 - x at the end (at the age, or at equilibrium).
    pub neutral: Vec<f32>,
    /// The fraction of the stars' unattenuated ionizing flux that reaches the voxel, `e^(-tau_in)`
    /// for one star: what is left for the hard photons that make [O III].
    pub survival: Vec<f32>,
    /// Rounds of sweeps the last step took (1 for one star).
    pub rounds: usize,
}

impl Ionization {
    /// The ionized fraction x of voxel `i`.
    pub fn ionized(&self, i: usize) -> f32 {
        1.0 - self.neutral[i]
    }
}

/// Per axis, the voxel's |offset| from the star in voxels; the path across the voxel along the
/// ray from the star (1 within one voxel of it).
fn path_across(d: Vec3) -> f32 {
    let dm = d.max_element();
    if dm < 1.0 { 1.0 } else { d.length() / dm }
}

/// Distance to the star, kept off zero where a star sits on a voxel centre.
fn distance(d: Vec3) -> f32 {
    d.length().max(0.5)
}

/// One star's sweep state: the octants of its layout.
struct StarSweep {
    star: Vec3,
    axes: [Vec<Side>; 3],
    octants: Vec<Octant>,
}

/// A voxel's three results from one star's sweep, in the octant's box order.
struct Swept {
    end: Vec<f32>,
    mean: Vec<f32>,
    flux: Vec<f32>,
}

/// The global fields one star's sweep reads.
struct Fields<'a> {
    hydrogen: &'a [f32],
    start: &'a [f32],
    others: Option<&'a [f32]>,
}

impl StarSweep {
    fn new(n: usize, star: Vec3) -> Self {
        let (grid_star, axes) = layout(n, star);
        let mut octants = Vec::new();
        for &z in &axes[2] {
            for &y in &axes[1] {
                for &x in &axes[0] {
                    octants.push(Octant::new([x, y, z], n, grid_star));
                }
            }
        }
        StarSweep { star: grid_star, axes, octants }
    }

    /// Sweeps every octant and writes the results into the global fields.
    fn run(
        &self,
        fields: &Fields,
        cell: (f32, f32),
        dt: f32,
        end: &mut [f32],
        mean: &mut [f32],
        flux: &mut [f32],
    ) -> Result<()> {
        let swept = self.octants.par_iter().map(|o| o.sweep(fields, cell, dt)).collect::<Result<Vec<_>>>()?;
        let n = self.octants[0].n;
        let xs = self.axes[0].len();
        let side_of = |axis: usize, g: usize| {
            let sides = &self.axes[axis];
            let k = sides.iter().position(|s| s.contains(g)).expect("the sides cover the axis");
            (k, sides[k].outward(g))
        };
        end.par_chunks_mut(n * n)
            .zip(mean.par_chunks_mut(n * n))
            .zip(flux.par_chunks_mut(n * n))
            .enumerate()
            .for_each(|(z, ((end, mean), flux))| {
                let (kz, c) = side_of(2, z);
                for y in 0..n {
                    let (ky, b) = side_of(1, y);
                    for (kx, side) in self.axes[0].iter().enumerate() {
                        let k = kx + xs * (ky + self.axes[1].len() * kz);
                        let lens = self.octants[k].lens;
                        let row = Octant::row_start(lens, b, c);
                        for a in 0..side.len {
                            let g = side.index(a) + n * y;
                            end[g] = swept[k].end[row + a];
                            mean[g] = swept[k].mean[row + a];
                            flux[g] = swept[k].flux[row + a];
                        }
                    }
                }
            });
        Ok(())
    }

    /// Voxel `i`'s grid offset from the star, per axis, in absolute value.
    fn offset(&self, n: usize, i: usize) -> Vec3 {
        let g = Vec3::new((i % n) as f32, (i / n % n) as f32, (i / (n * n)) as f32);
        (g - self.star).abs()
    }
}

/// One octant of one star, as `sweep` lays it out (one side of the star per axis, its boxes with a
/// ghost layer below each axis), swept for the ionizing photons.
impl Octant {
    fn row_start(lens: [usize; 3], b: usize, c: usize) -> usize {
        1 + (lens[0] + 1) * ((b + 1) + (lens[1] + 1) * (c + 1))
    }

    /// Sweeps the octant outward: per voxel, its entering depth from the done voxels around q,
    /// its balance, and its mean opacity for the voxels beyond. `(voxel_depth, strength)` are the
    /// star's [`Units`].
    fn sweep(&self, fields: &Fields, (voxel_depth, strength): (f32, f32), dt: f32) -> Result<Swept> {
        let [lx, ly, lz] = self.lens;
        let count = (lx + 1) * (ly + 1) * (lz + 1);
        let filled = |what| crate::sys::alloc::filled(count, 0.0f32, what);
        let (mut mu, mut kappa) = (filled("the ionizing sweep")?, filled("the ionizing sweep")?);
        let mut out = Swept {
            end: filled("the ionization")?,
            mean: filled("the ionization")?,
            flux: filled("the ionization")?,
        };
        let n = self.n;
        let index = |u: [isize; 3]| {
            (u[0] + 1) as usize + (lx + 1) * ((u[1] + 1) as usize + (ly + 1) * (u[2] + 1) as usize)
        };
        for c in 0..lz {
            let gz = self.sides[2].index(c);
            for b in 0..ly {
                let gy = self.sides[1].index(b);
                for a in 0..lx {
                    let gx = self.sides[0].index(a);
                    let g = gx + n * (gy + n * gz);
                    let o = [a, b, c];
                    let d = Vec3::new(self.offsets[0][a], self.offsets[1][b], self.offsets[2][c]);
                    let r = d.length();
                    let m = dominant_axis(d.to_array());
                    let dm = d[m];
                    let rho = fields.hydrogen[g];
                    let here = index(o.map(|v| v as isize));
                    // The entering depth, and the mean opacity and opacity at q.
                    let (tau_in, across, near) = if dm < 1.0 {
                        (0.0, 1.0, None)
                    } else {
                        let inv = 1.0 / dm;
                        let (p, q) = ((m + 1) % 3, (m + 2) % 3);
                        let weight = |axis: usize| {
                            if o[axis] == 0 && self.across[axis] { 0.0 } else { d[axis] * inv }
                        };
                        let (fp, fq) = (weight(p), weight(q));
                        let ds = r * inv;
                        let mut corners = [(0.0, 0.0, 0.0); 4];
                        for (k, corner) in corners.iter_mut().enumerate() {
                            let (ep, eq) = ((k & 1) as isize, (k >> 1) as isize);
                            let mut u = o.map(|v| v as isize);
                            u[m] -= 1;
                            u[p] -= ep;
                            u[q] -= eq;
                            let at = index(u);
                            let w =
                                (if ep == 1 { fp } else { 1.0 - fp }) * (if eq == 1 { fq } else { 1.0 - fq });
                            *corner = (w, mu[at], kappa[at]);
                        }
                        let (mu_q, k_q) = interpolate_at_q(corners, r - ds);
                        ((r - ds) * mu_q + 0.5 * k_q * ds, ds, Some((mu_q, k_q, inv)))
                    };
                    let flux = strength * (-tau_in).exp() / distance(d).powi(2);
                    let cell = Cell {
                        hydrogen: rho,
                        depth: voxel_depth * rho * across,
                        flux,
                        others: fields.others.map_or(0.0, |o| o[g]),
                    };
                    let (end, mean) = cell.step(fields.start[g], dt);
                    let k_p = voxel_depth * rho * mean;
                    kappa[here] = k_p;
                    mu[here] = match near {
                        None => k_p,
                        Some((mu_q, k_q, inv)) => cell_update(mu_q, k_p, k_q, inv),
                    };
                    let at = Self::row_start(self.lens, b, c) + a;
                    (out.end[at], out.mean[at], out.flux[at]) = (end, mean, flux);
                }
            }
        }
        Ok(out)
    }
}

/// The optical depth below which [`interpolate_at_q`] weighs its corners bilinearly alone.
const THIN: f32 = 0.6;

/// The mean opacity and the opacity at q from the four voxels around it, each `(bilinear
/// weight, mean opacity, opacity)`, `r_q` voxels from the star. As in C2-Ray (Mellema et al.
/// 2006, eq. A5), each bilinear weight is divided by the corner's optical depth where that is
/// over [`THIN`], so that the thinnest path leads: a shadow behind a dense clump keeps its edge
/// instead of spreading sideways a little more each layer. `shaders/photoionization.wgsl`'s
/// `interpolate_at_q` is its twin.
#[inline]
pub fn interpolate_at_q(corners: [(f32, f32, f32); 4], r_q: f32) -> (f32, f32) {
    let (mut total, mut mu, mut kappa) = (0.0, 0.0, 0.0);
    for (w, m, k) in corners {
        let w = w / (m * r_q).max(THIN);
        total += w;
        mu += w * m;
        kappa += w * k;
    }
    if total > 0.0 { (mu / total, kappa / total) } else { (0.0, 0.0) }
}

/// Hydrogen's ionization state in `density` lit by `params`' stars, by the physical model.
pub fn ionize(density: &Density, params: &EmissionParams, progress: &dyn Progress) -> Result<Ionization> {
    params.validate()?;
    for star in &params.stars {
        super::check_star(star.position)?;
    }
    let volume = &density.0;
    let n = volume.size();
    let units = Units::new(&params.physical, params.stars.len(), n)?;
    let (steps, dt) = units.steps();
    let stars: Vec<StarSweep> = params.stars.iter().map(|s| StarSweep::new(n, s.position)).collect();
    let k = stars.len();
    progress.start(Stage::Bake, (steps * k) as u64);
    let field = |value: f32, what| crate::sys::alloc::filled(n * n * n, value, what);
    let mut hydrogen = field(0.0, "the hydrogen density")?;
    hydrogen
        .par_iter_mut()
        .zip(volume.voxels().par_iter())
        .for_each(|(h, v)| *h = v[channel::HYDROGEN].max(0.0));
    let mut neutral = field(1.0, "the neutral fraction")?;
    let mut start = field(1.0, "the neutral fraction")?;
    let mut mean = field(1.0, "the neutral fraction")?;
    let mut next_mean = field(1.0, "the neutral fraction")?;
    let mut fluxes = (0..k).map(|_| field(0.0, "the ionizing flux")).collect::<Result<Vec<_>>>()?;
    let mut others = if k > 1 { Some(field(0.0, "the other stars' rates")?) } else { None };
    let mut rounds = 0;
    for _ in 0..steps {
        std::mem::swap(&mut start, &mut neutral);
        rounds = 0;
        loop {
            rounds += 1;
            let mut change = 0.0f32;
            for s in 0..k {
                if let Some(others) = &mut others {
                    other_rates(&stars, s, &fluxes, (&hydrogen, &mean), units.voxel_depth, others);
                }
                let fields = Fields { hydrogen: &hydrogen, start: &start, others: others.as_deref() };
                let cell = (units.voxel_depth, units.strengths[s]);
                stars[s].run(&fields, cell, dt, &mut neutral, &mut next_mean, &mut fluxes[s])?;
                // How far the neutral hydrogen moved, in units of N0: empty voxels, whose neutral
                // fraction means nothing, do not count.
                change = change.max(
                    mean.par_iter()
                        .zip(next_mean.par_iter())
                        .zip(hydrogen.par_iter())
                        .map(|((a, b), rho)| (a - b).abs() * rho)
                        .reduce(|| 0.0, f32::max),
                );
                std::mem::swap(&mut mean, &mut next_mean);
                if rounds == 1 {
                    progress.advance(1);
                }
            }
            if k == 1 || change < TOLERANCE {
                break;
            }
            if rounds == ITERATION_CAP {
                return Err(Error::invalid(
                    "star",
                    format!("stars whose ionized regions converge within {ITERATION_CAP} rounds of sweeps"),
                    format!("a change of {change:.2e} after {ITERATION_CAP}"),
                ));
            }
        }
    }
    progress.finish();
    let survival = survival(&stars, &fluxes, &units, n)?;
    Ok(Ionization { size: n, neutral, survival, rounds })
}

/// The rates the stars other than `s` give every voxel at its current mean neutral fraction.
fn other_rates(
    stars: &[StarSweep],
    s: usize,
    fluxes: &[Vec<f32>],
    (hydrogen, mean): (&[f32], &[f32]),
    voxel_depth: f32,
    out: &mut [f32],
) {
    let n = stars[0].octants[0].n;
    out.par_iter_mut().enumerate().for_each(|(i, rate)| {
        *rate = stars
            .iter()
            .enumerate()
            .filter(|&(t, _)| t != s)
            .map(|(t, star)| {
                let depth = voxel_depth * hydrogen[i] * path_across(star.offset(n, i));
                fluxes[t][i] * absorbed_per_depth(depth * mean[i])
            })
            .sum();
    });
}

/// The attenuated flux over the unattenuated, summed over the stars.
fn survival(stars: &[StarSweep], fluxes: &[Vec<f32>], units: &Units, n: usize) -> Result<Vec<f32>> {
    let mut out = crate::sys::alloc::filled(n * n * n, 0.0f32, "the ionizing flux")?;
    out.par_iter_mut().enumerate().for_each(|(i, p)| {
        let (mut reached, mut free) = (0.0f32, 0.0f32);
        for (s, star) in stars.iter().enumerate() {
            reached += fluxes[s][i];
            free += units.strengths[s] / distance(star.offset(n, i)).powi(2);
        }
        *p = if free > 0.0 { (reached / free).min(1.0) } else { 0.0 };
    });
    Ok(out)
}

/// The light of one voxel of density `rho` in ionization state (`neutral`, `survival`): rgb from
/// hydrogen's, oxygen's and sulfur's colours, the neutral density in alpha. In units of the
/// emission of fully ionized gas at rho = 1:
///
/// - H-alpha, a recombination line: `x^2 rho_H^2 alpha_B(T) / alpha_B(1e4 K)` (emissivity
///   n_e n_p alpha_Halpha^eff, with alpha_Halpha^eff a fixed 0.45 of alpha_B: Osterbrock & Ferland
///   2006, Table 4.2, at 1e4 K), over the whole ionized volume.
/// - [O III]: `x rho_H rho_O P`, with P the fraction of the stars' flux that survives to the voxel:
///   O++ needs photons above 35.1 eV, and those are taken to be used up as the 13.6 eV ones are
///   (one band for both; a documented approximation, not a second transfer). It fills the inner
///   zone and fades toward the front, where P goes to 0.
/// - [S II] (and [N II]): `x rho_H rho_S (1 - P)`: S+ lives where the ionizing photons are nearly
///   used up, in the partly ionized layer at the front.
///
/// `temperature_scale` is `alpha_B(T) / alpha_B(1e4 K)`. `shaders/photoionization.wgsl`'s `emit`
/// is its twin.
#[inline]
pub fn emit(
    rho: [f32; 4],
    neutral: f32,
    survival: f32,
    colours: [Vec3; 3],
    temperature_scale: f32,
) -> [f32; 4] {
    let x = 1.0 - neutral;
    let h = rho[channel::HYDROGEN].max(0.0);
    let h_alpha = x * x * h * h * temperature_scale;
    let oxygen = x * h * rho[channel::OXYGEN].max(0.0) * survival;
    let sulfur = x * h * rho[channel::SULFUR].max(0.0) * (1.0 - survival);
    let light = colours[0] * h_alpha + colours[1] * oxygen + colours[2] * sulfur;
    [light.x, light.y, light.z, rho[channel::NEUTRAL]]
}

/// The emission volume of `density` by the physical model.
pub fn bake(
    density: &Density,
    params: &EmissionParams,
    progress: &dyn Progress,
) -> Result<crate::grid::Emission> {
    let ionization = ionize(density, params, progress)?;
    Ok(crate::grid::Emission(emission(density, &ionization, params)?))
}

/// The emission volume of `density` in the ionization state `ionization`.
pub fn emission(density: &Density, ionization: &Ionization, params: &EmissionParams) -> Result<Volume> {
    let colours = params.element_colours();
    let scale = temperature_scale(&params.physical);
    let mut out = Volume::try_zeroed(density.0.size())?;
    out.voxels_mut()
        .par_iter_mut()
        .zip(density.0.voxels().par_iter())
        .zip(ionization.neutral.par_iter().zip(ionization.survival.par_iter()))
        .for_each(|((voxel, &rho), (&y, &p))| *voxel = emit(rho, y, p, colours, scale));
    Ok(out)
}

/// alpha_B(T) / alpha_B(1e4 K): how the recombination lines brighten in cooler gas.
pub fn temperature_scale(params: &PhysicalParams) -> f32 {
    (params.recombination() / crate::params::case_b_recombination(1e4)) as f32
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::Silent;
    use crate::bake::uniform;
    use crate::params::{Model, Star, front_radius, stromgren_radius};

    /// The physical bake's parameters for stars at `stars`, in a cube of `side` pc, gas of `n0`,
    /// each star giving `q` photons per second.
    fn physical(stars: &[Vec3], side: f64, n0: f64, q: f64, age: Option<f64>) -> EmissionParams {
        EmissionParams {
            stars: stars.iter().map(|&p| Star::at(p)).collect(),
            model: Model::Physical,
            physical: PhysicalParams {
                cube_size_pc: side,
                hydrogen_density: n0,
                ionizing_photons: vec![q],
                temperature: 1e4,
                age,
            },
            ..EmissionParams::default()
        }
    }

    /// Pure hydrogen at rho_H = 1.
    fn hydrogen(size: usize) -> Density {
        uniform(size, [1.0, 0.0, 0.0, 0.0])
    }

    /// The mean over 400 directions of the distance from `centre` (cube coordinates) where the
    /// ionized fraction first falls to one half, in cube units, sampled every quarter voxel.
    fn front_over_directions(ionization: &Ionization, centre: Vec3) -> f32 {
        let n = ionization.size;
        let volume = Volume::try_zeroed(n).unwrap();
        let ionized: Vec<f32> = ionization.neutral.iter().map(|y| 1.0 - y).collect();
        let count = 400;
        let step = 0.25 * 2.0 / n as f32;
        let mut sum = 0.0;
        for k in 0..count {
            // A Fibonacci lattice on the sphere.
            let z = 1.0 - (k as f32 + 0.5) * 2.0 / count as f32;
            let phi = k as f32 * std::f32::consts::PI * (3.0 - 5f32.sqrt());
            let s = (1.0 - z * z).sqrt();
            let dir = Vec3::new(s * phi.cos(), s * phi.sin(), z);
            let mut previous = (0.0, 1.0);
            let mut t = step;
            loop {
                let x = volume.sample_field(&ionized, centre + dir * t);
                if x < 0.5 {
                    let (t0, x0) = previous;
                    sum += t0 + (t - t0) * (x0 - 0.5) / (x0 - x);
                    break;
                }
                previous = (t, x);
                t += step;
                assert!(t < 1.0, "no front in direction {dir}");
            }
        }
        sum / count as f32
    }

    #[test]
    fn a_voxel_at_equilibrium_balances_ionization_and_recombination() {
        for (hydrogen, depth, flux, others) in [
            (1.0, 0.01, 1e3, 0.0),
            (0.3, 5.0, 2.0, 0.1),
            (1.0, 40.0, 1e-3, 0.0),
            (2.0, 1.0, 1e6, 3.0),
            (0.5, 0.0, 0.7, 0.0),
        ] {
            let cell = Cell { hydrogen, depth, flux, others };
            let (y, mean) = cell.step(1.0, f32::INFINITY);
            assert_eq!(y, mean);
            let ionizing = y * cell.rate(y);
            let recombining = hydrogen * (1.0 - y) * (1.0 - y);
            assert!(
                (ionizing - recombining).abs() <= 1e-4 * ionizing.max(recombining),
                "{cell:?}: y = {y}, {ionizing} vs {recombining}"
            );
        }
        // No light: neutral. No gas: as the light leaves it.
        assert_eq!(
            Cell { hydrogen: 1.0, depth: 1.0, flux: 0.0, others: 0.0 }.step(1.0, f32::INFINITY).0,
            1.0
        );
    }

    #[test]
    fn a_short_step_follows_the_rate_equation() {
        let cell = Cell { hydrogen: 0.8, depth: 2.0, flux: 3.0, others: 0.2 };
        for start in [1.0, 0.6, 0.05] {
            let dt = 1e-3;
            let (end, _) = cell.step(start, dt);
            let slope = -cell.rate(start) * start + cell.hydrogen * (1.0 - start) * (1.0 - start);
            let expected = start + slope * dt;
            assert!((end - expected).abs() < 1e-5, "from {start}: {end} vs {expected}");
        }
        // A step of zero changes nothing; a long one reaches the equilibrium.
        assert_eq!(cell.step(0.4, 0.0).0, 0.4);
        let (equilibrium, _) = cell.step(1.0, f32::INFINITY);
        assert!((cell.step(1.0, 1e4).0 - equilibrium).abs() < 1e-5);
    }

    #[test]
    fn the_stromgren_sphere_has_its_analytic_radius() {
        // A 10 pc cube: three (Q, N0) giving R_S from 0.34 to 0.79 of the half-side.
        let side = 10.0;
        for size in [64, 128] {
            let density = hydrogen(size);
            for (q, n0) in [(1.5e48, 100.0), (5.6e48, 100.0), (5e48, 50.0)] {
                let params = physical(&[Vec3::ZERO], side, n0, q, None);
                let ionization = ionize(&density, &params, &Silent).unwrap();
                let measured = front_over_directions(&ionization, Vec3::ZERO) as f64 * side / 2.0;
                let analytic = stromgren_radius(q, n0, 1e4) / PARSEC_CM;
                let error = measured / analytic - 1.0;
                eprintln!(
                    "Stromgren {size}^3, Q {q:e}, N0 {n0}: {measured:.3} pc vs {analytic:.3} pc ({:+.2} %)",
                    100.0 * error
                );
                assert!((0.3..0.8).contains(&(analytic / (side / 2.0))));
                assert!(error.abs() < 0.05, "{size}^3, Q {q:e}, N0 {n0}: {measured} pc vs {analytic} pc");
            }
        }
    }

    /// RT06 Test 1: n = 1e-3 cm^-3, Q = 5e48 /s, T = 1e4 K, the source at a corner of a 6.6 kpc box.
    fn rt06(size: usize, age: Option<f64>) -> (Ionization, EmissionParams) {
        let params = physical(&[Vec3::splat(-1.0)], 6600.0, 1e-3, 5e48, age);
        (ionize(&hydrogen(size), &params, &Silent).unwrap(), params)
    }

    /// Where x = 1/2 along the voxel row (i, 0, 0) from the corner, in parsecs from it.
    fn front_along_axis(ionization: &Ionization, side: f64) -> f64 {
        let n = ionization.size;
        let h = side / n as f64;
        let distance = |i: usize| h * ((i as f64 + 0.5).powi(2) + 0.5).sqrt();
        let x = |i: usize| ionization.ionized(i) as f64;
        let i = (1..n).find(|&i| x(i) < 0.5).expect("a front inside the box");
        distance(i - 1) + (distance(i) - distance(i - 1)) * (x(i - 1) - 0.5) / (x(i - 1) - x(i))
    }

    /// The same model along one ray, integrated in double precision in steps of R_S / 200 000: where
    /// x = 1/2 at equilibrium, in parsecs from a star of `q` photons per second in uniform gas of
    /// `n0`. The reference the grid converges to (the sharp-front R_S ignores the front's width
    /// and the neutral atoms left inside).
    fn front_on_one_ray(q: f64, n0: f64) -> f64 {
        let alpha = crate::params::case_b_recombination(1e4);
        let recombining = n0 * alpha;
        let dr = stromgren_radius(q, n0, 1e4) / 2e5;
        let (mut r, mut tau) = (dr, 0.0f64);
        loop {
            let rate = HYDROGEN_CROSS_SECTION * q / (4.0 * std::f64::consts::PI * r * r) * (-tau).exp();
            // y rate = n alpha (1 - y)^2, the smaller root.
            let b = 2.0 * recombining + rate;
            let y = (b - (b * b - 4.0 * recombining * recombining).sqrt()) / (2.0 * recombining);
            if y > 0.5 {
                return r / PARSEC_CM;
            }
            tau += n0 * HYDROGEN_CROSS_SECTION * y * dr;
            r += dr;
        }
    }

    #[test]
    fn rt06_test_1_reaches_its_stromgren_radius_and_conserves_photons() {
        let (ionization, params) = rt06(128, None);
        let analytic = stromgren_radius(5e48, 1e-3, 1e4) / PARSEC_CM;
        // The radius of the octant of sphere whose volume is the ionized volume, sum of x V.
        let h = 6600.0f64 / 128.0;
        let ionized: f64 =
            (0..ionization.neutral.len()).map(|i| ionization.ionized(i) as f64).sum::<f64>() * h.powi(3);
        let radius = (6.0 * ionized / std::f64::consts::PI).cbrt();
        eprintln!(
            "RT06 equilibrium: ionized-volume radius {radius:.0} pc vs R_S {analytic:.0} pc ({:+.2} %)",
            100.0 * (radius / analytic - 1.0)
        );
        assert!((radius / analytic - 1.0).abs() < 0.05, "{radius} pc vs {analytic} pc");
        // Where x = 1/2 along the axis, against the same equations along one ray.
        let measured = front_along_axis(&ionization, 6600.0);
        let reference = front_on_one_ray(5e48, 1e-3);
        eprintln!(
            "RT06 equilibrium: x = 1/2 along the axis at {measured:.0} pc; on one ray {reference:.0} pc ({:+.2} %); R_S {analytic:.0} pc",
            100.0 * (measured / reference - 1.0)
        );
        assert!((measured / reference - 1.0).abs() < 0.01, "{measured} pc vs {reference} pc");
        // Recombinations in the box: sum of n_H^2 x^2 alpha_B V. The box holds one octant of the
        // sphere around the corner source, so they must match Q / 8.
        let h = h * PARSEC_CM;
        let per_voxel = 1e-3 * 1e-3 * params.physical.recombination() * h * h * h;
        let squares: f64 =
            (0..ionization.neutral.len()).map(|i| (ionization.ionized(i) as f64).powi(2)).sum();
        let ratio = squares * per_voxel / (5e48 / 8.0);
        eprintln!("RT06 equilibrium: recombinations / (Q / 8) = {ratio:.4}");
        assert!((ratio - 1.0).abs() < 0.05, "{ratio}");
    }

    #[test]
    fn rt06_test_1_front_expands_as_the_analytic_one() {
        for (age, bound) in [(10.0, 0.10), (30.0, 0.05), (100.0, 0.05), (200.0, 0.05), (500.0, 0.05)] {
            let (ionization, _) = rt06(64, Some(age));
            let analytic = front_radius(5e48, 1e-3, 1e4, age * MEGAYEAR_S) / PARSEC_CM;
            let measured = front_along_axis(&ionization, 6600.0);
            let error = measured / analytic - 1.0;
            eprintln!(
                "RT06 at {age} Myr: front {measured:.0} pc vs {analytic:.0} pc ({:+.2} %)",
                100.0 * error
            );
            assert!(error.abs() < bound, "{age} Myr: {measured} pc vs {analytic} pc");
        }
    }

    #[test]
    fn the_front_converges_as_the_grid_is_refined() {
        // The Strömgren sphere around a central O7 V star in 100 cm^-3 gas, in a 10 pc cube: the
        // front averaged over directions against the same equations along one ray.
        let reference = front_on_one_ray(5.6e48, 100.0);
        let errors: Vec<f64> = [32, 64, 128]
            .iter()
            .map(|&n| {
                let params = physical(&[Vec3::ZERO], 10.0, 100.0, 5.6e48, None);
                let ionization = ionize(&hydrogen(n), &params, &Silent).unwrap();
                (front_over_directions(&ionization, Vec3::ZERO) as f64 * 5.0 / reference - 1.0).abs()
            })
            .collect();
        eprintln!("front error over directions at 32^3, 64^3, 128^3: {errors:?}");
        assert!(errors[2] < errors[1] && errors[1] < errors[0], "{errors:?}");
    }

    #[test]
    fn a_dense_clump_casts_a_neutral_shadow() {
        // RT06 Test 3's densities: ambient 2e-4 cm^-3, a clump 200 times denser of radius 0.8 kpc,
        // in a 6.6 kpc box; the star on the box's -x face, whose R_S in the ambient gas is
        // three times the box.
        let n = 64;
        let clump = Vec3::new(0.0, 0.0, 0.0);
        let radius = 0.8 / 3.3;
        let mut voxels = vec![[1.0f32, 0.0, 0.0, 0.0]; n * n * n];
        let grid = Volume::try_zeroed(n).unwrap();
        for (i, v) in voxels.iter_mut().enumerate() {
            if grid.centre(i % n, i / n % n, i / (n * n)).distance(clump) < radius {
                v[0] = 200.0;
            }
        }
        let density = Density(Volume::from_voxels(n, voxels).unwrap());
        let params = physical(&[Vec3::new(-1.0, 0.0, 0.0)], 6600.0, 2e-4, 5e48, None);
        let ionization = ionize(&density, &params, &Silent).unwrap();
        let ionized: Vec<f32> = (0..n * n * n).map(|i| ionization.ionized(i)).collect();
        let at = |p: Vec3| grid.sample_field(&ionized, p);
        for x in [0.4, 0.6, 0.8, 0.95] {
            let behind = at(Vec3::new(x, 0.0, 0.0));
            let beside = at(Vec3::new(x, 0.6, 0.0));
            eprintln!("shadow at x = {x}: x_H = {behind:.4} behind, {beside:.4} beside");
            assert!(behind < 0.1, "behind the clump at {x}: {behind}");
            assert!(beside > 0.9, "beside the clump at {x}: {beside}");
        }
    }

    #[test]
    fn two_stars_in_one_place_are_one_star_of_twice_the_rate() {
        let density = uniform(24, [0.7, 0.0, 0.0, 0.0]);
        let p = Vec3::new(0.1, -0.2, 0.05);
        let one = ionize(&density, &physical(&[p], 10.0, 100.0, 2e48, None), &Silent).unwrap();
        let two = ionize(&density, &physical(&[p, p], 10.0, 100.0, 1e48, None), &Silent).unwrap();
        assert!(two.rounds > 1);
        let worst = one.neutral.iter().zip(&two.neutral).map(|(a, b)| (a - b).abs()).fold(0.0, f32::max);
        let ionized = |v: &[f32]| v.iter().map(|y| f64::from(1.0 - y)).sum::<f64>();
        let (alone, pair) = (ionized(&one.neutral), ionized(&two.neutral));
        eprintln!(
            "two stars in one place: {} rounds, ionized volume {pair:.1} voxels against {alone:.1}, largest difference {worst:.2e}",
            two.rounds
        );
        // The rounds stop once no voxel's neutral density moves by 1e-3 N0 (0.0014 in y here);
        // the shared front is still settling then, by a few times that.
        assert!(worst < 2e-2, "{worst}");
        assert!((pair / alone - 1.0).abs() < 2e-3, "{pair} vs {alone}");
    }

    #[test]
    fn the_same_bits_on_one_thread_and_on_three() {
        let params = crate::GasParams { size: 16, seed: 4, ..crate::GasParams::default() };
        let density = crate::generate(&params, &Silent).unwrap();
        let bake =
            physical(&[Vec3::new(0.2, 0.0, -0.1), Vec3::new(-0.5, 0.3, 0.2)], 16.0, 100.0, 5e48, Some(0.01));
        crate::sys::same_on_one_thread_and_three(|| ionize(&density, &bake, &Silent).unwrap());
    }

    #[test]
    fn the_lines_come_from_their_zones() {
        let rho = [0.5, 0.4, 0.3, 0.2];
        let colours = [Vec3::X, Vec3::Y, Vec3::Z];
        // Fully ionized, all the light left: H-alpha and [O III], no [S II].
        let [h, o, s, a] = emit(rho, 0.0, 1.0, colours, 1.0);
        assert_eq!((h, o, s, a), (0.25, 0.2, 0.0, 0.2));
        // At the front the light is used up: [S II] instead of [O III].
        let [h, o, s, _] = emit(rho, 0.5, 0.0, colours, 1.0);
        assert_eq!((h, o, s), (0.0625, 0.0, 0.075));
        // Neutral gas is dark.
        assert_eq!(&emit(rho, 1.0, 0.3, colours, 1.0)[..3], &[0.0; 3]);
    }
}

//! The bake for volumes too large to hold whole. The gas is made slice by slice
//! ([`DensitySlices`]) and never kept: the bake holds each voxel's opacity and its smallest
//! scaled depth while the stars are swept (8 bytes a voxel, half a density volume), then the
//! depth alone (4 bytes), and makes the emission slice by slice when asked, from the gas made
//! again. Bit for bit what [`super::bake`] makes from [`crate::generate`]'s density.

use rayon::prelude::*;

use super::opacity::kappa;
use super::{check_star, sweep};
use crate::error::{Error, Result};
use crate::gas::{DensitySlices, SliceScratch};
use crate::grid::{EMPTY_RANGES, Ranges, Volume, merge_ranges, slice_ranges};
use crate::params::{BakeMethod, EmissionParams, Model};
use crate::sys::alloc;
use crate::sys::progress::{Progress, Stage};

/// A baked nebula whose emission is made slice by slice.
#[derive(Debug)]
pub struct StreamedBake {
    density: DensitySlices,
    params: EmissionParams,
    /// Per voxel in storage order, the smallest scaled depth toward the stars.
    depths: Vec<f32>,
}

impl StreamedBake {
    /// Sweeps every star through the gas of `density`. The bake must be the thesis model's, by
    /// the sweep: the physical model and the exact bake read the density whole.
    pub fn new(density: DensitySlices, params: &EmissionParams, progress: &dyn Progress) -> Result<Self> {
        params.validate()?;
        if params.model == Model::Physical {
            return Err(Error::invalid("model", "thesis to bake slice by slice", "physical"));
        }
        if params.method == BakeMethod::Exact {
            return Err(Error::invalid("bake", "sweep to bake slice by slice", "exact"));
        }
        for star in &params.stars {
            check_star(star.position)?;
        }
        let n = density.size();
        let area = n * n;
        progress.start(Stage::Bake, (n * (params.stars.len() + 1)) as u64);
        let mut kappas = alloc::filled(area * n, 0.0f32, "the opacities")?;
        kappas.par_chunks_mut(area).enumerate().for_each_init(
            || (SliceScratch::default(), vec![[0.0f32; 4]; area]),
            |(scratch, rho), (z, out)| {
                density.slice(z, rho, scratch);
                for (k, &rho) in out.iter_mut().zip(rho.iter()) {
                    *k = kappa(rho);
                }
                progress.advance(1);
            },
        );
        let mut depths = alloc::filled(area * n, f32::INFINITY, "the optical depths")?;
        let mut slices: Vec<&mut [f32]> = depths.chunks_mut(area).collect();
        let kappa_at = |x: usize, y: usize, z: usize| kappas[x + n * (y + n * z)];
        for star in &params.stars {
            let rho = Volume::sample_slices(n, star.position, |z| {
                let mut pair = vec![[0.0f32; 4]; 2 * area];
                let mut scratch = SliceScratch::default();
                let (lower, upper) = pair.split_at_mut(area);
                density.slice(z, lower, &mut scratch);
                density.slice(z + 1, upper, &mut scratch);
                pair
            });
            let kappa_star = kappa(rho.to_array());
            sweep::fold_depths(n, star.position, &kappa_at, kappa_star, star.reach, &mut slices, progress);
        }
        drop(slices);
        progress.finish();
        Ok(StreamedBake { density, params: params.clone(), depths })
    }

    /// Voxels per side.
    pub fn size(&self) -> usize {
        self.density.size()
    }

    /// The bake's parameters.
    pub fn params(&self) -> &EmissionParams {
        &self.params
    }

    /// Slice z of the emission (n^2 voxels) into `out`.
    pub fn slice(&self, z: usize, out: &mut [[f32; 4]], scratch: &mut SliceScratch) {
        let area = self.size() * self.size();
        self.emission_slice(&self.depths[z * area..(z + 1) * area], z, out, scratch);
    }

    /// Slice z of the emission, made from slice z of the gas and its depths, into `out`.
    fn emission_slice(&self, depths: &[f32], z: usize, out: &mut [[f32; 4]], scratch: &mut SliceScratch) {
        self.density.slice(z, out, scratch);
        super::emit_slice(out, depths, &self.params);
    }

    /// Per-channel minimum and maximum of the emission, as [`Volume::channel_range`] gives them
    /// for the baked volume (min and max are exact in any order).
    pub fn channel_range(&self, progress: &dyn Progress) -> Ranges {
        let area = self.size() * self.size();
        progress.start(Stage::Prepare, 2 * self.size() as u64);
        self.depths
            .par_chunks(area)
            .enumerate()
            .map_init(
                || (SliceScratch::default(), vec![[0.0f32; 4]; area]),
                |(scratch, slice), (z, depths)| {
                    self.emission_slice(depths, z, slice, scratch);
                    progress.advance(1);
                    slice_ranges(slice)
                },
            )
            .reduce(|| EMPTY_RANGES, merge_ranges)
    }

    /// Makes every slice of the emission once more, in parallel, and hands slice z to
    /// `write(outputs[z], slice)`; each slice's depths are released once it is made, so the
    /// bake's memory falls as the outputs fill. Progress goes on from [`StreamedBake::channel_range`]'s
    /// (the two are the caster's copy being prepared).
    pub fn drain<T: Send>(
        mut self,
        outputs: impl IndexedParallelIterator<Item = T>,
        write: impl Fn(T, &[[f32; 4]]) + Sync,
        progress: &dyn Progress,
    ) {
        let n = self.size();
        let area = n * n;
        let mut depths = std::mem::take(&mut self.depths);
        outputs.zip(depths.par_chunks_mut(area)).enumerate().for_each_init(
            || (SliceScratch::default(), vec![[0.0f32; 4]; area]),
            |(scratch, slice), (z, (output, depths))| {
                self.emission_slice(depths, z, slice, scratch);
                alloc::release(depths);
                write(output, slice);
                progress.advance(1);
            },
        );
        progress.finish();
    }

    /// The whole emission volume, for checking against [`super::bake`] (small sizes).
    pub fn to_emission(&self) -> Result<crate::grid::Emission> {
        let n = self.size();
        let mut volume = Volume::try_zeroed(n)?;
        volume
            .voxels_mut()
            .par_chunks_mut(n * n)
            .zip(self.depths.par_chunks(n * n))
            .enumerate()
            .for_each_init(SliceScratch::default, |scratch, (z, (slice, depths))| {
                self.emission_slice(depths, z, slice, scratch)
            });
        Ok(crate::grid::Emission(volume))
    }
}

#[cfg(test)]
mod tests {
    use glam::Vec3;

    use super::*;
    use crate::params::Star;
    use crate::{GasParams, Silent};

    /// The streamed bake against the whole one, bit for bit, for gas and stars of every kind.
    #[test]
    fn the_same_bits_as_the_whole_volume_bake() {
        let cases = [
            (GasParams { size: 24, seed: 4, ..GasParams::default() }, vec![Vec3::ZERO]),
            (
                GasParams { size: 19, seed: 7, coupling: 0.6, contrast: 2.0, ..GasParams::default() },
                vec![Vec3::new(0.31, -0.42, 0.17), Vec3::new(-0.9, 0.95, 0.99)],
            ),
            (GasParams { size: 16, seed: 1, ..GasParams::default() }, vec![Vec3::new(2.5, 0.1, -3.0)]),
            (
                GasParams { size: 17, seed: 2, ..GasParams::default() },
                vec![Vec3::new(0.2, 0.1, -1.0 + 0.4 / 17.0)],
            ),
        ];
        for (gas, stars) in cases {
            let params = EmissionParams {
                stars: stars
                    .iter()
                    .enumerate()
                    .map(|(i, &p)| Star { position: p, reach: 1.0 + i as f32 * 0.5 })
                    .collect(),
                ..EmissionParams::default()
            };
            let whole = crate::bake(&crate::generate(&gas, &Silent).unwrap(), &params, &Silent).unwrap();
            let streamed =
                StreamedBake::new(DensitySlices::new(&gas, &Silent).unwrap(), &params, &Silent).unwrap();
            assert_eq!(streamed.channel_range(&Silent), whole.0.channel_range(), "{gas:?}");
            let same = streamed
                .to_emission()
                .unwrap()
                .0
                .voxels()
                .iter()
                .zip(whole.0.voxels())
                .all(|(a, b)| a.map(f32::to_bits) == b.map(f32::to_bits));
            assert!(same, "{gas:?} {stars:?}");
            let mut drained = vec![[0.0f32; 4]; gas.size.pow(3)];
            let area = gas.size.pow(2);
            streamed.drain(drained.par_chunks_mut(area), |out, slice| out.copy_from_slice(slice), &Silent);
            assert!(drained == whole.0.voxels(), "{gas:?}");
        }
    }

    #[test]
    fn what_needs_the_density_whole_is_refused() {
        let gas = GasParams { size: 16, ..GasParams::default() };
        let warped = GasParams { warp: 0.2, ..gas.clone() };
        assert!(DensitySlices::new(&warped, &Silent).is_err());
        for params in [
            EmissionParams { model: Model::Physical, ..EmissionParams::default() },
            EmissionParams { method: BakeMethod::Exact, ..EmissionParams::default() },
            EmissionParams {
                stars: vec![Star { position: Vec3::new(f32::NAN, 0.0, 0.0), reach: 1.0 }],
                ..EmissionParams::default()
            },
        ] {
            let error = StreamedBake::new(DensitySlices::new(&gas, &Silent).unwrap(), &params, &Silent).err();
            assert!(error.is_some(), "{params:?}");
        }
    }

    #[test]
    fn the_same_bits_on_one_thread_and_on_three() {
        let gas = GasParams { size: 16, seed: 9, ..GasParams::default() };
        let params = EmissionParams::default();
        crate::sys::same_on_one_thread_and_three(|| {
            let bake =
                StreamedBake::new(DensitySlices::new(&gas, &Silent).unwrap(), &params, &Silent).unwrap();
            bake.to_emission().unwrap().0.voxels().to_vec()
        });
    }
}

//! Where a nebula's light comes from (gas generated or read, or an emission volume read), how it is
//! lit (the bake's parameters and the stars still to place from the gas), and the policy that
//! follows from it: whether the volumes stream by slice, and what the job holds at its peak.

use std::path::{Path, PathBuf};
use std::sync::Arc;

use crate::bake::photoionization::Ionization;
use crate::error::{Error, Result};
use crate::grid::{Density, Emission};
use crate::io::nrrd;
use crate::memory::{self, Peak};
use crate::params::colour::LineColours;
use crate::params::{BakeMethod, EmissionParams, GasParams, Model, Star, StarPlacement};
use crate::render::light::{CpuLight, Light};
use crate::sys::progress::{Progress, timed};

/// Volumes are streamed by slice where holding them whole would take more than this (1 GiB):
/// above about 310^3. Below, holding them is faster (the noise is evaluated once, not four times).
pub const STREAM_ABOVE: u64 = 1 << 30;

/// The reach of a placed cluster's companions: fainter than its main star.
const COMPANION_REACH: f32 = 0.5;

/// How the gas is lit: the bake's parameters, how many stars are still to be placed from the gas
/// (`--star auto:N`; they go first), and whether the volumes stream even where they would fit.
#[derive(Debug, Clone)]
pub struct Lighting {
    pub emission: EmissionParams,
    pub auto_stars: usize,
    /// `--low-memory`: stream the volumes by slice even where they would fit whole.
    pub low_memory: bool,
}

impl Lighting {
    /// The lighting a preset gives: its bands, and its star placed from the gas or at the centre.
    pub fn of_preset(preset: crate::params::Preset) -> Lighting {
        let mut emission = preset.emission_params();
        let auto_stars = match preset.star() {
            StarPlacement::Auto => {
                emission.stars.clear();
                1
            }
            StarPlacement::At(position) => {
                emission.stars = vec![Star::at(position)];
                0
            }
        };
        Lighting { emission, auto_stars, low_memory: false }
    }

    /// The bake's parameters with the stars placed, where some are left to the program: they go
    /// first.
    pub fn place(mut self, density: &Density, progress: &dyn Progress) -> EmissionParams {
        if self.auto_stars > 0 {
            let placed = timed(progress, "place", || placed_stars(density, self.auto_stars));
            for s in &placed {
                progress.note("star", format!("{},{},{} (auto)", s.position.x, s.position.y, s.position.z));
            }
            self.emission.stars.splice(0..0, placed);
        }
        self.emission
    }

    /// What baking this holds at its peak, by its model.
    pub fn peak(&self) -> Peak {
        match self.emission.model {
            Model::Physical => Peak::Ionizing(self.emission.stars.len() + self.auto_stars),
            Model::Thesis => Peak::TwoVolumes,
        }
    }
}

/// The stars `auto` (or `auto:N`) places: the one from the gas at reach 1, its companions at
/// reach 0.5.
pub fn placed_stars(density: &Density, count: usize) -> Vec<Star> {
    crate::bake::placement::auto_cluster(density, count)
        .into_iter()
        .enumerate()
        .map(|(k, position)| Star { position, reach: if k == 0 { 1.0 } else { COMPANION_REACH } })
        .collect()
}

/// Where a nebula's light comes from.
#[derive(Debug)]
pub enum Source {
    /// Gas generated from its parameters.
    Generate { gas: GasParams, lighting: Lighting },
    /// A density volume read from an NRRD file (`--density`), of `size`^3 voxels.
    Density { path: PathBuf, size: usize, lighting: Lighting },
    /// An emission volume read from an NRRD file (`--emission`), of `size`^3 voxels.
    Emission { path: PathBuf, size: usize },
    /// A density already made, to be baked again (as an animation moves its stars, or the viewer
    /// its lights).
    Made { density: Arc<Density>, lighting: Lighting },
}

/// Whether a reason to hold the volumes whole applies, the reason, and what would stream.
pub type Unstreamable = (bool, &'static str, &'static str);

/// Whether a job streams: refused, naming why, where `--low-memory` asks but a reason in
/// `why_not` applies; otherwise where it asks, or `large()`.
pub fn streams_unless(
    why_not: &[Unstreamable],
    low_memory: bool,
    large: impl FnOnce() -> bool,
) -> Result<bool> {
    match why_not.iter().find(|(applies, _, _)| *applies) {
        Some((_, why, instead)) if low_memory => {
            Err(Error::refused(format!("--low-memory: cannot stream with {why}; expected {instead}")))
        }
        Some(_) => Ok(false),
        None => Ok(low_memory || large()),
    }
}

impl Source {
    /// The gas of `gas` lit by `lighting`.
    pub fn generate(gas: GasParams, lighting: Lighting) -> Source {
        Source::Generate { gas, lighting }
    }

    /// A density file lit by `lighting`; its header is read now, for the memory estimate.
    pub fn density_file(path: &Path, lighting: Lighting) -> Result<Source> {
        let size = nrrd::read_header(path).map_err(|e| e.for_option("--density"))?.size;
        Ok(Source::Density { path: path.to_path_buf(), size, lighting })
    }

    /// An emission file; its header is read now, for the memory estimate.
    pub fn emission_file(path: &Path) -> Result<Source> {
        let size = nrrd::read_header(path).map_err(|e| e.for_option("--emission"))?.size;
        Ok(Source::Emission { path: path.to_path_buf(), size })
    }

    /// `--low-memory` for this source (refused for a volume read whole).
    pub fn low_memory(mut self, on: bool) -> Result<Self> {
        match self.lighting_mut() {
            Some(lighting) => lighting.low_memory = on,
            None if on => {
                streams_unless(&[(true, "--emission (a volume read whole)", "generated gas")], on, || false)?;
            }
            None => {}
        }
        Ok(self)
    }

    /// The generated gas's parameters, where the gas is generated.
    pub fn gas(&self) -> Option<&GasParams> {
        match self {
            Source::Generate { gas, .. } => Some(gas),
            _ => None,
        }
    }

    /// How the gas is lit, where there is gas to light.
    pub fn lighting(&self) -> Option<&Lighting> {
        match self {
            Source::Generate { lighting, .. }
            | Source::Density { lighting, .. }
            | Source::Made { lighting, .. } => Some(lighting),
            Source::Emission { .. } => None,
        }
    }

    fn lighting_mut(&mut self) -> Option<&mut Lighting> {
        match self {
            Source::Generate { lighting, .. }
            | Source::Density { lighting, .. }
            | Source::Made { lighting, .. } => Some(lighting),
            Source::Emission { .. } => None,
        }
    }

    /// Whether the light comes from the physical model, which bakes an emission volume: it has no
    /// render-time fronts.
    pub fn is_physical(&self) -> bool {
        self.lighting().is_some_and(|l| l.emission.model == Model::Physical)
    }

    /// How rendered channels become colour, where the palette does it per pixel (unknown, and so
    /// none, for a read emission volume).
    pub fn line_colours(&self) -> Option<LineColours> {
        self.lighting().and_then(|l| l.emission.line_colours())
    }

    /// Whether a render of this source streams its volumes (`bake::streamed`): where
    /// `--low-memory` asks or the volumes held whole would pass [`STREAM_ABOVE`], if the job reads
    /// the gas slice by slice. `--low-memory` on a job that cannot is refused, naming why.
    pub fn streams(&self, fronts: bool, framed: bool, on_device: bool) -> Result<bool> {
        let (gas, lighting) = match self {
            Source::Generate { gas, lighting } => (gas, lighting),
            Source::Density { lighting, .. } => {
                let why = (true, "--density (a volume read whole)", "generated gas");
                return streams_unless(&[why], lighting.low_memory, || false);
            }
            Source::Made { .. } | Source::Emission { .. } => return Ok(false),
        };
        let params = &lighting.emission;
        let needs_the_gas_whole = [
            (gas.warp > 0.0, "--warp above 0", "--warp 0 (as under --preset thesis)"),
            (lighting.auto_stars > 0, "--star auto", "stars at X,Y,Z (as under --preset thesis)"),
            (params.model == Model::Physical, "--model physical", "--model thesis"),
            (params.method == BakeMethod::Exact, "--bake exact", "--bake sweep"),
            (fronts, "--fronts above 0", "--fronts 0 (as under --preset thesis)"),
            (
                params.sculpt > 0.0 && params.model != Model::Physical,
                "--sculpt above 0",
                "--sculpt 0 (as under --preset thesis)",
            ),
            (framed, "a camera framed on the light", "--eye or --target (as under --preset thesis)"),
            (on_device, "--gpu", "the CPU caster"),
        ];
        streams_unless(&needs_the_gas_whole, lighting.low_memory, || {
            memory::job_bytes(gas.size, Peak::TwoVolumes, None).is_none_or(|b| b > STREAM_ABOVE)
        })
    }

    /// Refuses a job that prepares this source for `options` (on a device or not) and renders
    /// images of `image` pixels, where it would not fit in the memory available now: what a
    /// front end checks before any work.
    pub fn check_job(
        &self,
        options: &super::Options,
        on_device: bool,
        image: Option<(u32, u32)>,
    ) -> Result<()> {
        let streams = self.streams(options.fronts, options.framed, on_device)?;
        self.check_memory(image, options.fronts, streams)
    }

    /// Refuses the job if its volumes (and image) would not fit in the memory available now;
    /// `streams` as [`Source::streams`] says.
    pub fn check_memory(&self, image: Option<(u32, u32)>, fronts: bool, streams: bool) -> Result<()> {
        let fronts = fronts && !self.is_physical();
        let bake = self.lighting().map_or(Peak::TwoVolumes, Lighting::peak);
        let phases: &[Peak] = match (self, image.is_some()) {
            _ if streams => &[Peak::Streamed],
            (Source::Emission { .. }, true) => &[Peak::VolumeAndRenderCopy],
            (Source::Emission { .. }, false) => &[Peak::OneVolume],
            (_, true) if fronts => &[bake, Peak::DensityAndFrontsCopy],
            (_, true) => &[bake, Peak::VolumeAndRenderCopy],
            (_, false) => &[bake],
        };
        match self {
            Source::Generate { gas, .. } => {
                memory::check_fits(gas.size, phases, image, || format!("--size {}", gas.size))
            }
            Source::Density { path, size, .. } => memory::check_fits(*size, phases, image, || {
                format!("--density {} ({size}^3 voxels)", path.display())
            }),
            Source::Emission { path, size } => memory::check_fits(*size, phases, image, || {
                format!("--emission {} ({size}^3 voxels)", path.display())
            }),
            Source::Made { density, .. } => {
                let size = density.0.size();
                memory::check_fits(size, phases, image, || format!("--size {size}"))
            }
        }
    }

    /// The streamed bake of a source that [`Source::streams`].
    pub fn streamed_bake(self, progress: &dyn Progress) -> Result<crate::bake::streamed::StreamedBake> {
        let Source::Generate { gas, lighting } = self else {
            return Err(Error::refused("--low-memory: only generated gas streams"));
        };
        progress.note("volumes", "streamed slice by slice".into());
        let slices = timed(progress, "generate", || crate::gas::DensitySlices::new(&gas, progress))?;
        let params = &lighting.emission;
        timed(progress, "bake", || crate::bake::streamed::StreamedBake::new(slices, params, progress))
    }

    /// The density, generated or read, and the bake's parameters with the stars placed from it
    /// (`--star auto`). `None` for a read emission volume, which has no density.
    pub fn density(self, progress: &dyn Progress) -> Result<Option<(Arc<Density>, EmissionParams)>> {
        let (density, lighting) = match self {
            Source::Emission { .. } => return Ok(None),
            Source::Density { path, lighting, .. } => {
                let density = timed(progress, "read", || nrrd::load_density(path, progress));
                (Arc::new(density.map_err(|e| e.for_option("--density"))?), lighting)
            }
            Source::Generate { gas, lighting } => {
                (Arc::new(timed(progress, "generate", || crate::gas::generate(&gas, progress))?), lighting)
            }
            Source::Made { density, lighting } => (density, lighting),
        };
        let params = lighting.place(&density, progress);
        Ok(Some((density, params)))
    }

    /// Hydrogen's ionization state by the physical model, whatever the lighting's model says.
    pub fn ionization(mut self, progress: &dyn Progress) -> Result<Ionization> {
        if let Some(lighting) = self.lighting_mut() {
            lighting.emission.model = Model::Physical;
        }
        let Some((density, params)) = self.density(progress)? else {
            return Err(Error::refused("--emission: an emission volume has no gas to ionize"));
        };
        timed(progress, "bake", || crate::bake::photoionization::ionize(&density, &params, progress))
    }

    /// The emission volume (baked, or read), and the bake's parameters with the stars as placed
    /// (none for a read emission volume).
    pub fn emission(self, progress: &dyn Progress) -> Result<(Emission, Option<EmissionParams>)> {
        match self.light(progress, false)? {
            (Light::Baked(emission), params) => Ok((emission, params)),
            (Light::Fronts { .. }, _) => unreachable!("asked for the baked light"),
        }
    }

    /// The light and the bake's parameters with the stars as placed (none for a read emission
    /// volume), without the caster's copy; with `fronts` (where there is a density) only the
    /// depths are baked, and the caster applies the bands itself.
    pub fn light(self, progress: &dyn Progress, fronts: bool) -> Result<(CpuLight, Option<EmissionParams>)> {
        if let Source::Emission { path, .. } = self {
            let emission = timed(progress, "read", || nrrd::load_emission(path, progress))
                .map_err(|e| e.for_option("--emission"))?;
            return Ok((Light::Baked(emission), None));
        }
        let (mut density, params) = self.density(progress)?.expect("only an emission file has no density");
        if params.sculpt > 0.0 && params.model != Model::Physical {
            // The depths through the gas as generated; the gas then shaped by them.
            let depths = crate::bake::sculpt::shape(
                Arc::make_mut(&mut density),
                &params,
                |gas| crate::bake::depths(gas, &params, progress),
                crate::render::fronts::stored_depth_cap(&crate::bake::Bands::of(&params)),
                progress,
            )?;
            let bands = crate::bake::Bands::of(&params);
            let light = if fronts {
                Light::Fronts { density, depths, bands }
            } else {
                let emission = crate::bake::emission_at_depths(&density, &depths, &params)?;
                Light::Baked(emission)
            };
            return Ok((light, Some(params)));
        }
        let light = if fronts {
            let depths = timed(progress, "bake", || crate::bake::depths(&density, &params, progress))?;
            Light::Fronts { density, depths, bands: crate::bake::Bands::of(&params) }
        } else {
            Light::Baked(timed(progress, "bake", || crate::bake::bake(&density, &params, progress))?)
        };
        Ok((light, Some(params)))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::params::Preset;

    fn thesis(size: usize, low_memory: bool) -> Source {
        let gas = GasParams { size, ..Preset::Thesis.gas() };
        let lighting = Lighting { low_memory, ..Lighting::of_preset(Preset::Thesis) };
        Source::Generate { gas, lighting }
    }

    #[test]
    fn volumes_stream_above_a_gibibyte_held_whole_or_when_asked() {
        // Two volumes of 16 bytes a voxel and the depths (36 bytes a voxel) pass 1 GiB between
        // 309^3 and 310^3.
        assert!(!thesis(309, false).streams(false, false, false).unwrap());
        assert!(thesis(310, false).streams(false, false, false).unwrap());
        assert!(thesis(64, true).streams(false, false, false).unwrap());
        // What needs the gas whole holds it, and --low-memory is then refused by name.
        for (fronts, framed, gpu) in [(true, false, false), (false, true, false), (false, false, true)] {
            assert!(!thesis(1024, false).streams(fronts, framed, gpu).unwrap());
            let refused = thesis(64, true).streams(fronts, framed, gpu).unwrap_err().to_string();
            assert!(
                refused.starts_with("--low-memory: cannot stream with ") && !refused.contains('\n'),
                "{refused}"
            );
        }
        let mut auto = thesis(1024, false);
        if let Source::Generate { lighting, .. } = &mut auto {
            lighting.auto_stars = 1;
        }
        assert!(!auto.streams(false, false, false).unwrap());
    }

    #[test]
    fn a_preset_places_its_star_or_puts_it_at_the_centre() {
        let default = Lighting::of_preset(Preset::Default);
        assert_eq!((default.emission.stars.len(), default.auto_stars), (0, 1));
        let thesis = Lighting::of_preset(Preset::Thesis);
        assert_eq!(thesis.emission.stars, vec![Star::at(crate::Vec3::ZERO)]);
        assert_eq!(thesis.auto_stars, 0);
    }
}

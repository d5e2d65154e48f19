//! A nebula made ready to render: its light baked (or read), the caster's copy of it on the CPU or
//! the GPU, its palette's colours and its stars. Every subcommand that makes pictures (stills,
//! skybox faces, animation frames) renders through [`Prepared`], from any camera.

use std::path::{Path, PathBuf};

use nebula::bake::photoionization::Ionization;
use nebula::io::nrrd;
use nebula::memory::{self, Peak};
use nebula::params::colour::LineColours;
use nebula::render::fast::{self, RenderVolume};
use nebula::{BakeMethod, Density, Emission, EmissionParams, GasParams, Model, Preset};

use crate::args::{BakeArgs, GasArgs};
use crate::config;
use crate::jobs::{Failure, check_memory, input_error, streams_unless};
use crate::report::Reporter;

/// The camera moved to frame the lit nebula, reported with the timings.
pub(crate) fn frame(framing: impl FnOnce() -> nebula::Camera, report: &Reporter) -> nebula::Camera {
    let framed = report.stage("frame", framing);
    let (e, t) = (framed.eye, framed.target);
    report.note("camera", format!("eye {},{},{} target {},{},{} (framed)", e.x, e.y, e.z, t.x, t.y, t.z));
    framed
}

/// Volumes are streamed by slice where holding them whole would take more than this (1 GiB):
/// above about 310^3. Below, holding them is faster (the noise is evaluated once, not four times).
pub(crate) const STREAM_ABOVE: u64 = 1 << 30;

/// How to bake: the parameters, and how many stars are still to be placed from the gas.
#[derive(Debug, Clone)]
pub(crate) struct Bake {
    pub params: EmissionParams,
    pub auto_stars: usize,
    /// `--low-memory`: stream the volumes by slice even where they would fit whole.
    pub low_memory: bool,
}

impl Bake {
    /// The parameters with the stars placed, where some are left to the program: they go first.
    pub fn place(mut self, density: &Density, report: &Reporter) -> EmissionParams {
        if self.auto_stars > 0 {
            let placed = report.stage("place", || placed_stars(density, self.auto_stars));
            for s in &placed {
                report.note("star", format!("{},{},{} (auto)", s.position.x, s.position.y, s.position.z));
            }
            self.params.stars.splice(0..0, placed);
        }
        self.params
    }
}

/// The stars `auto` (or `auto:N`) places: the one from the gas at reach 1, its companions at
/// reach 0.5.
pub(crate) fn placed_stars(density: &Density, count: usize) -> Vec<nebula::Star> {
    nebula::bake::placement::auto_cluster(density, count)
        .into_iter()
        .enumerate()
        .map(|(k, position)| nebula::Star { position, reach: if k == 0 { 1.0 } else { COMPANION_REACH } })
        .collect()
}

/// The reach of a placed cluster's companions: fainter than its main star.
const COMPANION_REACH: f32 = 0.5;

/// Where the emission volume comes from.
pub(crate) enum Source {
    Generate {
        gas: GasParams,
        bake: Bake,
    },
    Density {
        path: PathBuf,
        size: usize,
        bake: Bake,
    },
    Emission {
        path: PathBuf,
        size: usize,
    },
    /// A density already made, to be baked again (as an animation moves its stars).
    Made {
        density: Density,
        bake: Bake,
    },
}

impl Source {
    pub fn new(
        gas: &GasArgs,
        bake: &BakeArgs,
        preset: Preset,
        density: Option<&Path>,
        emission: Option<&Path>,
    ) -> Result<Self, Failure> {
        if let Some(path) = emission {
            let size = nrrd::read_header(path).map_err(|e| input_error("--emission", e))?.size;
            return Ok(Source::Emission { path: path.to_path_buf(), size });
        }
        let (params, auto_stars) = config::emission(bake, preset)?;
        let bake = Bake { params, auto_stars, low_memory: false };
        if let Some(path) = density {
            let size = nrrd::read_header(path).map_err(|e| input_error("--density", e))?.size;
            return Ok(Source::Density { path: path.to_path_buf(), size, bake });
        }
        Ok(Source::Generate { gas: config::gas(gas, preset)?, bake })
    }

    /// `--low-memory` for this source.
    pub fn low_memory(mut self, on: bool) -> Result<Self, Failure> {
        match &mut self {
            Source::Generate { bake, .. } | Source::Density { bake, .. } | Source::Made { bake, .. } => {
                bake.low_memory = on;
            }
            Source::Emission { .. } if on => {
                streams_unless(&[(true, "--emission (a volume read whole)", "generated gas")], on, || false)?;
            }
            Source::Emission { .. } => {}
        }
        Ok(self)
    }

    /// Whether a render of this source streams its volumes (`nebula::bake::streamed`): where
    /// `--low-memory` asks or the volumes held whole would pass [`STREAM_ABOVE`], if the job reads
    /// the gas slice by slice. `--low-memory` on a job that cannot is refused, naming why.
    pub fn streams(&self, fronts: bool, framed: bool, gpu: bool) -> Result<bool, Failure> {
        let (gas, bake) = match self {
            Source::Generate { gas, bake } => (gas, bake),
            Source::Density { bake, .. } => {
                let why = (true, "--density (a volume read whole)", "generated gas");
                return streams_unless(&[why], bake.low_memory, || false);
            }
            Source::Made { .. } | Source::Emission { .. } => return Ok(false),
        };
        let params = &bake.params;
        let needs_the_gas_whole = [
            (gas.warp > 0.0, "--warp above 0", "--warp 0 (as under --preset thesis)"),
            (bake.auto_stars > 0, "--star auto", "stars at X,Y,Z (as under --preset thesis)"),
            (params.model == Model::Physical, "--model physical", "--model thesis"),
            (params.method == BakeMethod::Exact, "--bake exact", "--bake sweep"),
            (fronts, "--fronts above 0", "--fronts 0 (as under --preset thesis)"),
            (framed, "a camera framed on the light", "--eye or --target (as under --preset thesis)"),
            (gpu, "--gpu", "the CPU caster"),
        ];
        streams_unless(&needs_the_gas_whole, bake.low_memory, || {
            memory::job_bytes(gas.size, Peak::TwoVolumes, None).is_none_or(|b| b > STREAM_ABOVE)
        })
    }

    /// The streamed bake of a source that [`Source::streams`].
    pub fn streamed_bake(self, report: &Reporter) -> Result<nebula::bake::streamed::StreamedBake, Failure> {
        let Source::Generate { gas, bake } = self else { unreachable!("only generated gas streams") };
        report.note("volumes", "streamed slice by slice".into());
        let slices = report.stage("generate", || nebula::gas::DensitySlices::new(&gas, report))?;
        let params = &bake.params;
        Ok(report.stage("bake", || nebula::bake::streamed::StreamedBake::new(slices, params, report))?)
    }

    /// Refuses the job if its volumes (and image) would not fit in the memory available now;
    /// `streams` as [`Source::streams`] says.
    pub fn check_memory(
        &self,
        image: Option<(u32, u32)>,
        fronts: bool,
        streams: bool,
    ) -> Result<(), Failure> {
        let fronts = fronts && !self.is_physical();
        let bake = match self.bake() {
            Some(bake) if bake.params.model == Model::Physical => {
                Peak::Ionizing(bake.params.stars.len() + bake.auto_stars)
            }
            _ => Peak::TwoVolumes,
        };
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
                check_memory(gas.size, phases, image, || format!("--size {}", gas.size))
            }
            Source::Density { path, size, .. } => check_memory(*size, phases, image, || {
                format!("--density {} ({size}^3 voxels)", path.display())
            }),
            Source::Emission { path, size } => check_memory(*size, phases, image, || {
                format!("--emission {} ({size}^3 voxels)", path.display())
            }),
            Source::Made { density, .. } => {
                let size = density.0.size();
                check_memory(size, phases, image, || format!("--size {size}"))
            }
        }
    }

    /// The density, generated or read, and the bake's parameters with the stars placed from it.
    /// Not for a read emission volume.
    fn density(self, report: &Reporter) -> Result<(Density, EmissionParams), Failure> {
        let (density, bake) = match self {
            Source::Emission { .. } => unreachable!("an emission volume has no density"),
            Source::Density { path, bake, .. } => {
                let density = report.stage("read", || nrrd::load_density(path, report));
                (density.map_err(|e| input_error("--density", e))?, bake)
            }
            Source::Generate { gas, bake } => {
                (report.stage("generate", || nebula::generate(&gas, report))?, bake)
            }
            Source::Made { density, bake } => (density, bake),
        };
        let bake = bake.place(&density, report);
        Ok((density, bake))
    }

    /// Hydrogen's ionization state by the physical model, whatever `--model` says.
    pub fn ionization(mut self, report: &Reporter) -> Result<Ionization, Failure> {
        if let Source::Generate { bake, .. } | Source::Density { bake, .. } | Source::Made { bake, .. } =
            &mut self
        {
            bake.params.model = Model::Physical;
        }
        let (density, bake) = self.density(report)?;
        Ok(report.stage("bake", || nebula::bake::photoionization::ionize(&density, &bake, report))?)
    }

    /// How to bake, where there is a density to bake.
    fn bake(&self) -> Option<&Bake> {
        match self {
            Source::Generate { bake, .. } | Source::Density { bake, .. } | Source::Made { bake, .. } => {
                Some(bake)
            }
            Source::Emission { .. } => None,
        }
    }

    /// Whether the light comes from the physical model, which bakes an emission volume: it has no
    /// render-time fronts.
    pub fn is_physical(&self) -> bool {
        self.bake().is_some_and(|b| b.params.model == Model::Physical)
    }

    /// How rendered channels become colour, where the palette does it per pixel (unknown, and so
    /// none, for a read emission volume).
    fn line_colours(&self) -> Option<LineColours> {
        match self {
            Source::Generate { bake, .. } | Source::Density { bake, .. } | Source::Made { bake, .. } => {
                bake.params.line_colours()
            }
            Source::Emission { .. } => None,
        }
    }

    /// The emission volume, and where its stars are (none known for a read emission volume).
    pub fn emission(self, report: &Reporter) -> Result<(Emission, Vec<nebula::Vec3>), Failure> {
        match self.light(report, false)? {
            Lit { light: Light::Baked(emission), positions, .. } => Ok((emission, positions)),
            Lit { light: Light::Fronts { .. }, .. } => unreachable!("asked for the baked light"),
        }
    }

    /// The emission volume and its stars, and with `fronts` (where there is a density) what
    /// render-time fronts need beside it.
    fn light(self, report: &Reporter, fronts: bool) -> Result<Lit, Failure> {
        let (density, bake) = match self {
            Source::Emission { path, .. } => {
                let emission = report
                    .stage("read", || nrrd::load_emission(path, report))
                    .map_err(|e| input_error("--emission", e))?;
                return Ok(Lit { light: Light::Baked(emission), positions: Vec::new(), bake: None });
            }
            source => source.density(report)?,
        };
        let positions = positions(&bake);
        let light = if fronts {
            // Only the depths: the caster applies the bands itself.
            let depths = report.stage("bake", || nebula::bake::depths(&density, &bake, report))?;
            Light::Fronts { density, depths, bands: nebula::bake::Bands::of(&bake) }
        } else {
            Light::Baked(bake_stage(&density, &bake, report)?)
        };
        Ok(Lit { light, positions, bake: Some(bake) })
    }
}

/// A baked nebula: its light, its stars, and the bake's parameters with the stars as placed
/// (none for a read emission volume).
struct Lit {
    light: Light,
    positions: Vec<nebula::Vec3>,
    bake: Option<EmissionParams>,
}

/// The light as the caster takes it: a baked emission volume, or for render-time fronts the
/// density, each voxel's depth toward the stars and the bands.
enum Light {
    Baked(Emission),
    Fronts { density: Density, depths: Vec<f32>, bands: nebula::bake::Bands },
}

impl Light {
    /// The camera moved to frame the light; the same camera either way for the same nebula.
    fn frame(&self, camera: &nebula::Camera, aspect: f32) -> nebula::Camera {
        use nebula::render::framing;
        match self {
            Light::Baked(emission) => framing::frame(emission, camera, aspect),
            Light::Fronts { density, depths, bands } => {
                framing::frame_fronts(density, depths, bands, camera, aspect)
            }
        }
    }

    /// The neutral density at a point, as the caster samples it (the emission's alpha is the
    /// density's neutral channel).
    fn opacity_at(&self, p: nebula::Vec3) -> f32 {
        match self {
            Light::Baked(emission) => emission.0.sample(p).w,
            Light::Fronts { density, .. } => density.0.sample(p).w,
        }
    }

    /// The compact copy the fast caster renders.
    fn render_volume(&self) -> nebula::Result<RenderVolume> {
        match self {
            Light::Baked(emission) => RenderVolume::new(emission),
            Light::Fronts { density, depths, bands } => RenderVolume::with_fronts(density, depths, *bands),
        }
    }
}

fn positions(params: &EmissionParams) -> Vec<nebula::Vec3> {
    params.stars.iter().map(|s| s.position).collect()
}

/// Stars drawn into a finished image: the field of `seed` and the ionizing stars, each with the
/// transmittance of the gas in front of it.
struct Stars {
    seed: u64,
    ionizing: Vec<(nebula::Vec3, f32)>,
}

impl Stars {
    fn measure(
        seed: u64,
        stars: &[nebula::Vec3],
        opacity_at: impl Fn(nebula::Vec3) -> f32,
        camera: &nebula::Camera,
        step: f32,
    ) -> Stars {
        let transmittance =
            |s| nebula::render::stars::transmittance_through(&opacity_at, camera.eye, s, step);
        let ionizing = stars.iter().map(|&s| (s, transmittance(s))).collect();
        Stars { seed, ionizing }
    }

    fn draw(
        &self,
        image: &mut nebula::Image,
        camera: &nebula::Camera,
        report: &Reporter,
    ) -> Result<(), Failure> {
        use nebula::render::stars;
        report.stage("stars", || {
            stars::draw_field(image, &stars::star_field(self.seed), camera)?;
            stars::draw_ionizing(image, &self.ionizing, camera)
        })?;
        Ok(())
    }
}

/// A rendered image made final: into true colour where the palette asks, then the stars drawn.
fn finish_image(
    image: &mut nebula::Image,
    colours: Option<&LineColours>,
    stars: Option<&Stars>,
    camera: &nebula::Camera,
    report: &Reporter,
) -> Result<(), Failure> {
    if let Some(colours) = colours {
        report.stage("colour", || nebula::tonemap::true_colour(image, colours));
    }
    if let Some(stars) = stars {
        stars.draw(image, camera, report)?;
    }
    Ok(())
}

fn bake_stage(density: &Density, bake: &EmissionParams, report: &Reporter) -> Result<Emission, Failure> {
    Ok(report.stage("bake", || nebula::bake(density, bake, report))?)
}

/// A nebula ready to render from any camera.
pub(crate) struct Prepared {
    caster: Caster,
    colours: Option<LineColours>,
    star_seed: Option<u64>,
    positions: Vec<nebula::Vec3>,
    /// The bake's parameters with the stars as placed (none for a read emission volume).
    pub bake: Option<EmissionParams>,
}

// One per run: the variants' sizes do not matter.
#[allow(clippy::large_enum_variant)]
/// What casts the rays, and the light kept beside it for framing and for dimming the ionizing
/// stars (what the caster holds is quantised; these read the light as baked).
enum Caster {
    Cpu {
        volume: RenderVolume,
        /// None where the volumes were streamed: the stars are then dimmed through `volume`.
        light: Option<Light>,
    },
    #[cfg(feature = "gpu")]
    Gpu {
        gpu: nebula_gpu::Gpu,
        light: nebula_gpu::GpuVolume,
        fronts: Option<(nebula_gpu::GpuVolume, nebula_gpu::GpuFronts)>,
        /// The light read back (in half precision), where framing or the ionizing stars need it.
        read_back: Option<Emission>,
    },
}

/// The GPU, in a build that has one.
#[cfg(feature = "gpu")]
pub(crate) type Device = nebula_gpu::Gpu;
/// No GPU in this build: there is no device to pass.
#[cfg(not(feature = "gpu"))]
pub(crate) type Device = std::convert::Infallible;

impl Prepared {
    /// Prepares on `device` where given, else on the CPU.
    pub fn new(
        device: Option<Device>,
        source: Source,
        fronts: bool,
        (read_back, star_seed): (bool, Option<u64>),
        report: &Reporter,
    ) -> Result<Self, Failure> {
        let fronts = fronts && !source.is_physical();
        match device {
            None if source.streams(fronts, read_back, false)? => {
                Prepared::streamed(source, star_seed, report)
            }
            None => Prepared::cpu(source, fronts, star_seed, report),
            #[cfg(feature = "gpu")]
            Some(gpu) => Prepared::gpu(gpu, source, fronts, (read_back, star_seed), report),
            #[cfg(not(feature = "gpu"))]
            Some(never) => match never {},
        }
    }

    /// Bakes on the CPU (with `fronts`, only the depths) and makes the fast caster's copy.
    /// `star_seed` draws the stars (the field of that seed and the ionizing stars).
    fn cpu(source: Source, fronts: bool, star_seed: Option<u64>, report: &Reporter) -> Result<Self, Failure> {
        let colours = source.line_colours();
        let Lit { light, positions, bake } = source.light(report, fronts)?;
        let volume = report.stage("prepare", || light.render_volume())?;
        Ok(Prepared {
            caster: Caster::Cpu { volume, light: Some(light) },
            colours,
            star_seed,
            positions,
            bake,
        })
    }

    /// Generates, bakes and makes the fast caster's copy slice by slice, holding neither the gas
    /// nor the emission whole: the same copy, bit for bit, as [`Prepared::cpu`] makes.
    fn streamed(source: Source, star_seed: Option<u64>, report: &Reporter) -> Result<Self, Failure> {
        let colours = source.line_colours();
        let streamed = source.streamed_bake(report)?;
        let params = streamed.params().clone();
        let volume = report.stage("prepare", || RenderVolume::from_streamed(streamed, report))?;
        let positions = positions(&params);
        let caster = Caster::Cpu { volume, light: None };
        Ok(Prepared { caster, colours, star_seed, positions, bake: Some(params) })
    }

    /// The whole pipeline on the GPU: files are read on the CPU and uploaded. `read_back` keeps a
    /// copy of the light on the CPU for framing; the ionizing stars get one anyway.
    #[cfg(feature = "gpu")]
    fn gpu(
        gpu: nebula_gpu::Gpu,
        source: Source,
        fronts: bool,
        (read_back, star_seed): (bool, Option<u64>),
        report: &Reporter,
    ) -> Result<Self, Failure> {
        let failed = |e: nebula_gpu::GpuError| Failure(format!("--gpu: {e}"));
        let adapter = gpu.adapter();
        report.note("gpu", format!("{} ({:?}, {:?})", adapter.name, adapter.backend, adapter.device_type));
        let finished = |v| gpu.wait().map(|()| v);
        let colours = source.line_colours();
        // The density and the bake's parameters, or a read emission volume.
        let (density, bake) = match source {
            Source::Emission { path, .. } => {
                let emission = report
                    .stage("read", || nrrd::load_emission(&path, report))
                    .map_err(|e| input_error("--emission", e))?;
                (report.stage("upload", || gpu.upload(&emission.0).and_then(finished)).map_err(failed)?, None)
            }
            source @ (Source::Density { .. } | Source::Made { .. }) => {
                let (density, bake) = source.density(report)?;
                let density =
                    report.stage("upload", || gpu.upload(&density.0).and_then(finished)).map_err(failed)?;
                (density, Some(bake))
            }
            Source::Generate { gas, bake } => {
                let density =
                    report.stage("generate", || gpu.generate(&gas).and_then(finished)).map_err(failed)?;
                // The star is placed from the gas on the CPU: read it back (in half precision).
                let bake = if bake.auto_stars > 0 {
                    let cpu = report.stage("download", || gpu.download(&density)).map_err(failed)?;
                    bake.place(&Density(cpu), report)
                } else {
                    bake.params
                };
                (density, Some(bake))
            }
        };
        let (light, fronts, positions) = match &bake {
            None => (density, None, Vec::new()),
            Some(bake) if fronts => {
                let (light, fronts) = report
                    .stage("bake", || {
                        gpu.bake_keeping_depths(&density, bake).and_then(|v| gpu.wait().map(|()| v))
                    })
                    .map_err(failed)?;
                (light, Some((density, fronts)), positions(bake))
            }
            Some(bake) => {
                let light =
                    report.stage("bake", || gpu.bake(&density, bake).and_then(finished)).map_err(failed)?;
                (light, None, positions(bake))
            }
        };
        // (The background field alone needs nothing read back; the ionizing stars need the gas.)
        let read_back = if read_back || (star_seed.is_some() && !positions.is_empty()) {
            Some(Emission(report.stage("download", || gpu.download(&light)).map_err(failed)?))
        } else {
            None
        };
        report.stage("prepare", || ());
        let caster = Caster::Gpu { gpu, light, fronts, read_back };
        Ok(Prepared { caster, colours, star_seed, positions, bake })
    }

    /// The camera moved to frame the light; the same camera from either caster.
    pub fn frame(&self, camera: &nebula::Camera, aspect: f32, report: &Reporter) -> nebula::Camera {
        match &self.caster {
            Caster::Cpu { light: Some(light), .. } => frame(|| light.frame(camera, aspect), report),
            // Streamed volumes are never framed (`Source::streams`).
            Caster::Cpu { light: None, .. } => camera.clone(),
            #[cfg(feature = "gpu")]
            Caster::Gpu { read_back, .. } => match read_back {
                Some(light) => frame(|| nebula::render::framing::frame(light, camera, aspect), report),
                None => camera.clone(),
            },
        }
    }

    /// Casts the rays of `camera`: the linear image before colour and stars.
    pub fn cast(
        &self,
        camera: &nebula::Camera,
        params: &nebula::RenderParams,
        report: &Reporter,
    ) -> Result<nebula::Image, Failure> {
        match &self.caster {
            Caster::Cpu { volume, .. } => Ok(fast::render(volume, camera, params, report)?),
            #[cfg(feature = "gpu")]
            Caster::Gpu { gpu, light, fronts, .. } => {
                let light = match fronts {
                    Some((density, fronts)) => nebula_gpu::Light::Fronts { density, fronts },
                    None => nebula_gpu::Light::Baked(light),
                };
                gpu.render(light, camera, params).map_err(|e| Failure(format!("--gpu: {e}")))
            }
        }
    }

    /// Makes a cast image final: true colour where the palette asks, then the stars, each
    /// ionizing star dimmed by the gas between it and the eye.
    pub fn finish(
        &self,
        image: &mut nebula::Image,
        camera: &nebula::Camera,
        step: f32,
        report: &Reporter,
    ) -> Result<(), Failure> {
        let stars = self.star_seed.map(|seed| {
            let positions: &[nebula::Vec3] = &self.positions;
            match &self.caster {
                Caster::Cpu { light: Some(light), .. } => {
                    Stars::measure(seed, positions, |p| light.opacity_at(p), camera, step)
                }
                Caster::Cpu { volume, light: None } => {
                    Stars::measure(seed, positions, |p| volume.opacity_at(p), camera, step)
                }
                #[cfg(feature = "gpu")]
                Caster::Gpu { read_back, .. } => match read_back {
                    Some(light) => Stars::measure(seed, positions, |p| light.0.sample(p).w, camera, step),
                    None => Stars { seed, ionizing: Vec::new() },
                },
            }
        });
        finish_image(image, self.colours.as_ref(), stars.as_ref(), camera, report)
    }

    /// [`Prepared::cast`] and [`Prepared::finish`].
    pub fn render(
        &self,
        camera: &nebula::Camera,
        params: &nebula::RenderParams,
        report: &Reporter,
    ) -> Result<nebula::Image, Failure> {
        let mut image = self.cast(camera, params, report)?;
        self.finish(&mut image, camera, params.step, report)?;
        Ok(image)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn thesis(size: usize, low_memory: bool) -> Source {
        let gas = GasParams { size, ..Preset::Thesis.gas() };
        let bake = Bake { params: Preset::Thesis.emission_params(), auto_stars: 0, low_memory };
        Source::Generate { gas, bake }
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
            let refused = thesis(64, true).streams(fronts, framed, gpu).unwrap_err().0;
            assert!(
                refused.starts_with("--low-memory: cannot stream with ") && !refused.contains('\n'),
                "{refused}"
            );
        }
        let mut auto = thesis(1024, false);
        if let Source::Generate { bake, .. } = &mut auto {
            bake.auto_stars = 1;
        }
        assert!(!auto.streams(false, false, false).unwrap());
    }
}

//! The subcommands. Each checks everything it can before starting work, opens its output (which
//! proves it can be written), runs the stages, and only then moves the output into place.

use std::fmt;
use std::path::{Path, PathBuf};

use nebula::io::exr::Precision;
use nebula::io::{AtomicFile, nrrd, png};
use nebula::memory::{self, Peak};
use nebula::params::colour::LineColours;
use nebula::render::fast::{self, RenderVolume};
use nebula::{BakeMethod, Density, Emission, EmissionParams, Error, GasParams, Preset, human_bytes};

use crate::args::{BakeArgs, ExportDensityArgs, ExportEmissionArgs, GasArgs, RenderArgs};
use crate::config;
use crate::report::Reporter;
use crate::sysmem;

/// A failure, already worded for the user as one line.
#[derive(Debug)]
pub struct Failure(String);

impl fmt::Display for Failure {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.0)
    }
}

impl From<Error> for Failure {
    fn from(e: Error) -> Self {
        match e {
            // Library parameter names are the flags' names.
            Error::InvalidParameter { name, expected, got } => {
                Failure(format!("--{name}: expected {expected}, got {got}"))
            }
            other => Failure(other.to_string()),
        }
    }
}

/// The camera moved to frame the lit nebula, reported with the timings.
fn frame(framing: impl FnOnce() -> nebula::Camera, report: &Reporter) -> nebula::Camera {
    let framed = report.stage("frame", framing);
    let (e, t) = (framed.eye, framed.target);
    report.note("camera", format!("eye {},{},{} target {},{},{} (framed)", e.x, e.y, e.z, t.x, t.y, t.z));
    framed
}

/// How to bake: the parameters, and how many stars are still to be placed from the gas.
#[derive(Debug, Clone)]
struct Bake {
    params: EmissionParams,
    auto_stars: usize,
}

impl Bake {
    /// The parameters with the stars placed, where some are left to the program: they go first.
    fn place(mut self, density: &Density, report: &Reporter) -> EmissionParams {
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
fn placed_stars(density: &Density, count: usize) -> Vec<nebula::Star> {
    nebula::bake::placement::auto_cluster(density, count)
        .into_iter()
        .enumerate()
        .map(|(k, position)| nebula::Star { position, reach: if k == 0 { 1.0 } else { COMPANION_REACH } })
        .collect()
}

/// The reach of a placed cluster's companions: fainter than its main star.
const COMPANION_REACH: f32 = 0.5;

/// Where the emission volume comes from.
enum Source {
    Generate { gas: GasParams, bake: Bake },
    Density { path: PathBuf, size: usize, bake: Bake },
    Emission { path: PathBuf, size: usize },
}

impl Source {
    fn new(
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
        let bake = Bake { params, auto_stars };
        if let Some(path) = density {
            let size = nrrd::read_header(path).map_err(|e| input_error("--density", e))?.size;
            return Ok(Source::Density { path: path.to_path_buf(), size, bake });
        }
        Ok(Source::Generate { gas: config::gas(gas, preset)?, bake })
    }

    /// Refuses the job if its volumes (and image) would not fit in the memory available now.
    fn check_memory(&self, image: Option<(u32, u32)>, fronts: bool) -> Result<(), Failure> {
        let phases: &[Peak] = match (self, image.is_some()) {
            (Source::Emission { .. }, true) => &[Peak::VolumeAndRenderCopy],
            (Source::Emission { .. }, false) => &[Peak::OneVolume],
            (_, true) if fronts => &[Peak::TwoVolumes, Peak::DensityAndFrontsCopy],
            (_, true) => &[Peak::TwoVolumes, Peak::VolumeAndRenderCopy],
            (_, false) => &[Peak::TwoVolumes],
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
        }
    }

    /// How rendered channels become colour, where the palette does it per pixel (unknown, and so
    /// none, for a read emission volume).
    fn line_colours(&self) -> Option<LineColours> {
        match self {
            Source::Generate { bake, .. } | Source::Density { bake, .. } => bake.params.line_colours(),
            Source::Emission { .. } => None,
        }
    }

    /// The emission volume, and where its stars are (none known for a read emission volume).
    fn emission(self, report: &Reporter) -> Result<(Emission, Vec<nebula::Vec3>), Failure> {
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
            Source::Density { path, bake, .. } => {
                let density = report.stage("read", || nrrd::load_density(path, report));
                (density.map_err(|e| input_error("--density", e))?, bake)
            }
            Source::Generate { gas, bake } => {
                (report.stage("generate", || nebula::generate(&gas, report))?, bake)
            }
        };
        let bake = bake.place(&density, report);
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
    fn into_render_volume(self) -> nebula::Result<RenderVolume> {
        match self {
            Light::Baked(emission) => RenderVolume::new(&emission),
            Light::Fronts { density, depths, bands } => RenderVolume::with_fronts(&density, &depths, bands),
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

/// The kind of file a still goes to, from `-o`'s extension and the options that go with it.
enum Still {
    /// Tone mapped, with 16 bits a channel or 8.
    Png { sixteen: bool },
    /// Linear light and opacity, as cast.
    Exr(Precision),
}

impl Still {
    fn of(args: &RenderArgs) -> Result<Still, Failure> {
        let path = &args.output;
        let is = |extension: &str| path.extension().is_some_and(|e| e.eq_ignore_ascii_case(extension));
        if is("png") {
            if args.exr_precision.is_some() {
                return Err(Failure("--exr-precision: only for an EXR output (-o FILE.exr)".into()));
            }
            Ok(Still::Png { sixteen: args.bit_depth == Some(16) })
        } else if is("exr") {
            if args.bit_depth.is_some() {
                return Err(Failure(
                    "--bit-depth: only for a PNG output; an EXR file holds half or float (--exr-precision)"
                        .into(),
                ));
            }
            Ok(Still::Exr(args.exr_precision.unwrap_or_default()))
        } else {
            Err(Failure(format!(
                "--output: expected a file name ending in .png or .exr, got {}",
                path.display()
            )))
        }
    }

    /// Writes the finished image: tone mapped into a PNG, or as it is into an EXR file.
    fn write(
        &self,
        output: AtomicFile,
        image: &nebula::Image,
        tone: &nebula::ToneParams,
    ) -> nebula::Result<()> {
        let (width, height) = (image.width, image.height);
        match *self {
            Still::Png { sixteen: true } => {
                png::write_rgb16(output, width, height, &nebula::tonemap::to_rgb16(image, tone)?)
            }
            Still::Png { sixteen: false } => {
                png::write_rgb8(output, width, height, &nebula::tonemap::to_rgb8(image, tone)?)
            }
            Still::Exr(precision) => nebula::io::exr::write_rgba(output, image, precision),
        }
    }
}

/// `nebula render`.
pub fn render(args: RenderArgs, given: &[String]) -> Result<(), Failure> {
    let scene = args.scene.as_deref().map(read_scene).transpose()?;
    let (camera, render, tone, framing, star_seed, source) = match scene {
        // A scene is rendered as it is, with the flags typed beside it over it: its camera is not
        // framed; stars are drawn unless asked not to (a scene does not say which preset made it).
        Some(scene) => {
            let (scene, auto_stars) = config::scene_with_flags(scene, &args, given)?;
            let star_seed = (!args.no_stars).then_some(scene.gas.seed);
            let bake = Bake { params: scene.emission, auto_stars };
            let source = Source::Generate { gas: scene.gas, bake };
            (scene.camera, scene.render, scene.tone, None, star_seed, source)
        }
        None => {
            let (camera, render, tone) = config::view(&args.view)?;
            let aspect = render.width as f32 / render.height as f32;
            let framing = config::frames_the_light(&args.view).then_some(aspect);
            let star_seed = (args.view.preset.stars() && !args.no_stars).then_some(args.gas.seed);
            let source = Source::new(
                &args.gas,
                &args.bake,
                args.view.preset,
                args.density.as_deref(),
                args.emission.as_deref(),
            )?;
            (camera, render, tone, framing, star_seed, source)
        }
    };
    let still = Still::of(&args)?;
    let gas = match &source {
        Source::Generate { gas, .. } => Some(gas.clone()),
        _ => None,
    };
    source.check_memory(Some((render.width, render.height)), render.fronts > 0.0)?;
    if args.gpu && args.bake.bake != BakeMethod::Sweep {
        return Err(Failure(format!(
            "--bake {}: the GPU bakes with the sweep only; drop --gpu to bake on the CPU",
            args.bake.bake.name()
        )));
    }
    #[cfg(feature = "gpu")]
    let gpu = if args.gpu {
        Some(nebula_gpu::Gpu::headless().map_err(|e| Failure(format!("--gpu: {e}")))?)
    } else {
        None
    };
    #[cfg(not(feature = "gpu"))]
    if args.gpu {
        return Err(Failure("--gpu: this build has no GPU support (built without the `gpu` feature)".into()));
    }
    let output = open_output(&args.output)?;
    let scene_output = args.save_scene.as_deref().map(open_scene_output).transpose()?;

    let report = Reporter::new(args.report.quiet, args.report.timings);
    #[cfg(feature = "gpu")]
    if let Some(gpu) = gpu {
        let (image, camera, bake) =
            gpu_frames(&gpu, source, &camera, (framing, star_seed), &render, args.repeat, &report)?;
        report.stage("write", || still.write(output, &image, &tone))?;
        save_scene(scene_output, gas, bake, camera, render, tone)?;
        report.print_timings();
        return Ok(());
    }
    let colours = source.line_colours();
    let Lit { light, positions, bake } = source.light(&report, render.fronts > 0.0)?;
    let camera = match framing {
        Some(aspect) => frame(|| light.frame(&camera, aspect), &report),
        None => camera,
    };
    let opacity_at = |p| light.opacity_at(p);
    let stars = star_seed.map(|seed| Stars::measure(seed, &positions, opacity_at, &camera, render.step));
    let volume = report.stage("prepare", || light.into_render_volume())?;
    let mut image = render_frames(&volume, &camera, &render, args.repeat, &report)?;
    finish_image(&mut image, colours.as_ref(), stars.as_ref(), &camera, &report)?;
    report.stage("write", || still.write(output, &image, &tone))?;
    save_scene(scene_output, gas, bake, camera, render, tone)?;
    report.print_timings();
    Ok(())
}

/// A scene file to render, refused with one line naming `--scene` and the key at fault.
fn read_scene(path: &Path) -> Result<nebula::params::Scene, Failure> {
    nebula::io::scene::read(path).map_err(|e| Failure(format!("--scene {e}")))
}

/// The `--save-scene` file, opened before any work so that an unwritable path fails first.
fn open_scene_output(path: &Path) -> Result<AtomicFile, Failure> {
    expect_extension(path, "toml").map_err(|_| {
        Failure(format!("--save-scene: expected a file name ending in .toml, got {}", path.display()))
    })?;
    AtomicFile::create(path).map_err(|e| Failure(format!("--save-scene {e}")))
}

/// Writes the run's effective scene where `--save-scene` asked: the gas, the bake with its stars
/// as placed, the camera as framed.
fn save_scene(
    output: Option<AtomicFile>,
    gas: Option<GasParams>,
    emission: Option<EmissionParams>,
    camera: nebula::Camera,
    render: nebula::RenderParams,
    tone: nebula::ToneParams,
) -> Result<(), Failure> {
    let Some(output) = output else { return Ok(()) };
    // `--save-scene` is refused beside `--density` and `--emission`, so both are known here.
    let (Some(gas), Some(emission)) = (gas, emission) else {
        return Err(Failure("--save-scene: this run's gas does not come from parameters".into()));
    };
    let scene = nebula::params::Scene { gas, emission, camera, render, tone };
    output.write_all_and_commit(nebula::io::scene::to_toml(&scene).as_bytes())?;
    Ok(())
}

/// The whole pipeline on the GPU: files are read on the CPU and uploaded.
#[cfg(feature = "gpu")]
#[allow(clippy::too_many_arguments)]
fn gpu_frames(
    gpu: &nebula_gpu::Gpu,
    source: Source,
    camera: &nebula::Camera,
    (framing, star_seed): (Option<f32>, Option<u64>),
    params: &nebula::RenderParams,
    repeat: u32,
    report: &Reporter,
) -> Result<(nebula::Image, nebula::Camera, Option<EmissionParams>), Failure> {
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
        Source::Density { path, bake, .. } => {
            let density = report
                .stage("read", || nrrd::load_density(&path, report))
                .map_err(|e| input_error("--density", e))?;
            let bake = bake.place(&density, report);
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
    let (emission, fronts, stars) = match &bake {
        None => (density, None, Vec::new()),
        Some(bake) if params.fronts > 0.0 => {
            let (emission, fronts) = report
                .stage("bake", || {
                    gpu.bake_keeping_depths(&density, bake).and_then(|v| gpu.wait().map(|()| v))
                })
                .map_err(failed)?;
            (emission, Some((density, fronts)), positions(bake))
        }
        Some(bake) => {
            let emission =
                report.stage("bake", || gpu.bake(&density, bake).and_then(finished)).map_err(failed)?;
            (emission, None, positions(bake))
        }
    };
    // Framing and the stars read the light back (in half precision) and work on the CPU, as the
    // CPU path does.
    // (The background field alone needs nothing read back; the ionizing star needs the gas.)
    let light = if framing.is_some() || (star_seed.is_some() && !stars.is_empty()) {
        Some(Emission(report.stage("download", || gpu.download(&emission)).map_err(failed)?))
    } else {
        None
    };
    let camera = match (framing, &light) {
        (Some(aspect), Some(light)) => {
            frame(|| nebula::render::framing::frame(light, camera, aspect), report)
        }
        _ => camera.clone(),
    };
    let stars = star_seed.map(|seed| match &light {
        Some(light) => Stars::measure(seed, &stars, |p| light.0.sample(p).w, &camera, params.step),
        None => Stars { seed, ionizing: Vec::new() },
    });
    drop(light);
    report.stage("prepare", || ());
    let mut image = None;
    for _ in 0..repeat.max(1) {
        let light = match &fronts {
            Some((density, fronts)) => nebula_gpu::Light::Fronts { density, fronts },
            None => nebula_gpu::Light::Baked(&emission),
        };
        image = Some(report.frame(|| gpu.render(light, &camera, params)).map_err(failed)?);
    }
    let mut image = image.expect("at least one frame");
    finish_image(&mut image, colours.as_ref(), stars.as_ref(), &camera, report)?;
    Ok((image, camera, bake))
}

/// Renders `repeat` times (for measuring frame time) and keeps the last image.
fn render_frames(
    volume: &RenderVolume,
    camera: &nebula::Camera,
    params: &nebula::RenderParams,
    repeat: u32,
    report: &Reporter,
) -> Result<nebula::Image, Failure> {
    let mut image = None;
    for _ in 0..repeat.max(1) {
        image = Some(report.frame(|| fast::render(volume, camera, params, report))?);
    }
    Ok(image.expect("at least one frame"))
}

/// `nebula export density`.
pub fn export_density(args: ExportDensityArgs) -> Result<(), Failure> {
    let gas = config::gas(&args.gas, args.preset)?;
    expect_extension(&args.output, "nrrd")?;
    check_memory(gas.size, &[Peak::OneVolume], None, || format!("--size {}", gas.size))?;
    let output = open_output(&args.output)?;

    let report = Reporter::new(args.report.quiet, args.report.timings);
    let density = report.stage("generate", || nebula::generate(&gas, &report))?;
    report.stage("write", || nrrd::write_file(output, &density.0, nrrd::VolumeKind::Density, &report))?;
    report.print_timings();
    Ok(())
}

/// `nebula export emission`.
pub fn export_emission(args: ExportEmissionArgs) -> Result<(), Failure> {
    let source = Source::new(&args.gas, &args.bake, args.preset, args.density.as_deref(), None)?;
    expect_extension(&args.output, "nrrd")?;
    source.check_memory(None, false)?;
    let output = open_output(&args.output)?;

    let report = Reporter::new(args.report.quiet, args.report.timings);
    let (emission, _) = source.emission(&report)?;
    report.stage("write", || nrrd::write_file(output, &emission.0, nrrd::VolumeKind::Emission, &report))?;
    report.print_timings();
    Ok(())
}

/// `nebula view`.
#[cfg(feature = "viewer")]
pub fn view(args: crate::args::ViewerArgs) -> Result<(), Failure> {
    use nebula_viewer::{Backend, Scene, ViewerOptions};
    let scene_output = args.save_scene.as_deref().map(open_scene_output).transpose()?;
    let scene = match &args.scene {
        Some(path) => nebula_viewer::scene::load(path).map_err(|e| Failure(format!("--scene {e}")))?,
        None => {
            if args.bake.bake != BakeMethod::Sweep {
                return Err(Failure(format!(
                    "--bake {}: the viewer re-bakes live with the sweep; render stills with the reference \
                     bake with `nebula render --bake exact`",
                    args.bake.bake.name()
                )));
            }
            let (mut camera, render, tone) = config::view(&args.view)?;
            let gas = config::gas(&args.gas, args.view.preset)?;
            let (mut emission, auto_stars) = config::emission(&args.bake, args.view.preset)?;
            let framing = config::frames_the_light(&args.view);
            if auto_stars > 0 || framing {
                // The star placed and the view framed once, from the gas the window will show; the
                // user moves them from there.
                check_memory(gas.size, &[Peak::TwoVolumes], None, || format!("--size {}", gas.size))?;
                let density = nebula::generate(&gas, &nebula::Silent)?;
                if auto_stars > 0 {
                    emission.stars.splice(0..0, placed_stars(&density, auto_stars));
                }
                if framing {
                    let light = nebula::bake(&density, &emission, &nebula::Silent)?;
                    let aspect = args.view.width as f32 / args.view.height as f32;
                    camera = nebula::render::framing::frame(&light, &camera, aspect);
                }
            }
            Scene { gas, emission, camera, render, tone }
        }
    };
    if let Some(output) = scene_output {
        output.write_all_and_commit(nebula::io::scene::to_toml(&scene).as_bytes())?;
    }
    if let Some(path) = &args.screenshot {
        expect_extension(path, "png").map_err(|_| {
            Failure(format!("--screenshot: expected a file name ending in .png, got {}", path.display()))
        })?;
        // Proves the folder can be written before the window opens; removed again on drop.
        AtomicFile::create(path).map_err(|e| Failure(format!("--screenshot {e}")))?;
    }
    let (width, height) = (args.view.width, args.view.height);
    // The viewer holds what `render` holds (the CPU back end bakes and casts on the CPU).
    let size = scene.gas.size;
    check_memory(
        size,
        &[Peak::TwoVolumes, Peak::VolumeAndRenderCopy],
        Some((width, height)),
        || match &args.scene {
            Some(path) => format!("--scene {}: size {size}", path.display()),
            None => format!("--size {size}"),
        },
    )?;
    // The panel takes about 270 points beside the view.
    let options = ViewerOptions {
        scene,
        scene_path: args.scene.clone().unwrap_or_else(|| PathBuf::from("scene.toml")),
        backend: if args.cpu { Backend::Cpu } else { Backend::Auto },
        window: (width + 270, height),
        frames: args.frames,
        screenshot: args.screenshot,
        stars: args.view.preset.stars() && !args.no_stars,
    };
    nebula_viewer::run(options).map_err(Failure)
}

/// `nebula view` in a build without the viewer.
#[cfg(not(feature = "viewer"))]
pub fn view(_args: crate::args::ViewerArgs) -> Result<(), Failure> {
    Err(Failure("view: this build has no viewer (built without the `viewer` feature)".into()))
}

/// An input file's error, prefixed with the option that named it.
fn input_error(flag: &str, e: Error) -> Failure {
    Failure(format!("{flag} {e}"))
}

/// Opens the output early, so that an unwritable path fails before any work.
fn open_output(path: &Path) -> Result<AtomicFile, Failure> {
    AtomicFile::create(path).map_err(|e| match e {
        Error::Io { source, .. } => {
            Failure(format!("--output {}: cannot write there: {source}", path.display()))
        }
        other => Failure(format!("--output {other}")),
    })
}

fn expect_extension(path: &Path, extension: &str) -> Result<(), Failure> {
    let matches = path.extension().is_some_and(|e| e.eq_ignore_ascii_case(extension));
    if matches {
        Ok(())
    } else {
        Err(Failure(format!("--output: expected a file name ending in .{extension}, got {}", path.display())))
    }
}

/// Estimates the job's peak memory (the largest of its phases) and refuses it, before allocating,
/// if that exceeds what is available. `what` names the input that sets the size.
fn check_memory(
    size: usize,
    phases: &[Peak],
    image: Option<(u32, u32)>,
    what: impl Fn() -> String,
) -> Result<(), Failure> {
    let need =
        phases.iter().map(|&p| memory::job_bytes(size, p, image)).try_fold(0u64, |m, b| Some(m.max(b?)));
    let Some(need) = need else {
        return Err(Failure(format!("{}: the volumes would need more memory than any machine has", what())));
    };
    match sysmem::available_bytes() {
        Some(available) if need > available => Err(Failure(format!(
            "{}: the job needs {} of memory but only {} is available",
            what(),
            human_bytes(need),
            human_bytes(available)
        ))),
        _ => Ok(()),
    }
}

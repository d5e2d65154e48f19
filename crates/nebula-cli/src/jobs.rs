//! The subcommands. Each checks everything it can before starting work, opens its output (which
//! proves it can be written), runs the stages, and only then moves the output into place.

use std::fmt;
use std::path::{Path, PathBuf};

use nebula::io::{AtomicFile, nrrd};
use nebula::memory::{self, Peak};
use nebula::pipeline::{Nebula, Options, STREAM_ABOVE, Source};
use nebula::{BakeMethod, Caster, Error};

pub(crate) use nebula::pipeline::still::{Encoded, Still};

use crate::args::{ExportDensityArgs, ExportEmissionArgs, ExportIonizationArgs, RenderArgs};
use crate::config::{self, Opening};
use crate::report::Reporter;

/// A failure, already worded for the user as one line.
#[derive(Debug)]
pub struct Failure(pub String);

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

/// `nebula render`.
pub fn render(args: RenderArgs, given: &[String]) -> Result<(), Failure> {
    let flags = config::SceneFlags::with_view(&args.gas, &args.bake, &args.view, given);
    let files = (args.density.as_deref(), args.emission.as_deref());
    let opening = config::open(args.scene.as_deref(), flags, files, args.no_stars)?;
    let options = opening.options(opening.render.fronts > 0.0);
    let Opening { source, camera, render, tone, framed, sky, spikes, .. } = opening;
    let source = source.low_memory(args.memory.low_memory)?;
    let still = Still::for_output(&args.output, args.encoding.bit_depth, args.encoding.exr_precision)?;
    let gas = source.gas().cloned();
    source.check_job(&options, args.gpu, Some((render.width, render.height)))?;
    let device = open_device(args.gpu, args.bake.bake, args.view.look.caster)?;
    // The picture and the scene beside it take their names together, or neither does.
    let together = nebula::io::CommitGroup::new();
    let output = open_output(&args.output)?.in_group(&together);
    let scene_output =
        args.save_scene.as_deref().map(open_scene_output).transpose()?.map(|f| f.in_group(&together));

    let report = Reporter::new(args.report.quiet, args.report.timings);
    let rays = u64::from(render.width) * u64::from(render.height) * u64::from(args.repeat.max(1));
    report.announce_cast(rays, render.step, device.is_some());
    let nebula = prepare(device, source, options, &report)?;
    let camera = match framed {
        true => nebula.frame(&camera, render.width as f32 / render.height as f32, &report),
        false => camera,
    };
    let mut image = None;
    for _ in 0..args.repeat.max(1) {
        image = Some(report.frame(|| nebula.cast(&camera, &render, &report))?);
    }
    let mut image = image.expect("at least one frame");
    nebula.finish(&mut image, &camera, render.step, &report)?;
    // An EXR keeps the light as cast: nothing to meter.
    let metered = match still.is_tone_mapped() {
        true => nebula.metered(&camera, &render, &tone, &report)?,
        false => tone.clone(),
    };
    report.stage("write", || still.write(output, &image, &metered))?;
    save_scene(scene_output, || {
        Some(nebula::params::Scene {
            sky,
            spikes,
            gas: gas?,
            emission: nebula.emission()?.clone(),
            camera,
            render,
            tone,
            animation: None,
        })
    })?;
    together.commit_all()?;
    report.print_timings();
    Ok(())
}

/// The GPU, in a build that has one.
#[cfg(feature = "gpu")]
pub(crate) type Device = nebula_gpu::Gpu;
/// No GPU in this build: there is no device to pass.
#[cfg(not(feature = "gpu"))]
pub(crate) type Device = std::convert::Infallible;

/// `source` prepared on `device` where given, else on the CPU.
pub(crate) fn prepare(
    device: Option<Device>,
    source: Source,
    options: Options,
    report: &Reporter,
) -> Result<Nebula, Failure> {
    Ok(match device {
        None => Nebula::prepare(source, options, report)?,
        #[cfg(feature = "gpu")]
        Some(gpu) => Nebula::prepare_on(gpu, source, options, report)?,
        #[cfg(not(feature = "gpu"))]
        Some(never) => match never {},
    })
}

/// The GPU where `--gpu` asks for one (which bakes with the sweep only, and casts rays: a
/// `--caster` given on the command line is the CPU's, refused beside it where it is slices).
pub(crate) fn open_device(
    gpu: bool,
    bake: BakeMethod,
    caster: Option<Caster>,
) -> Result<Option<Device>, Failure> {
    if !gpu {
        return Ok(None);
    }
    if caster == Some(Caster::Slices) {
        return Err(Failure(
            "--caster slices: the GPU casts rays (in hardware, faster still); drop --gpu to cast slices on the CPU".into(),
        ));
    }
    if bake != BakeMethod::Sweep {
        return Err(Failure(format!(
            "--bake {}: the GPU bakes with the sweep only; drop --gpu to bake on the CPU",
            bake.name()
        )));
    }
    #[cfg(feature = "gpu")]
    return Ok(Some(nebula_gpu::Gpu::headless().map_err(|e| Failure(format!("--gpu: {e}")))?));
    #[cfg(not(feature = "gpu"))]
    Err(Failure("--gpu: this build has no GPU support (built without the `gpu` feature)".into()))
}

/// The `--save-scene` file, opened before any work so that an unwritable path fails first.
pub(crate) fn open_scene_output(path: &Path) -> Result<AtomicFile, Failure> {
    expect_extension("--save-scene", path, "toml")?;
    AtomicFile::create(path).map_err(|e| Failure(format!("--save-scene {e}")))
}

/// Writes the run's effective scene where `--save-scene` asked: the gas, the bake with its stars
/// as placed, the camera as framed.
pub(crate) fn save_scene(
    output: Option<AtomicFile>,
    scene: impl FnOnce() -> Option<nebula::params::Scene>,
) -> Result<(), Failure> {
    let Some(output) = output else { return Ok(()) };
    // `--save-scene` is refused beside `--density` and `--emission`, so the gas and the bake are
    // known here.
    let Some(scene) = scene() else {
        return Err(Failure("--save-scene: this run's gas does not come from parameters".into()));
    };
    output.write_all_and_commit(nebula::io::scene::to_toml(&scene).as_bytes())?;
    Ok(())
}

/// `nebula export density`.
pub fn export_density(args: ExportDensityArgs) -> Result<(), Failure> {
    let gas = config::gas(&args.gas, args.preset)?;
    let format = VolumeFormat::of(&args.output)?;
    let why_not = [(gas.warp > 0.0, "--warp above 0", "--warp 0")];
    let streams = nebula::pipeline::streams_unless(&why_not, args.low_memory, || {
        memory::job_bytes(gas.size, Peak::OneVolume, None).is_none_or(|b| b > STREAM_ABOVE)
    })?;
    // Streamed, a few slices at a time are held (slabs of them, and the leaves, for OpenVDB).
    let peak = match (streams, format) {
        (false, _) => Peak::OneVolume,
        (true, VolumeFormat::Nrrd) => Peak::Slices,
        (true, VolumeFormat::Vdb) => Peak::VdbSlabs(nrrd::VolumeKind::Density),
    };
    memory::check_fits(gas.size, &[peak], None, || format!("--size {}", gas.size))?;
    let output = open_output(&args.output)?;

    let report = Reporter::new(args.report.quiet, args.report.timings);
    if streams {
        report.note("volumes", "streamed slice by slice".into());
        let slices = report.stage("generate", || nebula::gas::DensitySlices::new(&gas, &report))?;
        let make = |z, out: &mut [[f32; 4]], scratch: &mut _| slices.slice(z, out, scratch);
        let (n, kind) = (gas.size, nrrd::VolumeKind::Density);
        report.stage("write", || format.write_slices(output, n, kind, make, &report))?;
    } else {
        let density = report.stage("generate", || nebula::generate(&gas, &report))?;
        report.stage("write", || format.write(output, &density.0, nrrd::VolumeKind::Density, &report))?;
    }
    report.print_timings();
    Ok(())
}

/// `nebula export emission`.
pub fn export_emission(args: ExportEmissionArgs) -> Result<(), Failure> {
    let s = &args.source;
    let source = config::source(&s.gas, &s.bake, s.preset, (s.density.as_deref(), None))?
        .low_memory(args.low_memory)?;
    let format = VolumeFormat::of(&args.output)?;
    let streams = source.streams(false, false, false)?;
    // Streamed, `Peak::Streamed` also counts OpenVDB's writer: its slabs and leaves beside the
    // depths, which many threads can make the peak.
    source.check_memory(None, false, streams)?;
    let output = open_output(&args.output)?;

    let report = Reporter::new(args.report.quiet, args.report.timings);
    if streams {
        let bake = source.streamed_bake(&report)?;
        let make = |z, out: &mut [[f32; 4]], scratch: &mut _| bake.slice(z, out, scratch);
        let (n, kind) = (bake.size(), nrrd::VolumeKind::Emission);
        report.stage("write", || format.write_slices(output, n, kind, make, &report))?;
    } else {
        let (emission, _) = source.emission(&report)?;
        report.stage("write", || format.write(output, &emission.0, nrrd::VolumeKind::Emission, &report))?;
    }
    report.print_timings();
    Ok(())
}

/// `nebula export ionization`: the physical model's ionized fraction (there is none in the
/// thesis's model, so `--model` does not matter here).
pub fn export_ionization(args: ExportIonizationArgs) -> Result<(), Failure> {
    expect_extension("--output", &args.output, "nrrd")?;
    let mut s = args.source;
    s.bake.physical.model = nebula::Model::Physical;
    let source = config::source(&s.gas, &s.bake, s.preset, (s.density.as_deref(), None))?;
    source.check_memory(None, false, false)?;
    let output = open_output(&args.output)?;

    let report = Reporter::new(args.report.quiet, args.report.timings);
    let ionization = source.ionization(&report)?;
    let ionized: Vec<f32> = ionization.neutral.iter().map(|y| 1.0 - y).collect();
    report.stage("write", || {
        output.write_with(|out| nrrd::write_scalar(out, ionization.size, &ionized, "ionization", &report))
    })?;
    report.print_timings();
    Ok(())
}

/// The file a volume is exported to, from `-o`'s extension.
#[derive(Debug, Clone, Copy)]
enum VolumeFormat {
    Nrrd,
    /// OpenVDB, for Blender, Houdini and other VFX tools.
    Vdb,
}

impl VolumeFormat {
    fn of(path: &Path) -> Result<VolumeFormat, Failure> {
        let is = |extension: &str| path.extension().is_some_and(|e| e.eq_ignore_ascii_case(extension));
        if is("nrrd") {
            Ok(VolumeFormat::Nrrd)
        } else if is("vdb") {
            Ok(VolumeFormat::Vdb)
        } else {
            Err(wrong_extension("--output", path, ".nrrd or .vdb"))
        }
    }

    fn write(
        self,
        output: AtomicFile,
        volume: &nebula::Volume,
        kind: nrrd::VolumeKind,
        report: &Reporter,
    ) -> nebula::Result<()> {
        let write: nebula::io::WriteVolume = match self {
            VolumeFormat::Nrrd => nrrd::write,
            VolumeFormat::Vdb => nebula::io::vdb::write,
        };
        nebula::io::write_file(output, write, volume, kind, report)
    }

    /// [`VolumeFormat::write`] of a volume that `make(z, slice, scratch)` makes slice by slice,
    /// committed once every slice is written.
    fn write_slices<S: Default + Send>(
        self,
        output: AtomicFile,
        n: usize,
        kind: nrrd::VolumeKind,
        make: impl Fn(usize, &mut [[f32; 4]], &mut S) + Sync,
        report: &Reporter,
    ) -> nebula::Result<()> {
        output.write_with(|out| match self {
            VolumeFormat::Nrrd => nrrd::write_slices(out, n, kind, make, report),
            VolumeFormat::Vdb => nebula::io::vdb::write_slices(out, n, kind, make, report),
        })
    }
}

/// `nebula view`.
#[cfg(feature = "viewer")]
pub fn view(args: crate::args::ViewerArgs, given: &[String]) -> Result<(), Failure> {
    use nebula_viewer::{Backend, Scene, ViewerOptions};
    let scene_output = args.save_scene.as_deref().map(open_scene_output).transpose()?;
    if args.scene.is_none() && args.bake.bake != BakeMethod::Sweep {
        return Err(Failure(format!(
            "--bake {}: the viewer re-bakes live with the sweep; render stills with the reference \
             bake with `nebula render --bake exact`",
            args.bake.bake.name()
        )));
    }
    let flags = config::SceneFlags::with_view(&args.gas, &args.bake, &args.view, given);
    let Opening { source, camera, render, tone, framed, sky, spikes, framing, .. } =
        config::open(args.scene.as_deref(), flags, (None, None), args.no_stars)?;
    let gas = source.gas().cloned().expect("the viewer's gas is generated");
    let lighting = source.lighting().expect("generated gas is lit").clone();
    let (size, bake_peak) = (gas.size, lighting.peak());
    // The star placed and the view framed once, from the gas the window will show; the user moves
    // them from there.
    let (emission, camera) = if lighting.auto_stars > 0 || framed {
        // A scene's stars are only placed, holding its gas; without one the bake's peak is counted.
        let peak = if args.scene.is_some() { Peak::OneVolume } else { bake_peak };
        memory::check_fits(size, &[peak], None, || format!("--size {size}"))?;
        if framed {
            let (light, emission) = source.light(&nebula::Silent, false)?;
            let aspect = render.width as f32 / render.height as f32;
            let camera = nebula::render::framing::frame(light.as_ref(), &camera, aspect, framing);
            (emission.expect("generated gas is baked"), camera)
        } else {
            (source.density(&nebula::Silent)?.expect("generated gas has a density").1, camera)
        }
    } else {
        (lighting.emission, camera)
    };
    let scene = Scene { sky, spikes, gas, emission, camera, render, tone, animation: None };
    if let Some(path) = &args.scene {
        nebula_viewer::scene::check_viewable(&scene)
            .map_err(|e| Failure(format!("--scene {}: {e}", path.display())))?;
    }
    if let Some(output) = scene_output {
        output.write_all_and_commit(nebula::io::scene::to_toml(&scene).as_bytes())?;
    }
    if let Some(path) = &args.screenshot {
        expect_extension("--screenshot", path, "png")?;
        // Proves the folder can be written before the window opens; it creates nothing.
        AtomicFile::create(path).map_err(|e| Failure(format!("--screenshot {e}")))?;
    }
    let (width, height) = (scene.render.width, scene.render.height);
    // The viewer holds what `render` holds (the CPU back end bakes and casts on the CPU).
    memory::check_fits(size, &[bake_peak, Peak::VolumeAndRenderCopy], Some((width, height)), || match &args
        .scene
    {
        Some(path) => format!("--scene {}: size {size}", path.display()),
        None => format!("--size {size}"),
    })?;
    // The panel takes about 270 points beside the view.
    let options = ViewerOptions {
        scene,
        scene_path: args.scene.clone().unwrap_or_else(|| PathBuf::from("scene.toml")),
        backend: match (args.cpu, args.gpu) {
            (true, _) => Backend::Cpu,
            (_, true) => Backend::Gpu,
            _ => Backend::Auto,
        },
        window: (width + 270, height),
        frames: args.frames,
        screenshot: args.screenshot,
        orbit_degrees: args.orbit,
        moving: args.moving,
        stars: args.view.look.preset.stars() && !args.no_stars,
    };
    nebula_viewer::run(options).map_err(Failure)
}

/// `nebula view` in a build without the viewer.
#[cfg(not(feature = "viewer"))]
pub fn view(_args: crate::args::ViewerArgs, _given: &[String]) -> Result<(), Failure> {
    Err(Failure("view: this build has no viewer (built without the `viewer` feature)".into()))
}

/// Opens the output early, so that an unwritable path fails before any work.
pub(crate) fn open_output(path: &Path) -> Result<AtomicFile, Failure> {
    AtomicFile::create(path).map_err(|e| match e {
        Error::Io { source, .. } => {
            Failure(format!("--output {}: cannot write there: {source}", path.display()))
        }
        other => Failure(format!("--output {other}")),
    })
}

fn expect_extension(flag: &str, path: &Path, extension: &str) -> Result<(), Failure> {
    let matches = path.extension().is_some_and(|e| e.eq_ignore_ascii_case(extension));
    if matches { Ok(()) } else { Err(wrong_extension(flag, path, &format!(".{extension}"))) }
}

/// `flag`'s file name lacks one of the `expected` extensions (".png or .exr").
pub(crate) fn wrong_extension(flag: &str, path: &Path, expected: &str) -> Failure {
    nebula::pipeline::still::wrong_extension(flag, path, expected).into()
}

//! The subcommands. Each checks everything it can before starting work, opens its output (which
//! proves it can be written), runs the stages, and only then moves the output into place.

use std::fmt;
use std::path::{Path, PathBuf};

use nebula::io::exr::Precision;
use nebula::io::{AtomicFile, nrrd, png};
use nebula::memory::{self, Peak};
use nebula::{BakeMethod, Caster, Error, Model, human_bytes};

use crate::args::{ExportDensityArgs, ExportEmissionArgs, ExportIonizationArgs, RenderArgs};
use crate::config;
use crate::prepared::{Bake, Device, Prepared, STREAM_ABOVE, Source, placed_stars};
use crate::report::Reporter;
use nebula::sys::sysmem;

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

/// The kind of file a still goes to, from `-o`'s extension and the options that go with it.
#[derive(Debug, Clone, Copy)]
pub(crate) enum Still {
    /// Tone mapped, with 16 bits a channel or 8.
    Png { sixteen: bool },
    /// Linear light and opacity, as cast.
    Exr(Precision),
}

impl Still {
    fn of(args: &RenderArgs) -> Result<Still, Failure> {
        Still::for_output(&args.output, args.encoding.bit_depth, args.encoding.exr_precision)
    }

    /// The kind `path`'s extension names, with the PNG bit depth or EXR precision asked for.
    pub fn for_output(
        path: &Path,
        bit_depth: Option<u8>,
        exr_precision: Option<Precision>,
    ) -> Result<Still, Failure> {
        let is = |extension: &str| path.extension().is_some_and(|e| e.eq_ignore_ascii_case(extension));
        if is("png") {
            if exr_precision.is_some() {
                return Err(Failure("--exr-precision: only for an EXR output (-o FILE.exr)".into()));
            }
            Ok(Still::Png { sixteen: bit_depth == Some(16) })
        } else if is("exr") {
            if bit_depth.is_some() {
                return Err(Failure(
                    "--bit-depth: only for a PNG output; an EXR file holds half or float (--exr-precision)"
                        .into(),
                ));
            }
            Ok(Still::Exr(exr_precision.unwrap_or_default()))
        } else {
            Err(wrong_extension("--output", path, ".png or .exr"))
        }
    }

    /// Writes the finished image: tone mapped into a PNG, or as it is into an EXR file.
    pub fn write(
        &self,
        output: AtomicFile,
        image: &nebula::Image,
        tone: &nebula::ToneParams,
    ) -> nebula::Result<()> {
        self.write_encoded(output, image.width, image.height, self.encode(image, tone)?)
    }

    /// The image as this kind of file holds it: tone mapped to 8 or 16 bits, or linear.
    pub fn encode(&self, image: &nebula::Image, tone: &nebula::ToneParams) -> nebula::Result<Encoded> {
        Ok(match *self {
            Still::Png { sixteen: true } => Encoded::Rgb16(nebula::tonemap::to_rgb16(image, tone)?),
            Still::Png { sixteen: false } => Encoded::Rgb8(nebula::tonemap::to_rgb8(image, tone)?),
            Still::Exr(_) => Encoded::Linear(image.pixels.clone()),
        })
    }

    /// Writes pixels from [`Still::encode`] (or pieced together from several).
    pub fn write_encoded(
        &self,
        output: AtomicFile,
        width: u32,
        height: u32,
        pixels: Encoded,
    ) -> nebula::Result<()> {
        match (*self, pixels) {
            (Still::Png { .. }, Encoded::Rgb16(values)) => png::write_rgb16(output, width, height, &values),
            (Still::Png { .. }, Encoded::Rgb8(values)) => png::write_rgb8(output, width, height, &values),
            (Still::Exr(precision), Encoded::Linear(pixels)) => {
                nebula::io::exr::write_rgba(output, &nebula::Image { width, height, pixels }, precision)
            }
            _ => unreachable!("pixels are encoded for the kind of file they are written to"),
        }
    }

    /// The file name extension.
    pub fn extension(&self) -> &'static str {
        match self {
            Still::Png { .. } => "png",
            Still::Exr(_) => "exr",
        }
    }
}

/// Pixels as a kind of file holds them.
pub(crate) enum Encoded {
    Rgb8(Vec<u8>),
    Rgb16(Vec<u16>),
    Linear(Vec<[f32; 4]>),
}

impl Encoded {
    /// Square faces of side `size` put into the cells of one image (see
    /// [`nebula::skybox::assemble`]); cells without a face are black and, in linear light,
    /// transparent.
    pub fn assemble(faces: &[Encoded], cells: &[(u32, u32)], size: u32, grid: (u32, u32)) -> Encoded {
        fn all<'a, T>(faces: &'a [Encoded], pick: impl Fn(&'a Encoded) -> Option<&'a [T]>) -> Vec<&'a [T]> {
            faces.iter().map(|f| pick(f).expect("faces are encoded alike")).collect()
        }
        use nebula::skybox::assemble;
        match faces.first() {
            Some(Encoded::Rgb8(_)) => Encoded::Rgb8(assemble(
                &all(faces, |f| if let Encoded::Rgb8(v) = f { Some(v.as_slice()) } else { None }),
                cells,
                size,
                3,
                grid,
                0,
            )),
            Some(Encoded::Rgb16(_)) => Encoded::Rgb16(assemble(
                &all(faces, |f| if let Encoded::Rgb16(v) = f { Some(v.as_slice()) } else { None }),
                cells,
                size,
                3,
                grid,
                0,
            )),
            _ => Encoded::Linear(assemble(
                &all(faces, |f| if let Encoded::Linear(v) = f { Some(v.as_slice()) } else { None }),
                cells,
                size,
                1,
                grid,
                [0.0; 4],
            )),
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
            let (scene, auto_stars) = config::scene_with_flags(
                scene,
                config::SceneFlags {
                    gas: &args.gas,
                    bake: &args.bake,
                    look: &args.view.look,
                    view: Some(&args.view),
                    given,
                },
            )?;
            let star_seed = (!args.no_stars).then_some(scene.gas.seed);
            let bake = Bake { params: scene.emission, auto_stars, low_memory: args.memory.low_memory };
            let source = Source::Generate { gas: scene.gas, bake };
            (scene.camera, scene.render, scene.tone, None, star_seed, source)
        }
        None => {
            let (camera, render, tone) = config::view(&args.view)?;
            let aspect = render.width as f32 / render.height as f32;
            let framing = config::frames_the_light(&args.view).then_some(aspect);
            let star_seed = (args.view.look.preset.stars() && !args.no_stars).then_some(args.gas.seed);
            let source = Source::new(
                &args.gas,
                &args.bake,
                args.view.look.preset,
                args.density.as_deref(),
                args.emission.as_deref(),
            )?
            .low_memory(args.memory.low_memory)?;
            (camera, render, tone, framing, star_seed, source)
        }
    };
    let still = Still::of(&args)?;
    let gas = match &source {
        Source::Generate { gas, .. } => Some(gas.clone()),
        _ => None,
    };
    let streams = source.streams(render.fronts > 0.0, framing.is_some(), args.gpu)?;
    source.check_memory(Some((render.width, render.height)), render.fronts > 0.0, streams)?;
    let device = open_device(args.gpu, args.bake.bake, render.caster)?;
    let output = open_output(&args.output)?;
    let scene_output = args.save_scene.as_deref().map(open_scene_output).transpose()?;

    let report = Reporter::new(args.report.quiet, args.report.timings);
    let rays = u64::from(render.width) * u64::from(render.height) * u64::from(args.repeat.max(1));
    report.announce_cast(rays, render.step, device.is_some());
    let fronts = render.fronts > 0.0;
    let prepared = Prepared::new(device, source, fronts, (framing.is_some(), star_seed), &report)?;
    let camera = match framing {
        Some(aspect) => prepared.frame(&camera, aspect, &report),
        None => camera,
    };
    let mut image = None;
    for _ in 0..args.repeat.max(1) {
        image = Some(report.frame(|| prepared.cast(&camera, &render, &report))?);
    }
    let mut image = image.expect("at least one frame");
    prepared.finish(&mut image, &camera, render.step, &report)?;
    report.stage("write", || still.write(output, &image, &tone))?;
    save_scene(scene_output, || {
        Some(nebula::params::Scene {
            gas: gas?,
            emission: prepared.bake?,
            camera,
            render,
            tone,
            animation: None,
        })
    })?;
    report.print_timings();
    Ok(())
}

/// The GPU where `--gpu` asks for one (which bakes with the sweep only).
pub(crate) fn open_device(gpu: bool, bake: BakeMethod, caster: Caster) -> Result<Option<Device>, Failure> {
    if !gpu {
        return Ok(None);
    }
    if caster == Caster::Slices {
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

/// A scene file to render, refused with one line naming `--scene` and the key at fault.
fn read_scene(path: &Path) -> Result<nebula::params::Scene, Failure> {
    nebula::io::scene::read(path).map_err(|e| Failure(format!("--scene {e}")))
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
    let streams = streams_unless(&why_not, args.low_memory, || {
        memory::job_bytes(gas.size, Peak::OneVolume, None).is_none_or(|b| b > STREAM_ABOVE)
    })?;
    // Streamed, a few slices at a time are held (slabs of them, and the leaves, for OpenVDB).
    let peak = match (streams, format) {
        (false, _) => Peak::OneVolume,
        (true, VolumeFormat::Nrrd) => Peak::Slices,
        (true, VolumeFormat::Vdb) => Peak::VdbSlabs(nrrd::VolumeKind::Density),
    };
    check_memory(gas.size, &[peak], None, || format!("--size {}", gas.size))?;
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
    let source =
        Source::new(&s.gas, &s.bake, s.preset, s.density.as_deref(), None)?.low_memory(args.low_memory)?;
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
    s.bake.physical.model = Model::Physical;
    let source = Source::new(&s.gas, &s.bake, s.preset, s.density.as_deref(), None)?;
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

/// Whether a reason to hold the volumes whole applies, the reason, and what would stream.
pub(crate) type Unstreamable = (bool, &'static str, &'static str);

/// Whether a job streams: refused, naming why, where `--low-memory` asks but a reason in
/// `why_not` applies; otherwise where it asks, or `large()`.
pub(crate) fn streams_unless(
    why_not: &[Unstreamable],
    low_memory: bool,
    large: impl FnOnce() -> bool,
) -> Result<bool, Failure> {
    match why_not.iter().find(|(applies, _, _)| *applies) {
        Some((_, why, instead)) if low_memory => {
            Err(Failure(format!("--low-memory: cannot stream with {why}; expected {instead}")))
        }
        Some(_) => Ok(false),
        None => Ok(low_memory || large()),
    }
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
    let scene = match &args.scene {
        Some(path) => {
            let scene = read_scene(path)?;
            let flags = config::SceneFlags {
                gas: &args.gas,
                bake: &args.bake,
                look: &args.view.look,
                view: Some(&args.view),
                given,
            };
            let (mut scene, auto_stars) = config::scene_with_flags(scene, flags)?;
            if auto_stars > 0 {
                // `--star auto` beside a scene: placed from the scene's gas, as without one.
                let size = scene.gas.size;
                check_memory(size, &[Peak::OneVolume], None, || format!("--size {size}"))?;
                let density = nebula::generate(&scene.gas, &nebula::Silent)?;
                scene.emission.stars.splice(0..0, placed_stars(&density, auto_stars));
            }
            nebula_viewer::scene::check_viewable(&scene)
                .map_err(|e| Failure(format!("--scene {}: {e}", path.display())))?;
            scene
        }
        None => {
            if args.bake.bake != BakeMethod::Sweep {
                return Err(Failure(format!(
                    "--bake {}: the viewer re-bakes live with the sweep; render stills with the reference \
                     bake with `nebula render --bake exact`",
                    args.bake.bake.name()
                )));
            }
            let (mut camera, render, tone) = config::view(&args.view)?;
            let gas = config::gas(&args.gas, args.view.look.preset)?;
            let (mut emission, auto_stars) = config::emission(&args.bake, args.view.look.preset)?;
            let framing = config::frames_the_light(&args.view);
            if auto_stars > 0 || framing {
                // The star placed and the view framed once, from the gas the window will show; the
                // user moves them from there.
                check_memory(gas.size, &[bake_peak(&emission, auto_stars)], None, || {
                    format!("--size {}", gas.size)
                })?;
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
            Scene { gas, emission, camera, render, tone, animation: None }
        }
    };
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
    let size = scene.gas.size;
    check_memory(
        size,
        &[bake_peak(&scene.emission, 0), Peak::VolumeAndRenderCopy],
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
        orbit_degrees: args.orbit,
        stars: args.view.look.preset.stars() && !args.no_stars,
    };
    nebula_viewer::run(options).map_err(Failure)
}

/// What baking `emission` with `more` stars still to place holds at its peak, by its model.
#[cfg(feature = "viewer")]
fn bake_peak(emission: &nebula::EmissionParams, more: usize) -> Peak {
    match emission.model {
        Model::Physical => Peak::Ionizing(emission.stars.len() + more),
        Model::Thesis => Peak::TwoVolumes,
    }
}

/// `nebula view` in a build without the viewer.
#[cfg(not(feature = "viewer"))]
pub fn view(_args: crate::args::ViewerArgs, _given: &[String]) -> Result<(), Failure> {
    Err(Failure("view: this build has no viewer (built without the `viewer` feature)".into()))
}

/// An input file's error, prefixed with the option that named it.
pub(crate) fn input_error(flag: &str, e: Error) -> Failure {
    Failure(format!("{flag} {e}"))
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

/// `flag`'s file name lacks one of the `expected` extensions (".png or .exr"). A name that is
/// only an extension (`.png`, a hidden file with no extension) is told so.
pub(crate) fn wrong_extension(flag: &str, path: &Path, expected: &str) -> Failure {
    let name = path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    let mut extensions = expected.split([' ', ',']).filter(|e| e.starts_with('.'));
    let first = extensions.clone().next().unwrap_or(expected);
    if extensions.any(|e| e.eq_ignore_ascii_case(&name)) {
        return Failure(format!(
            "{flag}: '{}' is only an extension; expected a name before it, such as nebula{first}",
            path.display()
        ));
    }
    Failure(format!("{flag}: expected a file name ending in {expected}, got {}", path.display()))
}

/// Estimates the job's peak memory (the largest of its phases) and refuses it, before allocating,
/// if that exceeds what is available. `what` names the input that sets the size.
pub(crate) fn check_memory(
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

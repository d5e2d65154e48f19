//! `nebula skybox`: the sky seen from one point, rendered face by face through the same caster
//! as stills, and written in an engine's conventions (`nebula::skybox`).

use std::path::{Path, PathBuf};

use nebula::io::AtomicFile;
use nebula::skybox::{self, Apron, Engine, Layout};

use crate::args::SkyboxArgs;
use crate::config::{self, Opening};
use crate::jobs::{
    Encoded, Failure, Still, open_device, open_output, open_scene_output, prepare, save_scene,
};
use crate::report::Reporter;

/// A sky's faces, and its panorama, are large and many: their PNGs are deflated fast.
const FAST: nebula::io::png::Deflate = nebula::io::png::Deflate::Fast;

/// `nebula skybox`.
pub fn run(args: SkyboxArgs, given: &[String]) -> Result<(), Failure> {
    let engine = args.engine;
    let layout = args.layout.unwrap_or(engine.default_layout());
    if !engine.layouts().contains(&layout) {
        let takes: Vec<&str> = engine.layouts().iter().map(|l| l.name()).collect();
        return Err(Failure(format!(
            "--layout {}: the {} engine takes {}",
            layout.name(),
            engine.name(),
            takes.join(", ")
        )));
    }
    skybox::check_face_size(args.face_size)?;
    let size = args.face_size;
    let still = Still::for_output(&args.output, args.encoding.bit_depth, args.encoding.exr_precision)?;
    if engine == Engine::Unreal && !matches!(still, Still::Exr(_)) {
        return Err(Failure(format!(
            "--output: Unreal imports a lat-long cube map from HDR; expected a file name ending in .exr, got {}",
            args.output.display()
        )));
    }
    // The faces are rendered with an apron where they are resampled into a panorama.
    let apron = if layout == Layout::Equirect { Apron::BILINEAR } else { Apron::NONE };
    let side = size + 2 * apron.0;

    let typed = |name: &str| given.iter().any(|g| g == name);
    let flags = config::SceneFlags { gas: &args.gas, bake: &args.bake, look: &args.look, view: None, given };
    let opening = config::open(args.scene.as_deref(), flags, (None, None), args.no_stars)?;
    let options = nebula::pipeline::Options { framed: false, ..opening.options(opening.render.fronts > 0.0) };
    let Opening { source, camera, render, tone, sky, spikes, .. } = opening;
    let source = source.low_memory(args.memory.low_memory)?;
    // A scene's eye unless one is typed; its target (or down -z from the centre without a scene).
    let eye = if args.scene.is_none() || typed("eye") { nebula::Vec3::from(args.eye.0) } else { camera.eye };
    let target = if args.scene.is_some() { camera.target } else { nebula::Vec3::ZERO };
    let render = nebula::RenderParams { width: side, height: side, ..render };
    let faces = engine.faces();
    faces[0].frame.camera(eye, size, apron).0.validate()?;
    source.check_job(&options, args.gpu, Some((face_pixels_row(layout, side)?, 1)))?;
    let device = open_device(args.gpu, args.bake.bake, args.look.caster)?;
    // The faces (and the scene beside them) take their names together once all are written, or
    // none does: a failure or a signal on the fifth face leaves no sky of four.
    let together = nebula::io::CommitGroup::new();
    let scene_output =
        args.save_scene.as_deref().map(open_scene_output).transpose()?.map(|f| f.in_group(&together));
    let gas = source.gas().cloned();

    // Every file is opened before any work, so that an unwritable path fails first.
    let outputs: Vec<AtomicFile> = match layout {
        Layout::Faces => faces
            .iter()
            .map(|f| {
                open_output(&face_path(&args.output, f.name, still.extension()))
                    .map(|o| o.in_group(&together))
            })
            .collect::<Result<_, _>>()?,
        _ => vec![open_output(&args.output)?.in_group(&together)],
    };

    let report = Reporter::new(args.report.quiet, args.report.timings);
    report.announce_cast(6 * u64::from(side).pow(2), render.step, device.is_some());
    let nebula = prepare(device, source, options, &report)?;
    // The scene's camera looks from the eye toward the target it had (or down -z from the centre).
    let target = if (target - eye).length() > 1e-6 { target } else { eye + nebula::Vec3::NEG_Z };
    let camera = nebula::Camera { eye, target, ..nebula::Camera::default() };
    let saved = nebula::RenderParams { width: size, height: size, ..render.clone() };
    save_scene(scene_output, || {
        let (gas, emission) = (gas?, nebula.emission()?.clone());
        Some(nebula::params::Scene {
            sky,
            spikes,
            gas,
            emission,
            camera: camera.clone(),
            render: saved.clone(),
            tone: tone.clone(),
            animation: None,
        })
    })?;
    // Metered on the view from the eye to the target, so every face takes the same gain.
    let tone = match still.is_tone_mapped() {
        true => nebula.metered(&camera, &saved, &tone, &report)?,
        false => tone,
    };
    let mut outputs = outputs.into_iter();
    let mut encoded = Vec::new();
    let mut linear = Vec::new();
    for (k, face) in faces.iter().enumerate() {
        report.label(format!("face {} {}/6", face.name, k + 1));
        let image = report.frame(|| nebula.render_face(&face.frame, eye, (size, apron), &render, &report))?;
        match layout {
            Layout::Faces => {
                let output = outputs.next().expect("one file a face");
                report.stage("write", || still.write_deflated(output, &image, &tone, FAST))?;
            }
            Layout::Equirect => linear.push((face.frame, image)),
            _ => encoded.push(report.stage("encode", || still.encode(&image, &tone))?),
        }
    }
    if layout == Layout::Faces {
        together.commit_all()?;
        report.print_timings();
        return Ok(());
    }
    let output = outputs.next().expect("one file");
    if layout == Layout::Equirect {
        let panorama = engine.panorama();
        let image = report.stage("resample", || {
            skybox::resample_panorama(&linear, 2 * size, size, |u, v| panorama.direction(u, v))
        })?;
        drop(linear);
        report.stage("write", || still.write_deflated(output, &image, &tone, FAST))?;
    } else {
        let (cells, grid) = engine.cells(layout).expect("the engine takes this layout");
        let pixels = Encoded::assemble(&encoded, &cells, size, grid)?;
        drop(encoded);
        report.stage("write", || {
            still.write_encoded_deflated(output, grid.0 * size, grid.1 * size, pixels, FAST)
        })?;
    }
    together.commit_all()?;
    report.print_timings();
    Ok(())
}

/// `PATH_NAME.ext` for `-o PATH.ext`, with the stem's bytes kept as given (a name that is not
/// UTF-8 stays the user's, as `render` keeps it).
fn face_path(output: &Path, name: &str, extension: &str) -> PathBuf {
    let mut file = output.file_stem().map(std::ffi::OsStr::to_os_string).unwrap_or_default();
    file.push(format!("_{name}.{extension}"));
    output.with_file_name(file)
}

/// What a skybox holds of images, as one row of pixels for the memory estimate: one face at a
/// time for six files, every face encoded for a single image, every face in linear light and the
/// panorama for equirect.
fn face_pixels_row(layout: Layout, side: u32) -> Result<u32, Failure> {
    let face = u64::from(side) * u64::from(side);
    // In pixels of linear light, 16 bytes each; an encoded pixel is at most 6 bytes.
    let pixels = match layout {
        Layout::Faces => face,
        // Six faces and a panorama of two faces' pixels.
        Layout::Equirect => 8 * face,
        // One face in linear light, six encoded and the cells of the assembled image.
        Layout::Cross => face + (6 + 12) * face * 6 / 16,
        Layout::Strip | Layout::Grid => face + (6 + 6) * face * 6 / 16,
    };
    // The estimate takes an image's pixels as one row; no layout here needs 2^32 of them.
    u32::try_from(pixels).map_err(|_| Failure("--face-size: too large for any machine".into()))
}

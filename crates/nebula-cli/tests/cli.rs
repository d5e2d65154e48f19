//! The `nebula` command end to end: real files, real processes.

mod common;

use std::fs;
use std::path::Path;
use std::process::{Command, Output};

use common::{
    assert_ok, assert_refused, decode, files_in, nebula, nebula_with_threads, no_adapter_here,
    skipped_for_no_adapter, stderr,
};

const SMALL: &[&str] = &["--size", "16", "--width", "48", "--height", "36"];

#[test]
fn render_writes_a_nebula_png() {
    let dir = tempfile::tempdir().unwrap();
    // The default sky: faint, never pure black.
    assert_ok(&nebula(dir.path(), &render_args(&["--no-stars", "-o", "sky.png"])));
    let (_, _, sky) = decode(&dir.path().join("sky.png"));
    assert!(sky.chunks(3).all(|p| p != [0, 0, 0]), "a pure black pixel under the faint sky");
    let whole = ["--no-stars", "--sky", "black", "--framing", "whole", "-o", "small.png"];
    assert_ok(&nebula(dir.path(), &render_args(&whole)));
    let (w, h, rgb) = decode(&dir.path().join("small.png"));
    assert_eq!((w, h), (48, 36));
    let lit = rgb.chunks(3).filter(|p| p.iter().any(|&c| c > 10)).count();
    assert!(lit > 48 * 36 / 10, "only {lit} pixels are lit");
    // Framed whole, the corners of the frame look past the faded gas: black, with no sky behind.
    assert_eq!(&rgb[..3], &[0, 0, 0]);
    // The default hubble palette lights more than one channel, and the picture has structure.
    let lit_in = |k: usize| rgb.chunks(3).filter(|p| p[k] > 20).count();
    assert!((0..3).filter(|&k| lit_in(k) > 20).count() >= 2, "one colour only");
    let mean = rgb.iter().map(|&v| f64::from(v)).sum::<f64>() / rgb.len() as f64;
    let spread = (rgb.iter().map(|&v| (f64::from(v) - mean).powi(2)).sum::<f64>() / rgb.len() as f64).sqrt();
    assert!(spread > 10.0, "a nearly uniform picture: spread {spread}");
    assert_eq!(files_in(dir.path()).len(), 2, "stray files: {:?}", files_in(dir.path()));
}

fn render_args<'a>(extra: &[&'a str]) -> Vec<&'a str> {
    let mut v = vec!["render"];
    v.extend_from_slice(SMALL);
    v.extend_from_slice(extra);
    v
}

fn lit_fraction(path: &Path) -> f64 {
    let (_, _, rgb) = decode(path);
    rgb.chunks(3).filter(|p| p.iter().any(|&c| c > 25)).count() as f64 / (rgb.len() / 3) as f64
}

#[test]
fn auto_placement_lights_a_seed_the_centre_leaves_dark() {
    let dir = tempfile::tempdir().unwrap();
    // One fixed camera for all, so that only the star differs; no globules, which are seeded
    // from the stars' places and would dim each picture differently.
    let run = |extra: &[&str], name: &str| {
        let mut args =
            vec!["render", "--size", "48", "--width", "64", "--height", "48", "--seed", "2", "--timings"];
        args.extend_from_slice(&["--eye", "1.3,0.75,2.2", "--no-stars", "--sky", "black", "--globules", "0"]);
        args.extend_from_slice(extra);
        args.extend_from_slice(&["-o", name]);
        let out = nebula(dir.path(), &args);
        assert_ok(&out);
        (lit_fraction(&dir.path().join(name)), stderr(&out))
    };
    // Seed 2's centre is buried in dense gas: the star there lights little, and only faintly.
    let (centre, report) = run(&["--star", "0,0,0"], "centre.png");
    assert!(!report.contains("(auto)"), "{report}");
    // The default places the star from the gas, and says where.
    let (auto, report) = run(&[], "auto.png");
    assert!(auto > 0.10, "auto placement lit only {:.1} %", 100.0 * auto);
    assert!(centre < auto / 3.0, "the centre star lit {:.1} %, auto {:.1} %", 100.0 * centre, 100.0 * auto);
    let line = report.lines().find(|l| l.trim_start().starts_with("star ")).expect("the star's position");
    assert!(line.ends_with("(auto)"), "{line}");
    // A cluster: the same star first, then its companions, each reported.
    let (cluster, report) = run(&["--star", "auto:3"], "cluster.png");
    let placed: Vec<&str> = report.lines().filter(|l| l.trim_start().starts_with("star ")).collect();
    assert_eq!(placed.len(), 3, "{report}");
    assert_eq!(placed[0], line);
    assert!(cluster >= auto, "the cluster lit {cluster:.3} against the lone star's {auto:.3}");
    let (same, _) = run(&["--star", "auto"], "auto2.png");
    assert_eq!(
        fs::read(dir.path().join("auto.png")).unwrap(),
        fs::read(dir.path().join("auto2.png")).unwrap()
    );
    assert_eq!(same, auto);
    // The thesis keeps its star at the centre.
    let (_, report) = run(&["--preset", "thesis"], "thesis.png");
    assert!(!report.contains("(auto)"), "{report}");
    run(&["--preset", "thesis", "--star", "0,0,0"], "thesis-centre.png");
    assert_eq!(
        fs::read(dir.path().join("thesis.png")).unwrap(),
        fs::read(dir.path().join("thesis-centre.png")).unwrap()
    );
}

#[test]
fn a_saved_scene_renders_the_same_image_again() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    // The default: the star placed from the gas, the camera framed, stars drawn.
    let out = nebula(d, &render_args(&["--timings", "--seed", "7", "--save-scene", "s.toml", "-o", "a.png"]));
    assert_ok(&out);
    let scene = nebula::io::scene::read(&d.join("s.toml")).unwrap();
    // As placed and as framed: the positions --timings prints.
    let printed = |key: &str| {
        let line = stderr(&out).lines().find(|l| l.trim_start().starts_with(key)).unwrap().to_string();
        let numbers: Vec<f32> = line
            .split(|c: char| !(c.is_ascii_digit() || c == '.' || c == '-' || c == 'e'))
            .filter_map(|t| t.parse().ok())
            .collect();
        numbers
    };
    let star = scene.emission.stars[0].position;
    assert_eq!(printed("star "), vec![star.x, star.y, star.z]);
    let (eye, target) = (scene.camera.eye, scene.camera.target);
    assert_eq!(printed("camera "), vec![eye.x, eye.y, eye.z, target.x, target.y, target.z]);
    assert_eq!((scene.gas.seed, scene.gas.size, scene.render.width), (7, 16, 48));
    assert_ok(&nebula(d, &["render", "--scene", "s.toml", "-o", "b.png"]));
    assert_eq!(fs::read(d.join("a.png")).unwrap(), fs::read(d.join("b.png")).unwrap());
    // The thesis, whose scene draws no stars only when asked.
    assert_ok(&nebula(d, &render_args(&["--preset", "thesis", "--save-scene", "t.toml", "-o", "t.png"])));
    assert_ok(&nebula(d, &["render", "--scene", "t.toml", "--no-stars", "-o", "t2.png"]));
    assert_eq!(fs::read(d.join("t.png")).unwrap(), fs::read(d.join("t2.png")).unwrap());
    // A scene saved from a scene is the same scene.
    assert_ok(&nebula(d, &["render", "--scene", "s.toml", "--save-scene", "again.toml", "-o", "c.png"]));
    assert_eq!(
        fs::read_to_string(d.join("again.toml")).unwrap(),
        fs::read_to_string(d.join("s.toml")).unwrap()
    );

    fs::write(d.join("bad.toml"), "[gas]\nseed = \"five\"\n").unwrap();
    let out = nebula(d, &["render", "--scene", "bad.toml", "-o", "x.png"]);
    assert_eq!(out.status.code(), Some(2));
    assert!(
        stderr(&out).contains("gas.seed") && stderr(&out).trim_end().lines().count() == 1,
        "{}",
        stderr(&out)
    );
    assert!(!d.join("x.png").exists());
    assert_refused(&["render", "--scene", "missing.toml"], "missing.toml");
    assert_refused(&["render", "--scene", "s.toml", "--preset", "thesis"], "--preset");

    // Flags typed beside a scene override its values, and only those.
    let text = fs::read_to_string(d.join("s.toml")).unwrap();
    assert!(text.contains("seed = 7\n"), "{text}");
    fs::write(d.join("s9.toml"), text.replace("seed = 7\n", "seed = 9\n")).unwrap();
    assert_ok(&nebula(d, &["render", "--scene", "s9.toml", "-o", "nine.png"]));
    let over = ["render", "--scene", "s.toml", "--seed", "9", "--width", "30", "--star", "0.2,0,0"];
    assert_ok(&nebula(d, &[&over[..], &["--save-scene", "over.toml", "-o", "over.png"]].concat()));
    let over_scene = nebula::io::scene::read(&d.join("over.toml")).unwrap();
    let expected = nebula::params::Scene {
        gas: nebula::GasParams { seed: 9, ..scene.gas.clone() },
        emission: nebula::EmissionParams {
            stars: vec![nebula::Star::at(nebula::Vec3::new(0.2, 0.0, 0.0))],
            ..scene.emission.clone()
        },
        render: nebula::RenderParams { width: 30, ..scene.render.clone() },
        ..scene.clone()
    };
    assert_eq!(over_scene, expected);
    assert_eq!(decode(&d.join("over.png")).0, 30);
    assert_ok(&nebula(d, &["render", "--scene", "s.toml", "--seed", "9", "-o", "seed9.png"]));
    assert_eq!(fs::read(d.join("seed9.png")).unwrap(), fs::read(d.join("nine.png")).unwrap());
    let out = nebula(d, &["render", "--scene", "s.toml", "--fronts", "9", "-o", "bad.png"]);
    assert_eq!(out.status.code(), Some(2));
    assert!(stderr(&out).starts_with("error: --fronts: "), "{}", stderr(&out));
    assert!(!d.join("bad.png").exists());
    assert_refused(&["render", "--save-scene", "s.txt"], "--save-scene");
    assert_refused(&["render", "--density", "bad.nrrd", "--save-scene", "s.toml"], "--save-scene");
    assert_refused(&["view", "--save-scene", "s.txt"], "--save-scene");
}

#[test]
fn exr_stills_hold_the_linear_light_and_opacity() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let thesis = ["--preset", "thesis"];
    assert_ok(&nebula(d, &render_args(&[&thesis[..], &["-o", "thesis.png"]].concat())));
    assert_ok(&nebula(
        d,
        &render_args(&[&thesis[..], &["--exr-precision", "float", "-o", "float.exr"]].concat()),
    ));
    assert_ok(&nebula(d, &render_args(&[&thesis[..], &["-o", "half.exr"]].concat())));
    let (_, _, png) = decode(&d.join("thesis.png"));
    // The thesis writes round(255 clamp(v)) of linear light: the float file gives back its PNG.
    let level = |v: f32| (v.clamp(0.0, 1.0) * 255.0).round() as u8;
    let float = nebula::io::exr::load_rgba(d.join("float.exr")).unwrap();
    assert_eq!((float.width, float.height), (48, 36));
    let rgb: Vec<u8> = float.pixels.iter().flat_map(|p| [p[0], p[1], p[2]].map(level)).collect();
    assert_eq!(rgb, png);
    // Half precision: within a level, and the same picture.
    let half = nebula::io::exr::load_rgba(d.join("half.exr")).unwrap();
    let rgb: Vec<u8> = half.pixels.iter().flat_map(|p| [p[0], p[1], p[2]].map(level)).collect();
    assert!(rgb.iter().zip(&png).all(|(a, b)| a.abs_diff(*b) <= 1));
    // A is the accumulated opacity: in [0, 1], and the cloud is partly opaque.
    assert!(float.pixels.iter().all(|p| (0.0..=1.0).contains(&p[3])));
    assert!(float.pixels.iter().any(|p| p[3] > 0.05));
    // The default look is scene-referred: the light before exposure, curve and dither, which
    // lift faint gas in the PNG above its linear value (by 1.45 in total here).
    assert_ok(&nebula(d, &render_args(&["--no-stars", "--exr-precision", "float", "-o", "default.exr"])));
    assert_ok(&nebula(d, &render_args(&["--no-stars", "--dither", "off", "-o", "default.png"])));
    let light = nebula::io::exr::load_rgba(d.join("default.exr")).unwrap();
    let (_, _, shown) = decode(&d.join("default.png"));
    let linear: Vec<u8> = light.pixels.iter().flat_map(|p| [p[0], p[1], p[2]].map(level)).collect();
    let (sum_linear, sum_shown) =
        (linear.iter().map(|&v| u64::from(v)).sum::<u64>(), shown.iter().map(|&v| u64::from(v)).sum::<u64>());
    assert!(
        sum_linear > 0 && 5 * sum_shown > 6 * sum_linear,
        "{sum_linear} linear against {sum_shown} shown"
    );
    // An independent reader: OpenEXR's own exrheader, where it is installed (CI installs it).
    if have_tool("exrheader") {
        let out = Command::new("exrheader").arg(d.join("half.exr")).output().unwrap();
        let header = String::from_utf8_lossy(&out.stdout);
        assert!(out.status.success(), "{header}");
        assert!(header.contains("zip, multi-scanline blocks"), "{header}");
        assert!(header.contains("increasing y"), "{header}");
        assert!(!header.contains("tiles"), "{header}");
        for channel in ["A, 16-bit floating-point", "B, 16-bit floating-point", "R, 16-bit floating-point"] {
            assert!(header.contains(channel), "{channel}: {header}");
        }
        let out = Command::new("exrheader").arg(d.join("float.exr")).output().unwrap();
        assert!(String::from_utf8_lossy(&out.stdout).contains("G, 32-bit floating-point"));
        // OpenEXR's library decodes every pixel and writes them again, tiled: the same values.
        let out =
            Command::new("exrmaketiled").arg(d.join("float.exr")).arg(d.join("tiled.exr")).output().unwrap();
        assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
        let tiled = nebula::io::exr::load_rgba(d.join("tiled.exr")).unwrap();
        assert_eq!(tiled.pixels, float.pixels);
    }
    assert_refused(&["render", "--bit-depth", "16", "-o", "a.exr"], "--bit-depth");
    assert_refused(&["render", "--exr-precision", "float", "-o", "a.png"], "--exr-precision");
    assert_refused(&["render", "--exr-precision", "double", "-o", "a.exr"], "--exr-precision");
    assert_refused(&["render", "-o", "a.tiff"], "--output");
}

#[test]
fn pngs_are_dithered_at_8_bits_and_exact_at_16() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    assert_ok(&nebula(d, &render_args(&["--no-stars", "-o", "dithered.png"])));
    assert_ok(&nebula(d, &render_args(&["--no-stars", "--dither", "off", "-o", "plain.png"])));
    assert_ok(&nebula(d, &render_args(&["--no-stars", "--bit-depth", "16", "-o", "deep.png"])));
    let (_, _, dithered) = decode(&d.join("dithered.png"));
    let (_, _, plain) = decode(&d.join("plain.png"));
    // The default dithers: levels move by at most one, and many do.
    let moved = dithered.iter().zip(&plain).filter(|(a, b)| a != b).count();
    assert!(dithered.iter().zip(&plain).all(|(a, b)| a.abs_diff(*b) <= 1));
    assert!(moved > plain.len() / 10, "{moved} of {} values dithered", plain.len());
    // Sixteen bits a channel, each within half an 8-bit level of the plain image's.
    let bytes = fs::read(d.join("deep.png")).unwrap();
    assert_eq!((&bytes[12..16], bytes[24], bytes[25]), (&b"IHDR"[..], 16, 2), "16-bit truecolour");
    let mut reader = png::Decoder::new(std::io::Cursor::new(bytes)).read_info().unwrap();
    let mut buf = vec![0; reader.output_buffer_size().unwrap()];
    reader.next_frame(&mut buf).unwrap();
    let deep: Vec<u16> = buf.chunks_exact(2).map(|b| u16::from_be_bytes([b[0], b[1]])).collect();
    assert_eq!(deep.len(), plain.len());
    for (&d16, &d8) in deep.iter().zip(&plain) {
        assert!((f64::from(d16) / 257.0 - f64::from(d8)).abs() <= 0.5 + 1e-3, "{d16} against {d8}");
    }
    // Frames of a still camera are the same bytes: the pattern is fixed per pixel.
    assert_ok(&nebula(d, &render_args(&["--no-stars", "-o", "again.png"])));
    assert_eq!(fs::read(d.join("again.png")).unwrap(), fs::read(d.join("dithered.png")).unwrap());
    assert_refused(&["render", "--bit-depth", "12"], "--bit-depth");
    assert_refused(&["render", "--dither", "maybe"], "--dither");
}

#[test]
fn fronts_at_render_time_change_the_default_and_zero_bakes_them() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    // One exposure for all, unmetered: the fronts' light is compared as it is.
    for (fronts, file) in [("0", "baked.png"), ("2", "fronts.png"), ("4", "more.png")] {
        assert_ok(&nebula(
            d,
            &render_args(&["--no-stars", "--meter", "off", "--fronts", fronts, "-o", file]),
        ));
    }
    // The default is 2.
    assert_ok(&nebula(d, &render_args(&["--no-stars", "--meter", "off", "-o", "default.png"])));
    assert_eq!(fs::read(d.join("default.png")).unwrap(), fs::read(d.join("fronts.png")).unwrap());
    let (_, _, baked) = decode(&d.join("baked.png"));
    let (_, _, fronts) = decode(&d.join("fronts.png"));
    let (_, _, more) = decode(&d.join("more.png"));
    // The same nebula, lit alike: close in PSNR, yet not the same pixels; and the amount moves
    // the fronts.
    let near = nebula::sys::compare::psnr_u8(&baked, &fronts);
    assert!(near > 20.0 && near < 60.0, "{near:.1} dB");
    assert!(nebula::sys::compare::psnr_u8(&fronts, &more) < 60.0);
}

#[test]
fn two_stars_light_more_than_either_and_the_gpu_agrees() {
    let dir = tempfile::tempdir().unwrap();
    let run = |stars: &[&str], name: &str, gpu: bool| -> Option<f64> {
        let mut args = vec!["render", "-q", "--size", "48", "--width", "64", "--height", "48", "--seed", "2"];
        // Unmetered: the light itself is compared.
        args.extend_from_slice(&["--eye", "1.3,0.75,2.2", "--no-stars", "--meter", "off"]);
        for s in stars {
            args.extend_from_slice(&["--star", s]);
        }
        // The GPU casts rays: the CPU's rays are its twin.
        args.push(if gpu { "--gpu" } else { "--caster=rays" });
        args.extend_from_slice(&["-o", name]);
        let out = nebula(dir.path(), &args);
        if gpu && skipped_for_no_adapter("two_stars_…_the_gpu_agrees", &out) {
            return None;
        }
        assert_ok(&out);
        Some(lit_fraction(&dir.path().join(name)))
    };
    let (a, b) = ("-0.3,-0.3,0.3", "0.3,0.3,-0.3,0.8");
    let left = run(&[a], "a.png", false).unwrap();
    let right = run(&[b], "b.png", false).unwrap();
    let both = run(&[a, b], "both.png", false).unwrap();
    assert!(both > left.max(right) + 0.02, "lit: {left:.3} and {right:.3} alone, {both:.3} together");
    if run(&[a, b], "both-gpu.png", true).is_some() {
        let (_, _, cpu) = decode(&dir.path().join("both.png"));
        let (_, _, gpu) = decode(&dir.path().join("both-gpu.png"));
        let psnr = nebula::sys::compare::psnr_u8(&cpu, &gpu);
        assert!(psnr > 40.0, "two stars on the GPU: {psnr:.1} dB");
    }
}

#[test]
fn the_default_camera_frames_the_light_unless_placed() {
    let dir = tempfile::tempdir().unwrap();
    let run = |extra: &[&str], name: &str| {
        let mut args =
            vec!["render", "--size", "48", "--width", "64", "--height", "48", "--seed", "4", "--timings"];
        // A small nebula, which the fixed view shows small; unmetered, as the cameras are compared.
        args.extend_from_slice(&["--no-stars", "--fade-radius", "0.5", "--meter", "off"]);
        args.extend_from_slice(extra);
        args.extend_from_slice(&["-o", name]);
        let out = nebula(dir.path(), &args);
        assert_ok(&out);
        (lit_fraction(&dir.path().join(name)), stderr(&out))
    };
    let (framed, report) = run(&[], "framed.png");
    assert!(
        report.lines().any(|l| l.trim_start().starts_with("camera eye") && l.ends_with("(framed)")),
        "{report}"
    );
    // The framed nebula fills more of the picture than the fixed view's.
    let (fixed, report) = run(&["--eye", "1.3,0.75,2.2"], "fixed.png");
    assert!(!report.contains("(framed)"), "{report}");
    assert!(framed > 1.3 * fixed, "framed {:.1} % against fixed {:.1} %", 100.0 * framed, 100.0 * fixed);
    let (_, report) = run(&["--target", "0,0.1,0"], "target.png");
    assert!(!report.contains("(framed)"), "{report}");
    let (_, report) = run(&["--preset", "thesis"], "thesis.png");
    assert!(!report.contains("(framed)"), "{report}");
}

#[test]
fn stars_shine_through_clear_sky_and_not_through_dust() {
    let dir = tempfile::tempdir().unwrap();
    let run = |extra: &[&str], name: &str| {
        let mut args = vec!["render", "--size", "32", "--width", "160", "--height", "120", "--seed", "3"];
        args.extend_from_slice(extra);
        args.extend_from_slice(&["-o", name]);
        assert_ok(&nebula(dir.path(), &args));
        decode(&dir.path().join(name)).2
    };
    // Without the sky, so that the stars land on black.
    let with = run(&["--sky", "black"], "stars.png");
    let without = run(&["--no-stars", "--sky", "black"], "none.png");
    // Stars add light, and some of it lands on sky that is black without them.
    let sum = |v: &[u8]| v.iter().map(|&c| u64::from(c)).sum::<u64>();
    assert!(sum(&with) > sum(&without));
    let new_points = with
        .chunks(3)
        .zip(without.chunks(3))
        .filter(|(a, b)| b == &[0, 0, 0] && a.iter().any(|&c| c > 40))
        .count();
    assert!(new_points > 20, "only {new_points} star pixels on the black sky");
    // The thesis draws none.
    let thesis = run(&["--preset", "thesis"], "thesis.png");
    let thesis_bare = run(&["--preset", "thesis", "--no-stars"], "thesis-bare.png");
    assert_eq!(thesis, thesis_bare);
}

#[test]
fn hoo_natural_and_custom_colours_colour_the_elements() {
    let dir = tempfile::tempdir().unwrap();
    let run = |extra: &[&str], name: &str| {
        let mut args =
            vec!["render", "--size", "24", "--width", "48", "--height", "36", "--no-stars", "--sky", "black"];
        args.extend_from_slice(extra);
        args.extend_from_slice(&["-o", name]);
        assert_ok(&nebula(dir.path(), &args));
        decode(&dir.path().join(name)).2
    };
    // Oxygen alone is green and blue in equal measure: so is every pixel.
    let hoo = run(&["--palette", "hoo"], "hoo.png");
    assert!(hoo.chunks(3).all(|p| p[1] == p[2]), "a pixel whose green and blue differ");
    assert!(hoo.chunks(3).any(|p| p[0] > 20) && hoo.chunks(3).any(|p| p[2] > 20));
    // Pure red hydrogen and black oxygen and sulfur are the hydrogen palette.
    let custom = run(&["--colors", "ff0000,000000,#000000"], "custom.png");
    let hydrogen = run(&["--palette", "hydrogen"], "hydrogen.png");
    assert!(custom.iter().zip(&hydrogen).all(|(a, b)| a.abs_diff(*b) <= 1));
    // True colour: [O III]'s teal (green above red) and the Balmer lines' pink (red above green,
    // blue above green from Hβ), where the Hubble palette shows blue and green.
    let natural = run(&["--palette", "natural"], "natural.png");
    let teal = natural.chunks(3).filter(|p| p[1] > 40 && p[1] > p[0].saturating_add(20)).count();
    let pink =
        natural.chunks(3).filter(|p| p[0] > 40 && p[0] > p[1].saturating_add(20) && p[2] > p[1]).count();
    assert!(teal > 20 && pink > 20, "{teal} teal and {pink} pink pixels");
    // Baked as the Hubble palette, coloured per pixel: the same pixels lit.
    let sho = run(&[], "sho.png");
    let lit = |rgb: &[u8]| rgb.chunks(3).filter(|p| p.iter().any(|&c| c > 10)).count() as f64;
    assert!((lit(&natural) / lit(&sho) - 1.0).abs() < 0.15, "{} vs {} lit", lit(&natural), lit(&sho));
}

#[test]
fn the_hydrogen_palette_is_red_only() {
    let dir = tempfile::tempdir().unwrap();
    assert_ok(&nebula(
        dir.path(),
        &render_args(&["--palette", "hydrogen", "--preset", "thesis", "-o", "h.png"]),
    ));
    let (_, _, rgb) = decode(&dir.path().join("h.png"));
    assert!(rgb.chunks(3).all(|p| p[1] == 0 && p[2] == 0));
    assert!(rgb.chunks(3).any(|p| p[0] > 0));
}

#[test]
fn output_is_identical_for_one_and_two_threads() {
    let dir = tempfile::tempdir().unwrap();
    for (threads, name) in [("1", "one.png"), ("2", "two.png")] {
        assert_ok(&nebula_with_threads(dir.path(), threads, &render_args(&["--seed", "77", "-o", name])));
    }
    assert_eq!(fs::read(dir.path().join("one.png")).unwrap(), fs::read(dir.path().join("two.png")).unwrap());
    for (threads, name) in [("1", "one.nrrd"), ("2", "two.nrrd")] {
        assert_ok(&nebula_with_threads(
            dir.path(),
            threads,
            &["export", "emission", "--size", "16", "-o", name],
        ));
    }
    assert_eq!(
        fs::read(dir.path().join("one.nrrd")).unwrap(),
        fs::read(dir.path().join("two.nrrd")).unwrap()
    );
}

#[test]
fn the_slice_caster_renders_the_rays_picture_faster_and_the_same_on_any_thread_count() {
    // `--caster slices` on the thesis's volume: within the fidelity bound of the rays (in 8-bit
    // levels), not their bits, and the same bytes on one thread and two.
    let dir = tempfile::tempdir().unwrap();
    let args = |caster: &'static str, name: &'static str| {
        vec![
            "render", "--preset", "thesis", "--size", "96", "--width", "160", "--height", "120", "--caster",
            caster, "-o", name,
        ]
    };
    assert_ok(&nebula(dir.path(), &args("rays", "rays.png")));
    for (threads, name) in [("1", "one.png"), ("2", "two.png")] {
        assert_ok(&nebula_with_threads(dir.path(), threads, &args("slices", name)));
    }
    let (one, two) =
        (fs::read(dir.path().join("one.png")).unwrap(), fs::read(dir.path().join("two.png")).unwrap());
    assert_eq!(one, two, "the slice caster's image depends on the thread count");
    let (_, _, rays) = decode(&dir.path().join("rays.png"));
    let (_, _, slices) = decode(&dir.path().join("one.png"));
    assert_ne!(rays, slices, "slices are not the rays' bits");
    let squared: f64 = rays.iter().zip(&slices).map(|(&a, &b)| (f64::from(a) - f64::from(b)).powi(2)).sum();
    let psnr = 10.0 * (255.0f64.powi(2) / (squared / rays.len() as f64)).log10();
    assert!(psnr >= 45.0, "slices against rays: {psnr:.1} dB");
}

#[test]
fn low_memory_renders_the_same_bytes() {
    // The streamed pipeline (the gas made slice by slice, neither it nor the emission held) against
    // the whole-volume one: thesis at its defaults but small, a look with several stars off the
    // centre and coupled gas, and a skybox.
    let dir = tempfile::tempdir().unwrap();
    let thesis: &[&str] =
        &["render", "--preset", "thesis", "--size", "40", "--width", "96", "--height", "72"];
    let look: &[&str] = &[
        "render",
        "--size",
        "33",
        "--width",
        "64",
        "--height",
        "48",
        "--star",
        "0.3,-0.2,0.1",
        "--star=-0.6,0.5,0.9,0.5",
        "--fronts",
        "0",
        // The sculpted gas needs the depths whole (the streamed bake does not sculpt yet).
        "--sculpt",
        "0",
        "--warp",
        "0",
        "--eye",
        "0.4,2.5,1.5",
        "--coupling",
        "0.5",
        "--no-stars",
    ];
    let skybox: &[&str] =
        &["skybox", "--size", "24", "--face-size", "16", "--preset", "thesis", "--layout", "cross"];
    for (k, args) in [thesis, look, skybox].into_iter().enumerate() {
        let (whole, low) = (format!("whole{k}.png"), format!("low{k}.png"));
        assert_ok(&nebula(dir.path(), &[args, &["-o", &whole]].concat()));
        let out = nebula(dir.path(), &[args, &["--low-memory", "-o", &low, "--timings"]].concat());
        assert_ok(&out);
        assert!(
            stderr(&out).contains("streamed slice by slice"),
            "{args:?} did not stream: {}",
            stderr(&out)
        );
        let unasked = nebula(dir.path(), &[args, &["-o", "again.png", "--timings"]].concat());
        assert!(!stderr(&unasked).contains("streamed"), "{args:?} streamed unasked: {}", stderr(&unasked));
        let (a, b) = (fs::read(dir.path().join(&whole)).unwrap(), fs::read(dir.path().join(&low)).unwrap());
        assert!(a == b, "{args:?}: --low-memory changed the image");
    }
    // Ionizing stars drawn over a streamed render are dimmed through the caster's 16-bit copy:
    // at most a level apart.
    let starry = &look[..look.len() - 1];
    assert_ok(&nebula(dir.path(), &[starry, &["-o", "stars.png"]].concat()));
    assert_ok(&nebula(dir.path(), &[starry, &["--low-memory", "-o", "stars-low.png"]].concat()));
    let (_, _, a) = decode(&dir.path().join("stars.png"));
    let (_, _, b) = decode(&dir.path().join("stars-low.png"));
    let worst = a.iter().zip(&b).map(|(&p, &q)| p.abs_diff(q)).max().unwrap();
    assert!(worst <= 1, "ionizing stars differ by {worst} levels");
    // An orbit's frames, streamed once and rendered from the one copy.
    let orbit: &[&str] = &[
        "animate",
        "--preset",
        "thesis",
        "--size",
        "24",
        "--width",
        "32",
        "--height",
        "24",
        "--orbit",
        "0.5",
        "--duration",
        "0.5",
        "--fps",
        "6",
    ];
    assert_ok(&nebula(dir.path(), &[orbit, &["-o", "whole-%d.png"]].concat()));
    let out = nebula(dir.path(), &[orbit, &["--low-memory", "-o", "low-%d.png", "--timings"]].concat());
    assert_ok(&out);
    assert!(stderr(&out).contains("streamed slice by slice"), "the orbit did not stream: {}", stderr(&out));
    for k in 0..3 {
        let (a, b) = (
            fs::read(dir.path().join(format!("whole-{k}.png"))).unwrap(),
            fs::read(dir.path().join(format!("low-{k}.png"))).unwrap(),
        );
        assert!(a == b, "--low-memory changed frame {k} of the orbit");
    }
}

#[test]
fn low_memory_exports_the_same_bytes() {
    let dir = tempfile::tempdir().unwrap();
    let cases: [&[&str]; 3] = [
        &["export", "density", "--preset", "thesis", "--size", "37"],
        &["export", "density", "--size", "20", "--warp", "0", "--coupling", "0.7"],
        &[
            "export",
            "emission",
            "--preset",
            "thesis",
            "--size",
            "29",
            "--star",
            "0.2,0.3,-0.4",
            "--star=-1.5,0.1,0.9,0.6",
        ],
    ];
    // OpenVDB's streamed writer puts each leaf's buffer at its offset, in two passes.
    for (args, extension) in cases.iter().flat_map(|args| [(args, "nrrd"), (args, "vdb")]) {
        let (whole, low) = (format!("whole.{extension}"), format!("low.{extension}"));
        assert_ok(&nebula(dir.path(), &[args, &["-o", whole.as_str()][..]].concat()));
        let out =
            nebula(dir.path(), &[args, &["--low-memory", "-o", low.as_str(), "--timings"][..]].concat());
        assert_ok(&out);
        assert!(
            stderr(&out).contains("streamed slice by slice"),
            "{args:?} did not stream: {}",
            stderr(&out)
        );
        let (a, b) = (fs::read(dir.path().join(&whole)).unwrap(), fs::read(dir.path().join(&low)).unwrap());
        assert!(a == b, "{args:?}: --low-memory changed the .{extension} file");
    }
}

#[test]
fn exported_volumes_render_like_the_direct_path() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let scene = ["--size", "16", "--seed", "5"];
    let bake = ["--star", "0.2,0.1,0", "--palette", "hydrogen"];
    let view = ["--width", "40", "--height", "30", "--preset", "thesis"];

    let mut direct = vec!["render"];
    direct.extend(scene.iter().chain(&bake).chain(&view));
    direct.extend(["-o", "direct.png"]);
    assert_ok(&nebula(d, &direct));

    let mut density = vec!["export", "density", "--preset", "thesis"];
    density.extend(scene);
    density.extend(["-o", "gas.nrrd"]);
    assert_ok(&nebula(d, &density));
    let mut from_density = vec!["render", "--density", "gas.nrrd"];
    from_density.extend(bake.iter().chain(&view));
    from_density.extend(["-o", "via-density.png"]);
    assert_ok(&nebula(d, &from_density));

    let mut emission = vec!["export", "emission", "--density", "gas.nrrd", "--preset", "thesis"];
    emission.extend(bake);
    emission.extend(["-o", "light.nrrd"]);
    assert_ok(&nebula(d, &emission));
    let mut from_emission = vec!["render", "--emission", "light.nrrd"];
    from_emission.extend(view);
    from_emission.extend(["-o", "via-emission.png"]);
    assert_ok(&nebula(d, &from_emission));

    let direct = fs::read(d.join("direct.png")).unwrap();
    assert_eq!(direct, fs::read(d.join("via-density.png")).unwrap());
    assert_eq!(direct, fs::read(d.join("via-emission.png")).unwrap());
}

#[test]
fn nrrd_export_has_the_documented_header() {
    let dir = tempfile::tempdir().unwrap();
    assert_ok(&nebula(dir.path(), &["export", "density", "--size", "8", "-o", "d.nrrd"]));
    let bytes = fs::read(dir.path().join("d.nrrd")).unwrap();
    let end = bytes.windows(2).position(|w| w == b"\n\n").unwrap() + 2;
    let header = String::from_utf8(bytes[..end].to_vec()).unwrap();
    for line in
        ["NRRD0004", "type: float", "dimension: 4", "sizes: 4 8 8 8", "encoding: raw", "endian: little"]
    {
        assert!(header.lines().any(|l| l == line), "missing {line}");
    }
    assert!(header.contains("space directions: none (0.25,0,0) (0,0.25,0) (0,0,0.25)"));
    assert!(header.contains("space origin: (-0.875,-0.875,-0.875)"));
    assert_eq!(bytes.len() - end, 8 * 8 * 8 * 16);
}

#[test]
fn timings_name_each_stage() {
    let dir = tempfile::tempdir().unwrap();
    let out = nebula(dir.path(), &render_args(&["--timings", "-o", "t.png"]));
    assert_ok(&out);
    let text = stderr(&out);
    for stage in ["generate", "bake", "render", "write", "total"] {
        assert!(text.lines().any(|l| l.trim_start().starts_with(stage)), "no {stage} in {text}");
    }
    // Without --timings nothing but errors reaches stderr.
    let quiet = nebula(dir.path(), &render_args(&["--quiet", "-o", "q.png"]));
    assert_ok(&quiet);
    assert!(quiet.stderr.is_empty());
}

#[test]
fn repeat_reports_the_median_frame() {
    let dir = tempfile::tempdir().unwrap();
    let out = nebula(dir.path(), &render_args(&["--repeat", "3", "--timings", "-o", "r.png"]));
    assert_ok(&out);
    assert!(stderr(&out).contains("median of 3 frames"), "{}", stderr(&out));
}

#[test]
fn every_simd_level_writes_the_same_bytes() {
    let dir = tempfile::tempdir().unwrap();
    let run = |level: &str, name: &str| {
        let out = Command::new(env!("CARGO_BIN_EXE_nebula"))
            .current_dir(dir.path())
            .env("NEBULA_SIMD", level)
            .args(render_args(&["--seed", "12", "--timings", "-o", name]))
            .output()
            .unwrap();
        assert_ok(&out);
        (fs::read(dir.path().join(name)).unwrap(), stderr(&out))
    };
    let (scalar, report) = run("scalar", "scalar.png");
    assert!(report.contains("      simd scalar"), "{report}");
    for level in [nebula::sys::simd::Level::Avx2, nebula::sys::simd::Level::Avx512] {
        let name = level.name();
        if !level.is_supported() {
            // NEBULA_SIMD caps the level: here it would quietly run a lower one.
            let reason = format!("this CPU cannot run the {name} kernels");
            nebula_testkit::skip(
                "every_simd_level_writes_the_same_bytes",
                &reason,
                nebula_testkit::REQUIRE_SIMD,
            );
            continue;
        }
        let (bytes, report) = run(name, &format!("{name}.png"));
        assert!(
            report.contains(&format!("      simd {name}")),
            "NEBULA_SIMD={name} ran at another level: {report}"
        );
        assert_eq!(bytes, scalar, "{name}");
    }
    let bad =
        Command::new(env!("CARGO_BIN_EXE_nebula")).env("NEBULA_SIMD", "sse9").arg("--help").output().unwrap();
    assert_eq!(bad.status.code(), Some(2));
}

#[test]
fn every_subcommand_has_help() {
    let dir = tempfile::tempdir().unwrap();
    for args in [
        &["--help"][..],
        &["render", "--help"],
        &["export", "--help"],
        &["export", "density", "--help"],
        &["export", "emission", "--help"],
    ] {
        let out = nebula(dir.path(), args);
        assert_ok(&out);
        let text = String::from_utf8_lossy(&out.stdout);
        assert!(text.contains("Usage:"), "{args:?}: {text}");
    }
    let help = String::from_utf8_lossy(&nebula(dir.path(), &["render", "--help"]).stdout).into_owned();
    for flag in [
        "--size",
        "--seed",
        "--frequency",
        "--fade-radius",
        "--density-scale",
        "--star",
        "--palette",
        "--eye",
        "--fov",
        "--preset",
        "--emission",
        "--density",
    ] {
        assert!(help.contains(flag), "render --help lacks {flag}");
    }
}

#[test]
fn bad_input_is_refused_with_one_line_and_no_file() {
    assert_refused(&["render", "--size", "4"], "--size");
    assert_refused(&["render", "--size", "-3"], "--size");
    assert_refused(&["render", "--size", "4096"], "--size 4096");
    assert_refused(&["render", "--size", "99999999999"], "--size");
    assert_refused(&["export", "density", "--size", "100000"], "--size 100000");
    assert_refused(&["render", "--fov", "180"], "--fov");
    assert_refused(&["render", "--fov", "0"], "--fov");
    assert_refused(&["render", "--fov", "nan"], "--fov");
    assert_refused(&["render", "--fov", "abc"], "--fov");
    assert_refused(&["render", "--frequency", "inf"], "--frequency");
    assert_refused(&["render", "--eye", "0,0,0", "--target", "0,0,0"], "--target");
    assert_refused(&["render", "--eye", "1,2"], "--eye");
    assert_refused(&["render", "--up", "0,0,-1", "--eye", "0,0,3"], "--up");
    assert_refused(&["render", "--star", "1,x,0"], "--star");
    assert_refused(&["render", "--star", "auto,1"], "--star");
    assert_refused(&["render", "--star", "1,2"], "--star");
    assert_refused(&["render", "--star", "0,0,0,0"], "--star");
    assert_refused(&["render", "--star", "0,0,0,-1"], "--star");
    assert_refused(&["render", "--star", "0,0,0,inf"], "--star");
    assert_refused(&["render", "--star", "0,0,0,1,2"], "--star");
    assert_refused(&["render", "--star", "auto", "--star", "auto"], "--star");
    assert_refused(&["render", "--star", "auto:0"], "--star");
    assert_refused(&["render", "--star", "auto:9"], "--star");
    assert_refused(&["render", "--star", "auto:two"], "--star");
    let nine: Vec<&str> = (0..9).flat_map(|_| ["--star", "0.1,0,0"]).collect();
    assert_refused(&[&["render"][..], &nine].concat(), "--star");
    assert_refused(&["render", "--detail", "5"], "--detail");
    assert_refused(&["render", "--detail", "-1"], "--detail");
    assert_refused(&["render", "--fronts", "5"], "--fronts");
    assert_refused(&["render", "--fronts", "-1"], "--fronts");
    assert_refused(&["render", "--fronts", "nan"], "--fronts");
    assert_refused(&["export", "density", "--coupling", "2"], "--coupling");
    assert_refused(&["render", "--gain", "0"], "--gain");
    assert_refused(&["render", "--colors", "red,green,blue"], "--colors");
    assert_refused(&["render", "--colors", "ff0000,00ff00"], "--colors");
    assert_refused(&["render", "--palette", "rainbow"], "--palette");
    assert_refused(&["export", "density", "--contrast", "50"], "--contrast");
    assert_refused(&["render", "--star", "Auto"], "--star");
    assert_refused(&["export", "emission", "--star", "nan,0,0"], "--star");
    assert_refused(&["render", "--hydrogen-ramp", "0.4,0.1"], "--hydrogen-ramp");
    assert_refused(&["render", "--palette", "rainbow"], "--palette");
    assert_refused(&["render", "--preset", "fancy"], "--preset");
    assert_refused(&["render", "--width", "0"], "--width");
    assert_refused(&["render", "--step", "0"], "--step");
    assert_refused(&["render", "--exposure", "-1"], "--exposure");
    assert_refused(&["render", "--fade-radius", "3"], "--fade-radius");
    assert_refused(&["render", "--density-scale", "1,1,1"], "--density-scale");
    assert_refused(&["render", "--size", "16", "-o", "no/such/folder/out.png"], "no/such/folder/out.png");
    assert_refused(&["render", "--size", "16", "-o", "out.jpg"], "--output");
    assert_refused(&["render", "--emission", "bad.nrrd"], "bad.nrrd");
    assert_refused(&["render", "--emission", "missing.nrrd"], "missing.nrrd");
    assert_refused(&["render", "--density", "bad.nrrd"], "bad.nrrd");
    assert_refused(&["render", "--emission", "bad.nrrd", "--seed", "3"], "--seed");
    // A read emission volume has no depths to apply the bands to.
    assert_refused(&["render", "--emission", "bad.nrrd", "--fronts", "1"], "--fronts");
    assert_refused(&["export", "volume"], "volume");
    assert_refused(&["render", "--no-such-flag"], "--no-such-flag");
    assert_refused(&["render", "--star", "1e20,0,0"], "--star");
    assert_refused(&["render", "--eye", "3e38,0,0", "--target", "-3e38,0,0"], "--eye");
    assert_refused(&["render", "--up", "1.1e-27,0,1e-22", "--eye", "0,0,3"], "--up");
    assert_refused(&["render", "--frequency", "1e-40"], "--frequency");
    assert_refused(&["render", "--density-scale", "1,1,1,1e30"], "--density-scale");
    assert_refused(&["render", "--jitter", "maybe"], "--jitter");
    assert_refused(&["render", "--repeat", "0"], "--repeat");
}

#[test]
fn malformed_and_mismatched_volumes_are_explained() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    assert_ok(&nebula(d, &["export", "density", "--size", "8", "-o", "gas.nrrd"]));
    let out = nebula(d, &["render", "--emission", "gas.nrrd", "-o", "x.png"]);
    assert_eq!(out.status.code(), Some(2));
    assert!(stderr(&out).contains("holds a density volume; expected an emission volume"), "{}", stderr(&out));

    let bytes = fs::read(d.join("gas.nrrd")).unwrap();
    fs::write(d.join("short.nrrd"), &bytes[..bytes.len() - 100]).unwrap();
    let out = nebula(d, &["render", "--density", "short.nrrd", "-o", "x.png"]);
    assert_eq!(out.status.code(), Some(2));
    assert!(stderr(&out).contains("truncated"), "{}", stderr(&out));

    let mut uchar = bytes.clone();
    let at = uchar.windows(11).position(|w| w == b"type: float").unwrap();
    uchar.splice(at..at + 11, b"type: uchar".iter().copied());
    fs::write(d.join("uchar.nrrd"), &uchar).unwrap();
    let out = nebula(d, &["render", "--density", "uchar.nrrd", "-o", "x.png"]);
    assert_eq!(out.status.code(), Some(2));
    assert_eq!(stderr(&out).trim_end().lines().count(), 1);
    assert!(stderr(&out).contains("--density uchar.nrrd: unsupported NRRD type 'uchar'"), "{}", stderr(&out));
    assert!(!d.join("x.png").exists());

    // A file of the right length with a NaN voxel fails while reading, after the output has
    // been opened: the temporary output must go too.
    let mut nan = bytes.clone();
    let last = nan.len() - 4;
    nan[last..].copy_from_slice(&f32::NAN.to_le_bytes());
    fs::write(d.join("nan.nrrd"), &nan).unwrap();
    let before = files_in(d);
    let out = nebula(d, &["render", "--density", "nan.nrrd", "-o", "y.png"]);
    assert_eq!(out.status.code(), Some(2));
    assert!(stderr(&out).contains("is NaN"), "{}", stderr(&out));
    assert_eq!(files_in(d), before);
}

#[test]
fn an_existing_output_survives_a_failed_run() {
    let dir = tempfile::tempdir().unwrap();
    fs::write(dir.path().join("keep.png"), b"precious").unwrap();
    let out = nebula(dir.path(), &["render", "--emission", "missing.nrrd", "-o", "keep.png"]);
    assert_eq!(out.status.code(), Some(2));
    assert_eq!(fs::read(dir.path().join("keep.png")).unwrap(), b"precious");
}

#[test]
fn render_on_the_gpu_matches_the_cpu() {
    let dir = tempfile::tempdir().unwrap();
    let out =
        nebula(dir.path(), &render_args(&["--gpu", "--timings", "--preset", "thesis", "-o", "gpu.png"]));
    if skipped_for_no_adapter("render_on_the_gpu_matches_the_cpu", &out) {
        assert!(!dir.path().join("gpu.png").exists());
        return;
    }
    // The run names the adapter it ran on: the GPU path, not the CPU's.
    assert!(stderr(&out).lines().any(|l| l.trim_start().starts_with("gpu ")), "{}", stderr(&out));
    // The default preset places the star from the gas read back from the device.
    let auto = nebula(dir.path(), &render_args(&["--gpu", "--timings", "--seed", "4", "-o", "auto.png"]));
    assert_ok(&auto);
    assert!(stderr(&auto).lines().any(|l| l.trim_start().starts_with("star ") && l.ends_with("(auto)")));
    assert_ok(&nebula(dir.path(), &render_args(&["--preset", "thesis", "-o", "cpu.png"])));
    let (_, _, gpu) = decode(&dir.path().join("gpu.png"));
    let (_, _, cpu) = decode(&dir.path().join("cpu.png"));
    let psnr = nebula::sys::compare::psnr_u8(&gpu, &cpu);
    assert!(psnr >= 40.0, "GPU against CPU: {psnr:.1} dB");
    // The default look too: render-time fronts, detail and stars, on both.
    // The GPU casts rays: against the CPU's rays, its twin.
    assert_ok(&nebula(dir.path(), &render_args(&["--seed", "4", "--caster", "rays", "-o", "auto-cpu.png"])));
    let (_, _, gpu) = decode(&dir.path().join("auto.png"));
    let (_, _, cpu) = decode(&dir.path().join("auto-cpu.png"));
    let psnr = nebula::sys::compare::psnr_u8(&gpu, &cpu);
    eprintln!("default look, GPU against CPU: {psnr:.1} dB");
    assert!(psnr >= 35.0, "default look, GPU against CPU: {psnr:.1} dB");
}

/// Whether `tool` is on the PATH; where it is not, the caller skips, which is allowed only
/// without NEBULA_REQUIRE_GPU=1 (CI sets it and installs the tools).
fn have_tool(tool: &str) -> bool {
    let found = Command::new("sh")
        .args(["-c", &format!("command -v {tool}")])
        .output()
        .is_ok_and(|o| o.status.success());
    if !found {
        let test = std::thread::current().name().unwrap_or("a window test").to_string();
        nebula_testkit::skip(&test, &format!("no {tool} on the PATH"), nebula_testkit::REQUIRE_GPU);
    }
    found
}

const XVFB_SCREEN: [&str; 3] = ["-a", "-s", "-screen 0 1280x1024x24"];

/// Concurrent `xvfb-run -a` calls can race for a display number, so window tests take turns.
static XVFB: std::sync::Mutex<()> = std::sync::Mutex::new(());

/// Runs `xvfb-run ARGS` in `dir`, one at a time, killed after five minutes rather than hanging.
fn xvfb_run(dir: &Path, args: &[&str], env: &[(&str, &str)]) -> Output {
    let _turn = XVFB.lock().unwrap_or_else(|p| p.into_inner());
    let out = Command::new("timeout")
        .current_dir(dir)
        .envs(env.iter().copied())
        .arg("300")
        .arg("xvfb-run")
        .args(args)
        .output()
        .expect("timeout and xvfb-run run");
    assert_ne!(out.status.code(), Some(124), "timed out after 300 s: {}", stderr(&out));
    out
}

/// Runs `nebula view` under Xvfb; `None` where there is no xvfb-run.
fn view_under_xvfb(dir: &Path, extra: &[&str]) -> Option<Output> {
    if !have_tool("xvfb-run") {
        return None;
    }
    let mut args = XVFB_SCREEN.to_vec();
    args.extend_from_slice(&[env!("CARGO_BIN_EXE_nebula"), "view"]);
    args.extend_from_slice(&["--size", "40", "--width", "320", "--height", "240", "--frames", "3"]);
    args.extend_from_slice(extra);
    Some(xvfb_run(dir, &args, &[]))
}

/// The window's image shows the nebula: the view (right of the 270-point panel) is neither black
/// nor uniform, and the sho palette's oxygen blue (or teal) is there.
fn assert_shows_the_nebula(path: &Path) {
    let (w, h, rgb) = decode(path);
    assert!(w >= 500 && h >= 200, "window image {w}x{h}");
    let view: Vec<[u8; 3]> = (0..h as usize)
        .flat_map(|y| (280..w as usize).map(move |x| (x, y)))
        .map(|(x, y)| {
            let i = 3 * (y * w as usize + x);
            [rgb[i], rgb[i + 1], rgb[i + 2]]
        })
        .collect();
    let lit = view.iter().filter(|p| p.iter().any(|&c| c > 24)).count();
    assert!(lit > view.len() / 20, "the view is nearly black: {lit} of {} pixels lit", view.len());
    // The Hubble palette's two hues: the rims' gold (red well above blue) and, where oxygen
    // joins hydrogen inside, teal to neutral (blue at least red).
    let teal = view.iter().filter(|p| p[2] > 40 && p[2] >= p[0]).count();
    let gold = view.iter().filter(|p| p[0] > 40 && p[0] > p[2].saturating_add(20)).count();
    assert!(teal > 10 && gold > 30, "no teal and gold in the view ({teal} and {gold} pixels)");
    let distinct: std::collections::HashSet<[u8; 3]> = view.iter().copied().collect();
    assert!(distinct.len() > 200, "a nearly uniform view: {} colours", distinct.len());
}

#[test]
fn the_viewer_opens_a_window_and_shows_the_nebula() {
    const TEST: &str = "the_viewer_opens_a_window_and_shows_the_nebula";
    let dir = tempfile::tempdir().unwrap();
    for (backend, name) in [(None, "auto.png"), (Some("--gpu"), "gpu.png"), (Some("--cpu"), "cpu.png")] {
        let mut extra = vec!["--screenshot", name];
        extra.extend(backend);
        let Some(out) = view_under_xvfb(dir.path(), &extra) else { return };
        let text = stderr(&out);
        if backend == Some("--gpu") && !out.status.success() && text.contains("--gpu: wgpu found no adapter")
        {
            // Only a missing adapter excuses it; CI has one (lavapipe).
            if let Err(why) = no_adapter_here() {
                panic!("--gpu found no adapter, but {why}: {text}");
            }
            nebula_testkit::skip(TEST, "no GPU adapter for --gpu", nebula_testkit::REQUIRE_GPU);
            continue;
        }
        assert_ok(&out);
        let expected = match backend {
            Some("--gpu") => "on the GPU",
            Some(_) => "on the CPU",
            // A software rasteriser is passed over, and says so; a hardware GPU is taken.
            None if text.contains("is a software rasteriser") => "on the CPU",
            None if text.contains("on the GPU") => "on the GPU",
            None => {
                // Fell back without a word: only where there is no adapter at all.
                if let Err(why) = no_adapter_here() {
                    panic!("the default back end fell back to the CPU, but {why}: {text}");
                }
                "on the CPU"
            }
        };
        assert!(text.contains(expected), "{backend:?}: expected {expected:?}: {text}");
        assert_shows_the_nebula(&dir.path().join(name));
    }
    // --gpu and --cpu contradict each other.
    let both = nebula(dir.path(), &["view", "--gpu", "--cpu"]);
    assert_eq!(both.status.code(), Some(2), "{}", stderr(&both));
}

#[test]
fn the_viewer_orbits_between_timed_frames() {
    // `--orbit` turns the camera after each timed frame: the frames are new views, reported as
    // usual, and the last one differs from the unmoved view's.
    let dir = tempfile::tempdir().unwrap();
    let Some(still) =
        view_under_xvfb(dir.path(), &["--cpu", "--preset", "thesis", "--screenshot", "still.png"])
    else {
        return;
    };
    assert_ok(&still);
    let orbit = ["--cpu", "--preset", "thesis", "--orbit", "60", "--screenshot", "orbit.png"];
    let out = view_under_xvfb(dir.path(), &orbit).expect("xvfb-run was found above");
    assert_ok(&out);
    assert!(stderr(&out).contains("frames: 3 on the CPU"), "{}", stderr(&out));
    let (_, _, a) = decode(&dir.path().join("still.png"));
    let (_, _, b) = decode(&dir.path().join("orbit.png"));
    let changed = a.chunks(3).zip(b.chunks(3)).filter(|(p, q)| p != q).count();
    assert!(changed > a.len() / 3 / 20, "the orbit did not move the view: {changed} pixels changed");
    let refused = nebula(dir.path(), &["view", "--orbit", "5"]);
    assert_eq!(refused.status.code(), Some(2), "--orbit without --frames: {}", stderr(&refused));
    // `--moving` casts the orbit as a drag would, at the moving size, and then waits for the
    // full-size frame, reporting both.
    let moving = view_under_xvfb(dir.path(), &["--cpu", "--orbit", "20", "--moving"])
        .expect("xvfb-run was found above");
    assert_ok(&moving);
    let text = stderr(&moving);
    assert!(text.contains("frames: 3 on the CPU"), "{text}");
    let line = text.lines().find(|l| l.starts_with("moving: cast at ")).unwrap_or_else(|| panic!("{text}"));
    assert!(line.contains("% of the view's side") && line.ends_with(" ms after the last move"), "{line}");
    let refused = nebula(dir.path(), &["view", "--frames", "3", "--moving"]);
    assert_eq!(refused.status.code(), Some(2), "--moving without --orbit: {}", stderr(&refused));
    // The CPU fallback casts slices when asked, and shows the same nebula.
    let slices = ["--cpu", "--preset", "thesis", "--caster", "slices", "--screenshot", "slices.png"];
    assert_ok(&view_under_xvfb(dir.path(), &slices).expect("xvfb-run was found above"));
    assert_shows_the_nebula(&dir.path().join("slices.png"));
    let (width, _, c) = decode(&dir.path().join("slices.png"));
    // The right half of the window, all view: the panel on the left shows the caster chosen and
    // the frame times, which differ.
    let view = |image: &[u8]| -> Vec<u8> {
        let row = 3 * width as usize;
        image.chunks(row).flat_map(|r| r[row / 2..].to_vec()).collect()
    };
    let (rays, slices) = (view(&a), view(&c));
    let mean =
        rays.iter().zip(&slices).map(|(&p, &q)| f64::from(p.abs_diff(q))).sum::<f64>() / rays.len() as f64;
    assert!(
        rays != slices && mean < 1.0,
        "slices against rays in the viewer: mean difference {mean:.2} levels"
    );
}

#[test]
fn the_viewer_survives_resizing_hiding_and_input() {
    if !have_tool("xvfb-run") || !have_tool("xdotool") {
        return;
    }
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/window_abuse.sh");
    for backend in [None, Some("--cpu")] {
        let dir = tempfile::tempdir().unwrap();
        let mut args = XVFB_SCREEN.to_vec();
        args.extend_from_slice(&[
            "sh",
            script.to_str().unwrap(),
            "--size",
            "32",
            "--width",
            "320",
            "--height",
            "240",
        ]);
        args.extend(backend);
        let out = xvfb_run(dir.path(), &args, &[("NEBULA", env!("CARGO_BIN_EXE_nebula"))]);
        let report = String::from_utf8_lossy(&out.stdout);
        let log = std::fs::read_to_string(dir.path().join("viewer.log")).unwrap_or_default();
        // Interrupted by the script's SIGINT, after every step: not a panic (101) or a crash.
        assert!(
            report.contains("alive after screenshot") && report.contains("exit 130"),
            "{backend:?}:\n{report}\n{log}"
        );
        assert!(!log.contains("panicked"), "{log}");
        assert_shows_the_nebula(&dir.path().join("nebula-screenshot-1.png"));
    }
}

#[test]
fn an_unattended_viewer_run_ends_on_a_failure() {
    // The screenshot's folder is removed as soon as the window shows, long before 100 frames are
    // done, so saving fails: the run must end with the error and exit 2, not wait forever.
    if !have_tool("xvfb-run") || !have_tool("xdotool") {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    std::fs::create_dir(dir.path().join("shots")).unwrap();
    let script = "\"$NEBULA\" view --size 16 --width 160 --height 120 --frames 100 --screenshot shots/out.png & \
                  xdotool search --sync --name nebula >/dev/null; rm -r shots; wait $!";
    let mut args = XVFB_SCREEN.to_vec();
    args.extend_from_slice(&["sh", "-c", script]);
    let out = xvfb_run(dir.path(), &args, &[("NEBULA", env!("CARGO_BIN_EXE_nebula"))]);
    assert_eq!(out.status.code(), Some(2), "{}", stderr(&out));
    assert!(stderr(&out).contains("out.png"), "{}", stderr(&out));
}

#[test]
fn the_viewer_shows_the_physical_model_on_both_back_ends() {
    let dir = tempfile::tempdir().unwrap();
    for (backend, name) in [(None, "gpu.png"), (Some("--cpu"), "cpu.png")] {
        let mut extra =
            vec!["--model", "physical", "--star", "0,0,0", "--save-scene", "s.toml", "--screenshot", name];
        extra.extend(backend);
        let Some(out) = view_under_xvfb(dir.path(), &extra) else { return };
        assert_ok(&out);
        assert_shows_the_nebula(&dir.path().join(name));
        let shown = nebula::io::scene::read(&dir.path().join("s.toml")).unwrap();
        assert_eq!(shown.emission.model, nebula::Model::Physical);
    }
    let (_, _, gpu) = decode(&dir.path().join("gpu.png"));
    let (_, _, cpu) = decode(&dir.path().join("cpu.png"));
    assert_ne!(gpu, vec![0; gpu.len()]);
    assert_ne!(cpu, vec![0; cpu.len()]);
}

#[test]
fn flags_beside_a_viewer_scene_override_it() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    assert_ok(&nebula(d, &render_args(&["--seed", "7", "--save-scene", "s.toml", "-o", "s.png"])));
    let Some(out) = view_under_xvfb(
        d,
        &["--scene", "s.toml", "--seed", "9", "--exposure", "2", "--save-scene", "o.toml"],
    ) else {
        return;
    };
    assert_ok(&out);
    let (given, shown) = (
        nebula::io::scene::read(&d.join("s.toml")).unwrap(),
        nebula::io::scene::read(&d.join("o.toml")).unwrap(),
    );
    // The flags typed (and those view_under_xvfb types: size, width, height) and no others.
    assert_eq!((shown.gas.seed, shown.gas.size, shown.tone.exposure), (9, 40, 2.0));
    assert_eq!((shown.render.width, shown.render.height), (320, 240));
    assert_eq!(shown.emission, given.emission);
    assert_eq!(shown.camera, given.camera);
}

#[test]
fn the_viewer_refuses_bad_input_like_render() {
    let dir = tempfile::tempdir().unwrap();
    let out = nebula(dir.path(), &["view", "--size", "4"]);
    assert_eq!(out.status.code(), Some(2));
    assert!(stderr(&out).contains("--size"));
    let out = nebula(dir.path(), &["view", "--frames", "2", "--screenshot", "shot.jpg"]);
    assert_eq!(out.status.code(), Some(2));
    assert!(stderr(&out).contains("--screenshot"), "{}", stderr(&out));
    // The viewer and the GPU bake with the sweep only: asking for `exact` is refused, not ignored.
    for args in [&["view", "--bake", "exact"][..], &["render", "--gpu", "--bake", "exact", "--size", "8"]] {
        let out = nebula(dir.path(), args);
        assert_eq!(out.status.code(), Some(2), "{args:?}");
        assert!(stderr(&out).starts_with("error: --bake exact:"), "{}", stderr(&out));
        assert_eq!(stderr(&out).lines().count(), 1, "{}", stderr(&out));
    }
    let out = nebula(dir.path(), &["view", "--scene", "missing.toml"]);
    assert_eq!(out.status.code(), Some(2));
    assert!(stderr(&out).contains("missing.toml"), "{}", stderr(&out));
    assert!(files_in(dir.path()).is_empty());
}

fn nebula_env(dir: &Path, args: &[&str], set: &[(&str, &str)], unset: &[&str]) -> Output {
    let mut command = Command::new(env!("CARGO_BIN_EXE_nebula"));
    command.current_dir(dir).args(args);
    for (name, value) in set {
        command.env(name, value);
    }
    for name in unset {
        command.env_remove(name);
    }
    command.output().expect("nebula runs")
}

#[test]
fn help_that_cannot_be_written_fails() {
    let full = fs::File::create("/dev/full").unwrap();
    let out = Command::new(env!("CARGO_BIN_EXE_nebula")).arg("--help").stdout(full).output().unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(stderr(&out).contains("cannot write the help to stdout: No space left"), "{}", stderr(&out));
}

#[test]
fn an_empty_nebula_simd_means_unset() {
    let dir = tempfile::tempdir().unwrap();
    let out = nebula_env(dir.path(), &render_args(&["-q", "-o", "x.png"]), &[("NEBULA_SIMD", "")], &[]);
    assert_ok(&out);
    assert!(stderr(&out).is_empty(), "{}", stderr(&out));
}

#[test]
fn far_more_threads_than_cores_are_capped() {
    // 100,000 asked for once started about 3,000 threads and brought the machine to a load of
    // 1,000; now four a core are started, with a warning, and the picture is the same.
    let dir = tempfile::tempdir().unwrap();
    let cores = std::thread::available_parallelism().unwrap().get();
    for threads in [(4 * cores + 1).to_string(), "100000".to_string()] {
        let out = nebula_env(
            dir.path(),
            &render_args(&["-q", "-o", "x.png"]),
            &[("RAYON_NUM_THREADS", &threads)],
            &[],
        );
        assert_ok(&out);
        let expected = format!(
            "RAYON_NUM_THREADS={threads} is far more than this machine's {cores} cores; using {}",
            4 * cores
        );
        assert!(stderr(&out).contains(&expected), "{}", stderr(&out));
    }
    let out =
        nebula_env(dir.path(), &render_args(&["-q", "-o", "y.png"]), &[("RAYON_NUM_THREADS", "2")], &[]);
    assert!(stderr(&out).is_empty(), "{}", stderr(&out));
    assert_eq!(fs::read(dir.path().join("x.png")).unwrap(), fs::read(dir.path().join("y.png")).unwrap());
}

#[test]
fn a_file_holding_the_old_temporary_name_does_not_block_a_write() {
    // Temporary names were `.NAME.PID.N.tmp`: a file left under that name (by another process,
    // or a killed run where PIDs repeat) made every run with that PID fail with "File exists".
    let dir = tempfile::tempdir().unwrap();
    let bin = env!("CARGO_BIN_EXE_nebula");
    for (name, command) in [
        ("x.png", format!("{bin} render -q --size 16 --width 32 --height 24 -o x.png")),
        ("d.nrrd", format!("{bin} export density -q --size 8 -o d.nrrd")),
    ] {
        let script = format!("for n in 0 1 2 3; do echo x > .{name}.$$.$n.tmp; done; exec {command}");
        let out = Command::new("bash").current_dir(dir.path()).args(["-c", &script]).output().unwrap();
        assert_ok(&out);
        assert!(dir.path().join(name).is_file());
    }
}

#[test]
fn a_name_holding_a_newline_is_quoted_on_one_line() {
    let dir = tempfile::tempdir().unwrap();
    let out = nebula(dir.path(), &["render", "-q", "--size", "8", "-o", "missing\nfolder/x.png"]);
    assert_eq!(out.status.code(), Some(2));
    let text = stderr(&out);
    assert_eq!(text.trim_end().lines().count(), 1, "{text}");
    assert!(text.contains("missing\\nfolder/x.png"), "{text}");
}

#[test]
fn a_refusal_to_an_unwritable_stderr_is_no_panic() {
    // `2>/dev/full` once turned the refusal into a panic (exit 101).
    let full = fs::File::options().write(true).open("/dev/full").unwrap();
    let out = Command::new(env!("CARGO_BIN_EXE_nebula"))
        .args(["render", "--size", "abc"])
        .stderr(full)
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
}

#[test]
fn a_render_whose_stderr_pipe_is_closed_still_succeeds() {
    // `--timings 2>&1 | (exit 0)` once exited 101 after the still was written.
    let dir = tempfile::tempdir().unwrap();
    let mut child = Command::new(env!("CARGO_BIN_EXE_nebula"))
        .current_dir(dir.path())
        .args(["render", "-q", "--size", "32", "--width", "64", "--height", "48", "--timings", "-o", "t.png"])
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    // The reading end closed before anything is written to it.
    drop(child.stderr.take());
    let status = child.wait().unwrap();
    assert!(status.success(), "{status:?}");
    decode(&dir.path().join("t.png"));
}

#[test]
fn a_long_cast_is_announced_before_it_starts() {
    use std::io::{BufRead, BufReader};
    let dir = tempfile::tempdir().unwrap();
    let mut child = Command::new(env!("CARGO_BIN_EXE_nebula"))
        .current_dir(dir.path())
        .args(["render", "--size", "8", "--step", "0.0001", "-o", "slow.png"])
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let mut line = String::new();
    BufReader::new(child.stderr.take().unwrap()).read_line(&mut line).unwrap();
    child.kill().unwrap();
    child.wait().unwrap();
    assert!(line.starts_with("note: up to 2.7e10 samples to cast; this may take about"), "{line}");
    assert!(files_in(dir.path()).is_empty());
}

/// Mesa's device-select layer probes for Wayland; without XDG_RUNTIME_DIR that printed two
/// "error:" lines on a successful GPU render.
#[test]
fn a_gpu_render_without_a_runtime_folder_prints_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let args = render_args(&["--gpu", "-q", "-o", "gpu.png"]);
    let out = nebula_env(dir.path(), &args, &[], &["XDG_RUNTIME_DIR", "WAYLAND_DISPLAY", "NODEVICE_SELECT"]);
    if skipped_for_no_adapter("a_gpu_render_without_a_runtime_folder_prints_nothing", &out) {
        return;
    }
    assert!(stderr(&out).is_empty(), "{}", stderr(&out));
}

#[test]
fn the_viewer_without_a_display_says_so_in_one_line() {
    let dir = tempfile::tempdir().unwrap();
    let out = nebula_env(
        dir.path(),
        &["view", "--size", "16"],
        &[],
        &["DISPLAY", "WAYLAND_DISPLAY", "WAYLAND_SOCKET", "XDG_RUNTIME_DIR"],
    );
    assert_eq!(out.status.code(), Some(2));
    let text = stderr(&out);
    assert_eq!(text.trim().lines().count(), 1, "{text}");
    assert!(text.contains("no display to open a window on"), "{text}");
    assert!(!text.contains(".cargo/registry"), "{text}");
    // A Wayland session without XWayland: one line before any window, not winit's three after.
    let out = nebula_env(
        dir.path(),
        &["view", "--size", "16"],
        &[("WAYLAND_DISPLAY", "wayland-0")],
        &["DISPLAY", "WAYLAND_SOCKET"],
    );
    assert_eq!(out.status.code(), Some(2));
    let text = stderr(&out);
    assert_eq!(text.trim().lines().count(), 1, "{text}");
    assert!(text.contains("no X display: WAYLAND_DISPLAY is set but DISPLAY is not"), "{text}");
}

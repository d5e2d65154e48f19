//! The physical model from the command line: its sizes in parsecs, its ionization export, the GPU,
//! scene files and bad input.

mod common;

use std::fs;
use std::path::Path;

use common::{assert_ok, assert_refused, decode, files_in, nebula, skipped_for_no_adapter, stderr};

/// A uniform density of pure hydrogen at rho_H = 1, `size` voxels a side, written to `path`.
fn uniform_hydrogen(path: &Path, size: usize) {
    let volume = nebula::Volume::from_voxels(size, vec![[1.0, 0.0, 0.0, 0.0]; size.pow(3)]).unwrap();
    nebula::io::nrrd::save_density(path, &nebula::Density(volume)).unwrap();
}

/// An exported one-channel volume: its header lines and its values.
fn read_scalar(path: &Path) -> (Vec<String>, Vec<f32>) {
    let bytes = fs::read(path).unwrap();
    let end = bytes.windows(2).position(|w| w == b"\n\n").expect("a header") + 2;
    let header = String::from_utf8(bytes[..end].to_vec()).unwrap().lines().map(str::to_string).collect();
    let values = bytes[end..].chunks_exact(4).map(|c| f32::from_le_bytes(c.try_into().unwrap())).collect();
    (header, values)
}

#[test]
fn the_exported_ionization_is_a_stromgren_sphere_in_parsecs() {
    let dir = tempfile::tempdir().unwrap();
    uniform_hydrogen(&dir.path().join("gas.nrrd"), 48);
    let out = nebula(
        dir.path(),
        &[
            "export",
            "ionization",
            "-q",
            "--density",
            "gas.nrrd",
            "--star",
            "0,0,0",
            "--cube-size-pc",
            "10",
            "--hydrogen-density",
            "100",
            "--ionizing-photons",
            "5.6e48",
            "-o",
            "x.nrrd",
        ],
    );
    assert_ok(&out);
    let (header, x) = read_scalar(&dir.path().join("x.nrrd"));
    for line in [
        "type: float",
        "dimension: 3",
        "sizes: 48 48 48",
        "space directions: (0.041666666666666664,0,0) (0,0.041666666666666664,0) (0,0,0.041666666666666664)",
        "space origin: (-0.9791666666666666,-0.9791666666666666,-0.9791666666666666)",
        "centers: cell cell cell",
        "endian: little",
        "encoding: raw",
        "nebula volume:=ionization",
    ] {
        assert!(header.iter().any(|l| l == line), "no '{line}' in {header:?}");
    }
    assert_eq!(x.len(), 48usize.pow(3));
    assert!(x.iter().all(|v| (0.0..=1.0).contains(v)), "a fraction outside [0, 1]");
    // The ionized volume, as a sphere, has the Strömgren radius: 2.60 pc for an O7 V star in
    // 100 cm^-3 (R_S = (3 Q / (4 pi n^2 alpha_B))^(1/3)).
    let voxel = 10.0f64 / 48.0;
    let volume: f64 = x.iter().map(|&v| f64::from(v)).sum::<f64>() * voxel.powi(3);
    let radius = (3.0 * volume / (4.0 * std::f64::consts::PI)).cbrt();
    let analytic = nebula::params::stromgren_radius(5.6e48, 100.0, 1e4) / nebula::params::PARSEC_CM;
    eprintln!("export ionization: ionized-volume radius {radius:.3} pc, R_S {analytic:.3} pc");
    assert!((radius / analytic - 1.0).abs() < 0.05, "{radius} pc vs {analytic} pc");
    // Ionized at the star, neutral in the corners.
    let at = |i: usize, j: usize, k: usize| x[i + 48 * (j + 48 * k)];
    assert!(at(24, 24, 24) > 0.99 && at(0, 0, 0) < 0.01);
    assert_eq!(files_in(dir.path()).len(), 2);
}

#[test]
fn the_front_moves_out_with_age_to_the_equilibrium() {
    let dir = tempfile::tempdir().unwrap();
    uniform_hydrogen(&dir.path().join("gas.nrrd"), 24);
    // At 100 cm^-3 a recombination time is 1220 years.
    let ionized = |age: Option<&str>| -> f64 {
        let mut args = vec!["export", "ionization", "-q", "--density", "gas.nrrd", "--star", "0,0,0"];
        args.extend_from_slice(&["--cube-size-pc", "10", "-o", "x.nrrd"]);
        if let Some(age) = age {
            args.extend_from_slice(&["--age", age]);
        }
        assert_ok(&nebula(dir.path(), &args));
        let (_, x) = read_scalar(&dir.path().join("x.nrrd"));
        x.iter().map(|&v| f64::from(v)).sum()
    };
    let (born, young, older, old, settled) = (
        ionized(Some("0")),
        ionized(Some("0.0003")),
        ionized(Some("0.001")),
        ionized(Some("0.02")),
        ionized(None),
    );
    eprintln!(
        "ionized voxels at 0, 300, 1000, 20000 years and equilibrium: {born:.0} {young:.0} {older:.0} {old:.0} {settled:.0}"
    );
    assert_eq!(born, 0.0, "the gas starts neutral");
    assert!(young < older && older < old, "{young} {older} {old}");
    // After 16 recombination times the front is at equilibrium.
    assert!((old / settled - 1.0).abs() < 0.01, "{old} vs {settled}");
}

/// A small render's arguments.
fn small(extra: &[&str]) -> Vec<String> {
    let mut args: Vec<String> =
        ["render", "-q", "--size", "48", "--width", "64", "--height", "48", "--seed", "3", "--no-stars"]
            .map(String::from)
            .to_vec();
    args.extend(extra.iter().map(|s| s.to_string()));
    args
}

fn run(dir: &Path, args: &[String]) -> std::process::Output {
    let args: Vec<&str> = args.iter().map(String::as_str).collect();
    nebula(dir, &args)
}

fn lit(path: &Path) -> usize {
    decode(path).2.chunks(3).filter(|p| p.iter().any(|&c| c > 25)).count()
}

#[test]
fn render_model_physical_lights_the_nebula_by_its_photons_and_the_gpu_agrees() {
    let dir = tempfile::tempdir().unwrap();
    // Unmetered: the photons' light is compared as it is.
    let view = ["--eye", "1.3,0.75,2.2", "--target", "0,0,0", "--star", "0,0,0", "--meter", "off"];
    let physical = |q: &str, name: &str| {
        let mut args = small(&view);
        args.extend(["--model", "physical", "--ionizing-photons", q, "-o", name].map(String::from));
        args
    };
    assert_ok(&run(dir.path(), &physical("5.6e48", "o7.png")));
    assert_ok(&run(dir.path(), &physical("1e47", "faint.png")));
    assert_ok(&run(dir.path(), &physical("1e50", "bright.png")));
    let (faint, o7, bright) = (
        lit(&dir.path().join("faint.png")),
        lit(&dir.path().join("o7.png")),
        lit(&dir.path().join("bright.png")),
    );
    eprintln!("pixels lit by Q = 1e47, 5.6e48, 1e50: {faint} {o7} {bright}");
    assert!(faint < o7 && o7 < bright, "{faint} {o7} {bright}");
    assert!(o7 > 64 * 48 / 20, "only {o7} pixels lit");
    let mut thesis = small(&view);
    thesis.extend(["-o", "thesis.png"].map(String::from));
    assert_ok(&run(dir.path(), &thesis));
    assert_ne!(
        fs::read(dir.path().join("thesis.png")).unwrap(),
        fs::read(dir.path().join("o7.png")).unwrap()
    );

    let mut gpu = physical("5.6e48", "gpu.png");
    gpu.push("--gpu".into());
    let out = run(dir.path(), &gpu);
    if skipped_for_no_adapter("render_model_physical_…_the_gpu_agrees", &out) {
        return;
    }
    // The GPU casts rays: against the CPU's rays, its twin.
    let mut rays = physical("5.6e48", "o7-rays.png");
    rays.extend(["--caster", "rays"].map(String::from));
    assert_ok(&run(dir.path(), &rays));
    let (_, _, cpu) = decode(&dir.path().join("o7-rays.png"));
    let (_, _, on_gpu) = decode(&dir.path().join("gpu.png"));
    let psnr = nebula::sys::compare::psnr_u8(&cpu, &on_gpu);
    eprintln!("physical render on the GPU against the CPU: {psnr:.1} dB");
    assert!(psnr > 40.0, "{psnr:.1} dB");
}

#[test]
fn a_physical_scene_renders_the_same_image_again() {
    let dir = tempfile::tempdir().unwrap();
    let mut args = small(&["--model", "physical", "--cube-size-pc", "12", "--hydrogen-density", "300"]);
    args.extend(
        ["--age", "0.002", "--temperature", "8000", "-o", "first.png", "--save-scene", "s.toml"]
            .map(String::from),
    );
    assert_ok(&run(dir.path(), &args));
    let scene = fs::read_to_string(dir.path().join("s.toml")).unwrap();
    for line in [
        "model = \"physical\"",
        "[emission.physical]",
        "cube_size_pc = 12.0",
        "hydrogen_density = 300.0",
        "age = 0.002",
        "temperature = 8000.0",
    ] {
        assert!(scene.contains(line), "no '{line}' in the scene:\n{scene}");
    }
    assert_ok(&nebula(dir.path(), &["render", "-q", "--scene", "s.toml", "--no-stars", "-o", "again.png"]));
    assert_eq!(
        fs::read(dir.path().join("first.png")).unwrap(),
        fs::read(dir.path().join("again.png")).unwrap()
    );
    // A flag beside the scene overrides it.
    assert_ok(&nebula(
        dir.path(),
        &["render", "-q", "--scene", "s.toml", "--no-stars", "--hydrogen-density", "30", "-o", "thin.png"],
    ));
    assert_ne!(
        fs::read(dir.path().join("first.png")).unwrap(),
        fs::read(dir.path().join("thin.png")).unwrap()
    );
    // Beside a thesis scene, a physical flag is refused rather than ignored.
    assert_ok(&nebula(
        dir.path(),
        &["render", "-q", "--size", "16", "--save-scene", "t.toml", "-o", "t.png"],
    ));
    let out = nebula(dir.path(), &["render", "-q", "--scene", "t.toml", "--age", "1", "-o", "t2.png"]);
    assert_eq!(out.status.code(), Some(2));
    assert!(stderr(&out).contains("--age"), "{}", stderr(&out));
    // A wrong value in the file names its key.
    fs::write(
        dir.path().join("bad.toml"),
        scene.replace("hydrogen_density = 300.0", "hydrogen_density = -3.0"),
    )
    .unwrap();
    let out = nebula(dir.path(), &["render", "-q", "--scene", "bad.toml", "-o", "bad.png"]);
    assert_eq!(out.status.code(), Some(2));
    assert!(stderr(&out).contains("hydrogen-density"), "{}", stderr(&out));
    assert!(!dir.path().join("bad.png").exists());
}

#[test]
fn bad_physical_inputs_are_refused_with_one_line_and_no_file() {
    let render = |extra: &[&'static str]| {
        let mut args = vec!["render", "--size", "16", "--model", "physical", "-o", "x.png"];
        args.extend_from_slice(extra);
        args
    };
    for (flag, values) in [
        ("--cube-size-pc", &["0", "-5", "nan", "inf", "abc"][..]),
        ("--hydrogen-density", &["0", "-1", "nan", "1e400"]),
        ("--ionizing-photons", &["0", "-1e48", "inf", "5e48,x"]),
        ("--temperature", &["0", "-100", "nan", "1e12"]),
        ("--age", &["-1", "nan", "inf", "1e9"]),
    ] {
        for value in values {
            assert_refused(&render(&[flag, value]), flag);
        }
    }
    // One rate per star, or one for all.
    assert_refused(
        &render(&["--star", "0,0,0", "--ionizing-photons", "1e48,2e48,3e48"]),
        "--ionizing-photons",
    );
    // Rates and depths beyond single precision.
    assert_refused(
        &render(&["--hydrogen-density", "1e-40", "--cube-size-pc", "1e-10"]),
        "--hydrogen-density",
    );
    assert_refused(&render(&["--ionizing-photons", "1e80"]), "--ionizing-photons");
    // The physical inputs without the physical model would be ignored: refused by name.
    assert_refused(&["render", "--size", "16", "--age", "1", "-o", "x.png"], "--age");
    assert_refused(
        &["render", "--size", "16", "--hydrogen-density", "10", "-o", "x.png"],
        "--hydrogen-density",
    );
    assert_refused(&["view", "--size", "16", "--ionizing-photons", "1e49"], "--ionizing-photons");
    assert_refused(&["render", "--emission", "bad.nrrd", "--model", "physical", "-o", "x.png"], "--model");
    // The physical model's transfer is the sweep.
    assert_refused(&render(&["--bake", "exact"]), "--bake");
    assert_refused(&["export", "ionization", "--size", "16", "-o", "x.vdb"], "--output");
    assert_refused(&["export", "ionization", "--size", "16", "--age", "-2", "-o", "x.nrrd"], "--age");
}

#[test]
fn the_physical_model_bakes_for_every_output() {
    let dir = tempfile::tempdir().unwrap();
    let model = ["--model", "physical", "--size", "24", "--star", "0,0,0"];
    let run = |args: &[&str]| {
        let mut all = args.to_vec();
        all.extend_from_slice(&model);
        all.push("-q");
        assert_ok(&nebula(dir.path(), &all));
    };
    run(&["export", "emission", "-o", "light.nrrd"]);
    run(&["skybox", "--eye", "0,0,0", "--face-size", "16", "--layout", "cross", "-o", "sky.png"]);
    run(&[
        "animate",
        "--orbit",
        "1",
        "--duration",
        "0.2",
        "--fps",
        "10",
        "--width",
        "32",
        "--height",
        "24",
        "-o",
        "f-%02d.png",
    ]);
    // The exported light is the physical model's: it renders as the direct path does.
    let view = [
        "--width",
        "48",
        "--height",
        "36",
        "--eye",
        "1.3,0.75,2.2",
        "--target",
        "0,0,0",
        "--no-stars",
        "--sky",
        "black",
        "-q",
    ];
    // An emission file holds the baked channels, not the palette that mixes them per pixel: the
    // direct path is rendered in sho's primaries, as the file is.
    let mut direct = vec!["render", "-o", "direct.png", "--palette", "sho"];
    direct.extend_from_slice(&model);
    direct.extend_from_slice(&view);
    assert_ok(&nebula(dir.path(), &direct));
    let mut read = vec!["render", "--emission", "light.nrrd", "-o", "read.png"];
    read.extend_from_slice(&view);
    assert_ok(&nebula(dir.path(), &read));
    assert_eq!(
        fs::read(dir.path().join("direct.png")).unwrap(),
        fs::read(dir.path().join("read.png")).unwrap()
    );
    assert!(lit(&dir.path().join("direct.png")) > 20);
    assert!(
        dir.path().join("sky.png").exists()
            && dir.path().join("f-00.png").exists()
            && dir.path().join("f-01.png").exists()
    );
}

//! The library's quick start (`crates/nebula/examples/quickstart.rs`) writes the very bytes that
//! `nebula render` writes: the public API is enough to make the command line's picture.

use std::process::Command;

#[allow(dead_code)] // its `main`: the example's entry point, not called here
#[path = "../../nebula/examples/quickstart.rs"]
mod quickstart;

/// The PNG of `nebula render -q -o cli.png` with `flags`, every other flag at its default.
fn cli_render(dir: &std::path::Path, flags: &[&str]) -> Vec<u8> {
    let args = [&["render", "-q", "-o", "cli.png"], flags].concat();
    let out = Command::new(env!("CARGO_BIN_EXE_nebula")).current_dir(dir).args(&args).output().unwrap();
    assert!(out.status.success(), "nebula {args:?}: {}", String::from_utf8_lossy(&out.stderr));
    std::fs::read(dir.join("cli.png")).unwrap()
}

#[test]
fn the_quick_start_writes_the_bytes_nebula_render_writes() {
    let dir = tempfile::tempdir().unwrap();
    for (size, image) in [(24, (64, 48)), (48, (120, 90))] {
        let ours = dir.path().join("quickstart.png");
        quickstart::render_default(&ours, size, image).unwrap();
        let ours = std::fs::read(ours).unwrap();
        assert!(ours.starts_with(b"\x89PNG"), "a PNG");
        let (n, width, height) = (size.to_string(), image.0.to_string(), image.1.to_string());
        let cli = cli_render(dir.path(), &["--size", &n, "--width", &width, "--height", &height]);
        assert!(ours == cli, "{size}^3 at {image:?}: the bytes differ");
    }
}

/// At the example's own size, as its `main` renders it (1024x768 at 256^3), beside a bare
/// `nebula render -o OUT.png`.
#[test]
fn at_the_defaults_too() {
    assert_eq!(nebula::GasParams::default().size, 256);
    assert_eq!(nebula::Preset::Default.render_params().width, 1024);
    assert_eq!(nebula::Preset::Default.render_params().height, 768);
    let dir = tempfile::tempdir().unwrap();
    let ours = dir.path().join("quickstart.png");
    quickstart::render_default(&ours, 256, (1024, 768)).unwrap();
    assert!(std::fs::read(ours).unwrap() == cli_render(dir.path(), &[]), "the bytes differ");
}

/// A scene file through the library (`Nebula::of_scene`) makes the bytes `nebula render --scene`
/// makes: what a render-farm worker given scene files needs.
#[test]
fn a_scene_rendered_through_the_library_is_the_scene_rendered_by_the_cli() {
    use nebula::pipeline::{Nebula, still::Still};
    let dir = tempfile::tempdir().unwrap();
    cli_render(dir.path(), &["--size", "24", "--width", "64", "--height", "48", "--save-scene", "s.toml"]);
    let scene = nebula::io::scene::read(&dir.path().join("s.toml")).unwrap();
    let nebula = Nebula::of_scene(&scene, &nebula::Silent).unwrap();
    let image = nebula.render(&scene.camera, &scene.render, &nebula::Silent).unwrap();
    // The scene meters its exposure (the default preset's), as the CLI does.
    assert!(scene.tone.meter);
    let tone = nebula.metered(&scene.camera, &scene.render, &scene.tone, &nebula::Silent).unwrap();
    let ours = dir.path().join("ours.png");
    Still::Png { sixteen: false }
        .write(nebula::io::AtomicFile::create(&ours).unwrap(), &image, &tone)
        .unwrap();
    let cli = cli_render(dir.path(), &["--scene", "s.toml"]);
    assert!(std::fs::read(ours).unwrap() == cli, "the bytes differ");
}

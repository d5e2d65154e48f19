//! Skyboxes, animations and OpenVDB volumes end to end: the real binary, real files, and readers
//! that are not ours (ffprobe, pyopenvdb) where they are installed.

mod common;

use std::fs;
use std::path::Path;
use std::process::Command;

use common::{assert_ok, decode, files_in, nebula, nebula_with_threads, skipped_for_no_adapter, stderr};

/// A small nebula seen from inside the cloud, where every face has gas in it.
/// Unmetered, so that a face and a render of another view take the same exposure.
const SKY: &[&str] = &[
    "skybox",
    "-q",
    "--size",
    "32",
    "--seed",
    "3",
    "--eye",
    "0.15,0.1,0.2",
    "--dither",
    "off",
    "--meter",
    "off",
];

fn skybox(dir: &Path, extra: &[&str]) {
    assert_ok(&nebula(dir, &[SKY, extra].concat()));
}

/// Rows of a decoded RGB image, mirrored left to right.
fn mirrored(width: u32, rgb: &[u8]) -> Vec<u8> {
    rgb.chunks(width as usize * 3)
        .flat_map(|row| row.chunks(3).rev().flatten().copied().collect::<Vec<_>>())
        .collect()
}

/// The `size` x `size` block of an RGB image at cell (column, row).
fn cell(width: u32, rgb: &[u8], size: u32, (column, row): (u32, u32)) -> Vec<u8> {
    let (w, n) = (width as usize, size as usize);
    (0..n)
        .flat_map(|y| {
            let at = ((row as usize * n + y) * w + column as usize * n) * 3;
            rgb[at..at + n * 3].to_vec()
        })
        .collect()
}

#[test]
fn the_minus_z_face_is_the_mirrored_render_looking_down_minus_z() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    skybox(d, &["--face-size", "40", "-o", "sky.png"]);
    let names: Vec<String> =
        files_in(d).iter().map(|p| p.file_name().unwrap().to_string_lossy().into_owned()).collect();
    assert_eq!(names, ["sky_nx.png", "sky_ny.png", "sky_nz.png", "sky_px.png", "sky_py.png", "sky_pz.png"]);
    let render = [
        "render",
        "-q",
        "--size",
        "32",
        "--seed",
        "3",
        "--eye",
        "0.15,0.1,0.2",
        "--target",
        "0.15,0.1,-0.8",
        "--up",
        "0,1,0",
        "--fov",
        "90",
        "--width",
        "40",
        "--height",
        "40",
        "--dither",
        "off",
        "--meter",
        "off",
        "-o",
        "view.png",
    ];
    assert_ok(&nebula(d, &render));
    let (w, h, view) = decode(&d.join("view.png"));
    let (fw, fh, face) = decode(&d.join("sky_nz.png"));
    assert_eq!((fw, fh), (w, h));
    assert_eq!(face, mirrored(w, &view), "the -Z face is the horizontal mirror of the render");
    assert!(face.iter().filter(|&&v| v > 10).count() > 100, "the face shows the nebula");
}

#[test]
fn unity_and_godot_faces_are_the_opengl_views_in_their_conventions() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    skybox(d, &["--face-size", "24", "-o", "gl.png"]);
    skybox(d, &["--face-size", "24", "--engine", "unity", "-o", "unity.png"]);
    skybox(d, &["--face-size", "24", "--engine", "godot", "--layout", "faces", "-o", "godot.png"]);
    let face = |name: &str| decode(&d.join(name)).2;
    // Godot's faces are OpenGL's.
    for f in ["px", "nx", "py", "ny", "pz", "nz"] {
        assert_eq!(face(&format!("godot_{f}.png")), face(&format!("gl_{f}.png")), "{f}");
    }
    // Unity's front looks down nebula's -z unmirrored, as a camera does: OpenGL's -Z mirrored.
    // Its "left" is +X (the viewer's right), its up face has the back at the top.
    assert_eq!(face("unity_front.png"), mirrored(24, &face("gl_nz.png")));
    assert_eq!(face("unity_back.png"), mirrored(24, &face("gl_pz.png")));
    assert_eq!(face("unity_left.png"), mirrored(24, &face("gl_px.png")));
    assert_eq!(face("unity_right.png"), mirrored(24, &face("gl_nx.png")));
    // Up and down are OpenGL's upside down: the same directions from a camera turned half a
    // turn, whose per-pixel jitter differs, so alike rather than equal.
    let flipped = |rgb: Vec<u8>| rgb.chunks(24 * 3).rev().flatten().copied().collect::<Vec<u8>>();
    for (unity, gl) in [("unity_up.png", "gl_py.png"), ("unity_down.png", "gl_ny.png")] {
        let psnr = nebula::sys::compare::psnr_u8(&face(unity), &flipped(face(gl)));
        let mirrored_psnr = nebula::sys::compare::psnr_u8(&face(unity), &face(gl));
        assert!(
            psnr > 30.0 && psnr > mirrored_psnr + 3.0,
            "{unity}: {psnr:.1} dB, unflipped {mirrored_psnr:.1} dB"
        );
    }
}

#[test]
fn single_image_layouts_hold_the_faces_in_their_cells() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let n = 16;
    skybox(d, &["--face-size", "16", "-o", "gl.png"]);
    skybox(d, &["--face-size", "16", "--layout", "cross", "-o", "cross.png"]);
    skybox(d, &["--face-size", "16", "--layout", "strip", "-o", "strip.png"]);
    skybox(d, &["--face-size", "16", "--engine", "godot", "-o", "grid.png"]);
    skybox(d, &["--face-size", "16", "--engine", "unity", "--layout", "strip", "-o", "unity-strip.png"]);
    let face = |f: &str| decode(&d.join(format!("gl_{f}.png"))).2;
    let (w, h, cross) = decode(&d.join("cross.png"));
    assert_eq!((w, h), (4 * n, 3 * n));
    for (f, at) in
        [("nx", (0, 1)), ("pz", (1, 1)), ("px", (2, 1)), ("nz", (3, 1)), ("py", (1, 0)), ("ny", (1, 2))]
    {
        assert_eq!(cell(w, &cross, n, at), face(f), "cross cell {at:?}");
    }
    assert!(cell(w, &cross, n, (0, 0)).iter().all(|&v| v == 0), "empty cells are black");
    let order = ["px", "nx", "py", "ny", "pz", "nz"];
    let (w, h, strip) = decode(&d.join("strip.png"));
    assert_eq!((w, h), (6 * n, n));
    let (gw, gh, grid) = decode(&d.join("grid.png"));
    assert_eq!((gw, gh), (2 * n, 3 * n), "Godot's default 2x3");
    // Unity's 6-frame strip is +x -x +y -y +z -z in Unity's axes (nebula's z flipped): its
    // left, right, up, down, front and back faces.
    let (uw, _, unity) = decode(&d.join("unity-strip.png"));
    for (k, f) in order.iter().enumerate() {
        let k = k as u32;
        assert_eq!(cell(w, &strip, n, (k, 0)), face(f), "strip cell {k}");
        assert_eq!(cell(gw, &grid, n, (k % 2, k / 2)), face(f), "grid cell {k}");
    }
    skybox(d, &["--face-size", "16", "--engine", "unity", "-o", "u.png"]);
    for (k, f) in ["left", "right", "up", "down", "front", "back"].iter().enumerate() {
        assert_eq!(
            cell(uw, &unity, n, (k as u32, 0)),
            decode(&d.join(format!("u_{f}.png"))).2,
            "unity strip {f}"
        );
    }
}

#[test]
fn neighbouring_faces_meet_without_a_seam() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let n = 64u32;
    skybox(d, &["--face-size", "64", "--layout", "cross", "--no-stars", "-o", "cross.png"]);
    let (w, _, rgb) = decode(&d.join("cross.png"));
    let at = |x: u32, y: u32, c: usize| f64::from(rgb[((y * w + x) * 3) as usize + c]);
    // Along each seam, the step across it against the steps beside it, inside either face.
    let mut seams = Vec::new();
    let row = |x0: u32, y0: u32| -> (f64, f64) {
        // A vertical seam between columns x0 - 1 and x0, over rows y0..y0 + n.
        let (mut across, mut inside) = (0.0, 0.0);
        for y in y0..y0 + n {
            for c in 0..3 {
                across += (at(x0, y, c) - at(x0 - 1, y, c)).abs();
                inside += ((at(x0 - 1, y, c) - at(x0 - 2, y, c)).abs()
                    + (at(x0 + 1, y, c) - at(x0, y, c)).abs())
                    / 2.0;
            }
        }
        (across, inside)
    };
    let column = |x0: u32, y0: u32| -> (f64, f64) {
        let (mut across, mut inside) = (0.0, 0.0);
        for x in x0..x0 + n {
            for c in 0..3 {
                across += (at(x, y0, c) - at(x, y0 - 1, c)).abs();
                inside += ((at(x, y0 - 1, c) - at(x, y0 - 2, c)).abs()
                    + (at(x, y0 + 1, c) - at(x, y0, c)).abs())
                    / 2.0;
            }
        }
        (across, inside)
    };
    for k in 1..4 {
        seams.push(row(k * n, n));
    }
    seams.push(column(n, n));
    seams.push(column(n, 2 * n));
    for (k, (across, inside)) in seams.iter().enumerate() {
        assert!(*inside > 0.0, "seam {k}: flat faces prove nothing");
        assert!(across <= &(1.5 * inside + 3.0 * f64::from(n)), "seam {k}: {across} across, {inside} beside");
    }
}

fn load_exr(path: &Path) -> nebula::Image {
    nebula::io::exr::load_rgba(path).unwrap()
}

/// Panoramas are one sky turned: OpenGL's looks down -z in its centre, Unity's at a quarter,
/// Godot's at its seam and Unreal's at three quarters, all turning right as u grows.
#[test]
fn every_engines_panorama_is_the_same_sky_turned_to_its_forward() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let n = 32usize;
    for engine in ["opengl", "unity", "godot", "unreal"] {
        skybox(
            d,
            &[
                "--face-size",
                "32",
                "--engine",
                engine,
                "--layout",
                "equirect",
                "--no-stars",
                "-o",
                &format!("{engine}.exr"),
            ],
        );
    }
    let gl = load_exr(&d.join("opengl.exr"));
    assert_eq!((gl.width, gl.height), (64, 32));
    // Where each engine's panorama shows what OpenGL's shows at column i: i + shift, mod 2N.
    for (engine, shift) in [("unity", 3 * n / 2), ("godot", n), ("unreal", n / 2)] {
        let other = load_exr(&d.join(format!("{engine}.exr")));
        let (mut diff, mut total) = (0.0f64, 0.0f64);
        for j in 0..n {
            for i in 0..2 * n {
                let a = gl.pixels[j * 2 * n + i];
                let b = other.pixels[j * 2 * n + (i + shift) % (2 * n)];
                for c in 0..3 {
                    diff += f64::from((a[c] - b[c]).abs());
                    total += f64::from(a[c].abs());
                }
            }
        }
        assert!(total > 0.0);
        assert!(diff < 0.05 * total, "{engine}: {diff} against {total}");
    }
    // The centre of OpenGL's panorama is the centre of its -Z face.
    skybox(d, &["--face-size", "32", "--no-stars", "-o", "f.exr"]);
    let face = load_exr(&d.join("f_nz.exr"));
    let mean = |img: &nebula::Image, x: usize, y: usize| -> f32 {
        let w = img.width as usize;
        (0..4).map(|k| img.pixels[(y + k / 2) * w + x + k % 2][0]).sum::<f32>() / 4.0
    };
    let (centre, face_centre) = (mean(&gl, n - 1, n / 2 - 1), mean(&face, n / 2 - 1, n / 2 - 1));
    assert!((centre - face_centre).abs() <= 0.3 * face_centre.abs() + 1e-4, "{centre} vs {face_centre}");
}

#[test]
fn skybox_faces_keep_a_name_that_is_not_utf8() {
    // The faces' names were built through a lossy string: `sky\xff` became `sky\u{fffd}_px.png`.
    use std::os::unix::ffi::OsStrExt;
    let dir = tempfile::tempdir().unwrap();
    let out = Command::new(env!("CARGO_BIN_EXE_nebula"))
        .current_dir(dir.path())
        .args(SKY)
        .args(["--face-size", "8", "-o"])
        .arg(std::ffi::OsStr::from_bytes(b"sky\xff.png"))
        .output()
        .unwrap();
    assert_ok(&out);
    for face in ["px", "nx", "py", "ny", "pz", "nz"] {
        let name = [&b"sky\xff_"[..], face.as_bytes(), b".png"].concat();
        assert!(dir.path().join(std::ffi::OsStr::from_bytes(&name)).is_file(), "no face {face}");
    }
    assert_eq!(fs::read_dir(dir.path()).unwrap().count(), 6);
}

#[test]
fn skybox_refuses_bad_input_and_writes_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let cases: &[(&[&str], &str)] = &[
        (&["--engine", "quake"], "--engine"),
        (&["--layout", "sphere"], "--layout"),
        (&["--engine", "godot", "--layout", "cross"], "--layout cross: the godot engine takes"),
        (&["--engine", "unreal", "--layout", "faces", "-o", "s.exr"], "--layout faces"),
        (&["--engine", "unreal", "-o", "s.png"], "expected a file name ending in .exr"),
        (&["--face-size", "0"], "--face-size"),
        (&["--face-size", "9000"], "--face-size"),
        (&["-o", "missing/folder/s.png"], "--output"),
        (&["-o", "s.jpg"], "--output"),
    ];
    for (extra, expected) in cases {
        let out = nebula(d, &[SKY, extra].concat());
        assert_eq!(out.status.code(), Some(2), "{extra:?}");
        let text = stderr(&out);
        assert!(text.contains(expected), "{extra:?}: {text}");
        assert_eq!(text.trim().lines().count(), 1, "{extra:?}: {text}");
        assert!(files_in(d).is_empty(), "{extra:?} left {:?}", files_in(d));
    }
}

#[test]
fn a_gpu_skybox_matches_the_cpu() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    // The GPU casts rays: against the CPU's rays, its twin.
    skybox(d, &["--face-size", "32", "--caster", "rays", "-o", "cpu.png"]);
    let out = nebula(d, &[SKY, &["--face-size", "32", "--gpu", "-o", "gpu.png"]].concat());
    if skipped_for_no_adapter("a_gpu_skybox_matches_the_cpu", &out) {
        return;
    }
    for f in ["px", "nx", "py", "ny", "pz", "nz"] {
        let (cpu, gpu) =
            (decode(&d.join(format!("cpu_{f}.png"))).2, decode(&d.join(format!("gpu_{f}.png"))).2);
        let psnr = nebula::sys::compare::psnr_u8(&cpu, &gpu);
        assert!(psnr > 38.0, "face {f}: {psnr:.1} dB");
    }
}

/// `nebula animate` on a small nebula: 40x30, one second at 4 fps, unless `extra` says otherwise.
fn anim<'a>(extra: &[&'a str]) -> Vec<&'a str> {
    let mut args = vec!["animate", "-q", "--size", "24", "--duration", "1"];
    for (flag, value) in [("--width", "40"), ("--height", "30"), ("--fps", "4")] {
        if !extra.contains(&flag) {
            args.extend([flag, value]);
        }
    }
    args.extend_from_slice(extra);
    args
}

#[test]
fn any_shard_renders_the_same_frames() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    assert_ok(&nebula(d, &anim(&["--orbit", "0.5", "-o", "all/f-%02d.png"])));
    let all = files_in(&d.join("all"));
    assert_eq!(all.len(), 4);
    assert_ok(&nebula_with_threads(
        d,
        "1",
        &anim(&["--orbit", "0.5", "--frames", "1..3", "-o", "a/f-%02d.png"]),
    ));
    assert_ok(&nebula(d, &anim(&["--orbit", "0.5", "--frames", "3..=3", "-o", "b/f-%02d.png"])));
    for (shard, frames) in [("a", &[1, 2][..]), ("b", &[3])] {
        assert_eq!(files_in(&d.join(shard)).len(), frames.len());
        for k in frames {
            let name = format!("f-{k:02}.png");
            assert_eq!(
                fs::read(d.join(shard).join(&name)).unwrap(),
                fs::read(d.join("all").join(&name)).unwrap()
            );
        }
    }
    // The orbit moves the camera: every frame differs from the one before.
    for pair in all.windows(2) {
        assert_ne!(fs::read(&pair[0]).unwrap(), fs::read(&pair[1]).unwrap());
    }
}

#[test]
fn a_still_camera_gives_identical_frames() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    assert_ok(&nebula(d, &anim(&["--fps", "3", "-o", "f-%d.png"])));
    let frames = files_in(d);
    assert_eq!(frames.len(), 3);
    for f in &frames[1..] {
        assert_eq!(fs::read(f).unwrap(), fs::read(&frames[0]).unwrap(), "flicker in {}", f.display());
    }
}

const KEYED: &str = r#"
[gas]
size = 24
seed = 5

[emission]
star = [[0.0, 0.0, 0.0, 1.0]]

[camera]
eye = [0.0, 0.5, 2.5]

[render]
width = 40
height = 30

[tone]
exposure = 1.5

[animation]
duration = 1.0
fps = 4.0

[[animation.keys]]
time = 0.0
eye = [0.0, 0.5, 2.5]
exposure = 1.5
star = [[0.0, 0.0, 0.0]]

[[animation.keys]]
time = 0.5
eye = [2.0, 0.5, 1.0]
exposure = 3.0

[[animation.keys]]
time = 1.0
eye = [2.5, 0.0, -0.5]
star = [[0.4, 0.2, 0.0]]
"#;

#[test]
fn keys_in_a_scene_move_the_camera_exposure_and_stars_through_them() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    fs::write(d.join("keys.toml"), KEYED).unwrap();
    assert_ok(&nebula(d, &["animate", "-q", "--scene", "keys.toml", "-o", "f-%d.png"]));
    assert_eq!(files_in(d).len(), 5, "four frames and the scene");
    // At a key's time a frame is the still of the key's camera: frame 2 is at 0.5 s, with the
    // star where the curve through its keys has it then.
    assert_ok(&nebula(d, &["render", "-q", "--scene", "keys.toml", "-o", "still0.png"]));
    // The same pixels (a frame's PNG is deflated faster than a still's, so not the same bytes).
    assert_eq!(decode(&d.join("f-0.png")), decode(&d.join("still0.png")));
    let frame = |k: u32| decode(&d.join(format!("f-{k}.png"))).2;
    let brightness = |rgb: &[u8]| rgb.iter().map(|&v| u64::from(v)).sum::<u64>();
    // Exposure rises toward 3 at the middle key and the eye moves: frames differ.
    assert!(brightness(&frame(2)) > brightness(&frame(0)), "exposure 3 at the middle key");
    // The star keys move the star: without them the last frame is another picture, and the
    // first (where the star is where the scene has it) the same.
    let fixed = KEYED.replace("star = [[0.0, 0.0, 0.0]]\n", "").replace("star = [[0.4, 0.2, 0.0]]\n", "");
    assert_ne!(fixed, KEYED);
    fs::write(d.join("fixed.toml"), fixed).unwrap();
    assert_ok(&nebula(d, &["animate", "-q", "--scene", "fixed.toml", "-o", "fixed-%d.png"]));
    assert_eq!(fs::read(d.join("fixed-0.png")).unwrap(), fs::read(d.join("f-0.png")).unwrap());
    assert_ne!(decode(&d.join("fixed-3.png")).2, frame(3), "the star keys changed nothing");
    // Moving stars bake each frame from the gas held whole: --low-memory is refused, naming them.
    let out = nebula(d, &["animate", "-q", "--scene", "keys.toml", "--low-memory", "-o", "low-%d.png"]);
    assert_eq!(out.status.code(), Some(2), "{}", stderr(&out));
    assert!(
        stderr(&out).contains("--low-memory: cannot stream with keys that move the stars"),
        "{}",
        stderr(&out)
    );
    assert!(!d.join("low-0.png").exists(), "nothing is written");
    // A scene whose keys are out of order is refused, naming the key.
    fs::write(d.join("bad.toml"), KEYED.replace("time = 0.5", "time = 1.5")).unwrap();
    let out = nebula(d, &["animate", "-q", "--scene", "bad.toml", "-o", "bad-%d.png"]);
    assert_eq!(out.status.code(), Some(2));
    assert!(stderr(&out).contains("animation.keys.time"), "{}", stderr(&out));
    fs::write(d.join("equal.toml"), KEYED.replace("time = 0.5", "time = 0.0")).unwrap();
    let out = nebula(d, &["animate", "-q", "--scene", "equal.toml", "-o", "bad-%d.png"]);
    assert_eq!(out.status.code(), Some(2));
    assert!(stderr(&out).contains("animation.keys.time"), "{}", stderr(&out));
    // A key of the wrong type, and a key no key has.
    for (from, to, key) in
        [("exposure = 3.0", "exposure = \"bright\"", "exposure"), ("exposure = 3.0", "zoom = 2.0", "zoom")]
    {
        fs::write(d.join("typed.toml"), KEYED.replace(from, to)).unwrap();
        let out = nebula(d, &["animate", "-q", "--scene", "typed.toml", "-o", "bad-%d.png"]);
        assert_eq!(out.status.code(), Some(2));
        let text = stderr(&out);
        assert!(text.contains("animation.keys") && text.contains(key), "{text}");
        assert_eq!(text.trim().lines().count(), 1, "{text}");
    }
    assert!(!d.join("bad-0.png").exists());
}

#[test]
fn skybox_and_animate_save_the_scene_they_ran() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    // The animation saved with the flags' orbit and fps renders the same frames from the file.
    assert_ok(&nebula(d, &anim(&["--orbit", "0.25", "--save-scene", "a.toml", "-o", "a/f-%d.png"])));
    let saved = nebula::io::scene::read(&d.join("a.toml")).unwrap();
    let animation = saved.animation.expect("the [animation] table");
    assert_eq!((animation.orbit, animation.fps, animation.duration), (0.25, 4.0, 1.0));
    assert_ok(&nebula(d, &["animate", "-q", "--scene", "a.toml", "-o", "b/f-%d.png"]));
    for k in 0..4 {
        let name = format!("f-{k}.png");
        assert_eq!(
            fs::read(d.join("a").join(&name)).unwrap(),
            fs::read(d.join("b").join(&name)).unwrap(),
            "{name}"
        );
    }
    // The skybox's scene holds its eye and face size; from it, the same faces again.
    skybox(d, &["--face-size", "16", "--save-scene", "s.toml", "-o", "one.png"]);
    let saved = nebula::io::scene::read(&d.join("s.toml")).unwrap();
    assert_eq!(saved.camera.eye, nebula::Vec3::new(0.15, 0.1, 0.2));
    assert_eq!((saved.render.width, saved.render.height), (16, 16));
    assert_ok(&nebula(d, &["skybox", "-q", "--scene", "s.toml", "--face-size", "16", "-o", "two.png"]));
    for f in ["px", "nx", "py", "ny", "pz", "nz"] {
        assert_eq!(
            decode(&d.join(format!("one_{f}.png"))).2,
            decode(&d.join(format!("two_{f}.png"))).2,
            "{f}"
        );
    }
}

fn have(tool: &str, test: &str) -> bool {
    let found = Command::new(tool).arg("-version").output().is_ok_and(|o| o.status.success());
    if !found {
        nebula_testkit::skip(test, &format!("no {tool} on the PATH"), nebula_testkit::REQUIRE_FFMPEG);
    }
    found
}

#[test]
fn a_video_has_every_frame_and_a_failing_ffmpeg_leaves_nothing() {
    if !have("ffmpeg", "a_video_has_every_frame") || !have("ffprobe", "a_video_has_every_frame") {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    assert_ok(&nebula(d, &anim(&["--orbit", "1", "--fps", "6", "--video", "orbit.mp4"])));
    let probe = Command::new("ffprobe")
        .args(["-v", "error", "-count_frames", "-select_streams", "v:0"])
        .args(["-show_entries", "stream=codec_name,width,height,pix_fmt,nb_read_frames", "-of", "csv=p=0"])
        .arg(d.join("orbit.mp4"))
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&probe.stdout);
    assert_eq!(text.trim(), "h264,40,30,yuv420p,6", "ffprobe: {text}");
    assert_eq!(files_in(d).len(), 1);
    // ffmpeg failing midway: a clear error, and neither the video nor its temporary file is left.
    let out = nebula(d, &anim(&["--video", "bad.mp4", "--ffmpeg-args", "-c:v no_such_encoder"]));
    assert_eq!(out.status.code(), Some(2));
    assert!(stderr(&out).contains("--video: ffmpeg failed"), "{}", stderr(&out));
    assert_eq!(files_in(d).len(), 1, "{:?}", files_in(d));
}

#[test]
fn animate_refuses_bad_input_before_writing() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let cases: &[(&[&str], &str)] = &[
        (&["--frames", "0..99", "-o", "f-%d.png"], "--frames"),
        (&["--frames", "3..1", "-o", "f-%d.png"], "--frames"),
        (&["--frames", "2..2", "-o", "f-%d.png"], "--frames"),
        (&["--frames", "a..b", "-o", "f-%d.png"], "--frames"),
        (&["-o", "frames.png"], "%d"),
        (&["--fps", "0", "-o", "f-%d.png"], "--fps"),
        (&["--video", "v.avi"], "--video"),
        (&["--width", "41", "--video", "v.mp4"], "even width"),
        (&[], "--output"),
    ];
    for (extra, expected) in cases {
        let out = nebula(d, &anim(extra));
        assert_eq!(out.status.code(), Some(2), "{extra:?}");
        let text = stderr(&out);
        assert!(text.contains(expected), "{extra:?}: {text}");
        assert_eq!(text.trim().lines().count(), 1, "{extra:?}: {text}");
        assert!(files_in(d).is_empty(), "{extra:?} left {:?}", files_in(d));
    }
    // Without ffmpeg on the PATH, a video is refused before anything is rendered.
    let out = Command::new(env!("CARGO_BIN_EXE_nebula"))
        .current_dir(d)
        .env("PATH", d)
        .args(anim(&["-o", "f-%d.png", "--video", "v.mp4"]))
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(stderr(&out).contains("ffmpeg is not on PATH"), "{}", stderr(&out));
    assert!(files_in(d).is_empty(), "{:?}", files_in(d));
}

/// The VDB export against the NRRD export of the same volume, read with OpenVDB's own Python
/// module: names, types, the transform and every voxel.
#[test]
fn vdb_exports_hold_what_nrrd_exports_hold() {
    let python = ["python3", "/usr/bin/python3"].into_iter().find(|p| {
        Command::new(p).args(["-c", "import pyopenvdb, numpy"]).output().is_ok_and(|o| o.status.success())
    });
    let Some(python) = python else {
        let reason = "no python3 with pyopenvdb and numpy";
        nebula_testkit::skip(
            "vdb_exports_hold_what_nrrd_exports_hold",
            reason,
            nebula_testkit::REQUIRE_OPENVDB,
        );
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    for kind in ["density", "emission"] {
        for ext in ["nrrd", "vdb"] {
            assert_ok(&nebula(
                d,
                &["export", kind, "-q", "--size", "20", "--seed", "4", "-o", &format!("{kind}.{ext}")],
            ));
        }
    }
    let script = r#"
import sys, numpy as np, pyopenvdb as vdb
def nrrd(path):
    data = open(path, 'rb').read()
    body = data[data.index(b'\n\n') + 2:]
    return np.frombuffer(body, dtype='<f4').reshape(20, 20, 20, 4)  # z, y, x, channel
def check(path, nrrd_path, grids):
    volume = nrrd(nrrd_path)
    read = {g.name: g for g in vdb.readAll(path)[0]}
    assert sorted(read) == sorted(name for name, _ in grids), sorted(read)
    for name, channels in grids:
        g = read[name]
        assert g.gridClass == vdb.GridClass.FOG_VOLUME, g.gridClass
        assert abs(g.transform.voxelSize()[0] - 0.1) < 1e-7, g.transform.voxelSize()
        for ijk, world in [((0, 0, 0), -0.95), ((19, 19, 19), 0.95)]:
            p = g.transform.indexToWorld(ijk)
            assert all(abs(c - world) < 1e-6 for c in p), p
        if len(channels) == 1:
            assert type(g).__name__ == 'FloatGrid', type(g)
            got = np.zeros((20, 20, 20), dtype=np.float32)
            want = volume[..., channels[0]].transpose(2, 1, 0)  # x, y, z
        else:
            assert type(g).__name__ == 'Vec3SGrid', type(g)
            got = np.zeros((20, 20, 20, 3), dtype=np.float32)
            want = volume[..., channels].transpose(2, 1, 0, 3)
        g.copyToArray(got, ijk=(0, 0, 0))
        assert np.array_equal(got, want), (name, np.abs(got - want).max())
        nonzero = np.count_nonzero(want if want.ndim == 3 else np.any(want != 0, axis=3))
        assert g.activeVoxelCount() == nonzero, (name, g.activeVoxelCount(), nonzero)
        assert 0 < nonzero < 8000, (name, nonzero)
check('density.vdb', 'density.nrrd', [('hydrogen', [0]), ('oxygen', [1]), ('sulfur', [2]), ('neutral', [3])])
check('emission.vdb', 'emission.nrrd', [('density', [3]), ('emission', [0, 1, 2])])
print('ok')
"#;
    let out = Command::new(python).current_dir(d).args(["-c", script]).output().unwrap();
    assert!(
        out.status.success(),
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
}

/// What one reader found in a NRRD file (a line of `tests/readers/nrrd_readers.py`).
#[derive(Debug)]
struct ReaderView {
    dimensions: Vec<usize>,
    spacing: Vec<f64>,
    origin: Vec<f64>,
    components: usize,
    values: Vec<Vec<f32>>,
}

fn parse_reader_line(line: &str) -> (String, ReaderView) {
    let mut parts = line.split_whitespace();
    let name = parts.next().unwrap().to_string();
    let fields: std::collections::HashMap<&str, &str> =
        parts.map(|p| p.split_once('=').unwrap_or_else(|| panic!("{line}"))).collect();
    let numbers = |s: &str| s.split(',').map(|v| v.parse::<f64>().unwrap()).collect::<Vec<_>>();
    let view = ReaderView {
        dimensions: numbers(fields["dimensions"]).iter().map(|&v| v as usize).collect(),
        spacing: numbers(fields["spacing"]),
        origin: numbers(fields["origin"]),
        components: fields["components"].parse().unwrap(),
        values: fields["values"]
            .split(';')
            .map(|voxel| numbers(voxel).iter().map(|&v| v as f32).collect())
            .collect(),
    };
    (name, view)
}

/// ParaView's reader (VTK's vtkNrrdReader), SimpleITK and pynrrd read our exports as we wrote
/// them: a 32³ grid, not 32×32×1 (VTK reads the fields in order and once tripped on the space
/// dimension before the sizes), the spacing 2/N, the first voxel's centre as origin, the channel
/// count, and the voxels' values.
#[test]
fn paraview_simpleitk_and_pynrrd_read_the_nrrd_exports() {
    let test = "paraview_simpleitk_and_pynrrd_read_the_nrrd_exports";
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/readers/nrrd_readers.py");
    let python = std::env::var("NEBULA_NRRD_PYTHON").unwrap_or_else(|_| "python3".into());
    let has_readers = Command::new(&python)
        .args(["-c", "import nrrd, SimpleITK, vtkmodules.vtkIOImage"])
        .output()
        .is_ok_and(|o| o.status.success());
    if !has_readers {
        let reason =
            format!("{python} lacks pynrrd, SimpleITK or vtk (set NEBULA_NRRD_PYTHON to one that has them)");
        nebula_testkit::skip(test, &reason, nebula_testkit::REQUIRE_NRRD_READERS);
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let n = 32usize;
    let voxels = [(16usize, 15usize, 17usize), (9, 20, 14), (22, 11, 19), (0, 0, 0)];
    let size = n.to_string();
    for (kind, extra) in
        [("density", &[][..]), ("emission", &[][..]), ("ionization", &["--model", "physical"][..])]
    {
        let file = format!("{kind}.nrrd");
        assert_ok(&nebula(
            d,
            &[&["export", kind, "-q", "--size", &size, "--seed", "4", "-o", &file], extra].concat(),
        ));
        // Ours: the library's reader for the four-channel volumes, the raw floats for the scalar one.
        let ours: Vec<Vec<f32>> = if kind == "ionization" {
            let bytes = fs::read(d.join(&file)).unwrap();
            let data = &bytes[bytes.len() - n * n * n * 4..];
            voxels
                .iter()
                .map(|&(x, y, z)| {
                    let at = (x + n * (y + n * z)) * 4;
                    vec![f32::from_le_bytes(data[at..at + 4].try_into().unwrap())]
                })
                .collect()
        } else {
            let kind = if kind == "density" {
                nebula::io::nrrd::VolumeKind::Density
            } else {
                nebula::io::nrrd::VolumeKind::Emission
            };
            let volume = nebula::io::nrrd::read(d.join(&file), kind, &nebula::Silent).unwrap();
            voxels.iter().map(|&(x, y, z)| volume.voxels()[x + n * (y + n * z)].to_vec()).collect()
        };
        assert!(ours.iter().flatten().any(|&v| v > 0.0), "{kind}: the voxels checked are all zero");
        let arguments: Vec<String> = voxels.iter().map(|(x, y, z)| format!("{x},{y},{z}")).collect();
        let out = Command::new(&python).arg(&script).arg(d.join(&file)).args(&arguments).output().unwrap();
        assert!(out.status.success(), "{kind}: {}", String::from_utf8_lossy(&out.stderr));
        let text = String::from_utf8(out.stdout).unwrap();
        let views: Vec<(String, ReaderView)> = text.lines().map(parse_reader_line).collect();
        let names: Vec<&str> = views.iter().map(|(name, _)| name.as_str()).collect();
        assert_eq!(names, ["pynrrd", "simpleitk", "vtk"], "{text}");
        let spacing = 2.0 / n as f64;
        let origin = -1.0 + 1.0 / n as f64;
        for (reader, view) in &views {
            assert_eq!(view.dimensions, [n, n, n], "{kind}, {reader}");
            for (&s, &o) in view.spacing.iter().zip(&view.origin) {
                assert!(
                    (s - spacing).abs() < 1e-9 && (o - origin).abs() < 1e-9,
                    "{kind}, {reader}: {view:?}"
                );
            }
            assert_eq!(view.components, if kind == "ionization" { 1 } else { 4 }, "{kind}, {reader}");
            assert_eq!(view.values, ours, "{kind}, {reader}");
        }
    }
}

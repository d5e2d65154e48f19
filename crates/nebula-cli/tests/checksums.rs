//! The same bytes as before: outputs of a few commands against checksums recorded with the
//! release that preceded the library's reorganisation by pipeline stage (commit 0e6afd0). A change
//! to any of these is a change in behaviour, and must be deliberate: the `thesis` preset above
//! all, which is the proof that the method is implemented faithfully.
//!
//! The two NRRD exports are recorded as the code of commit c02ae55 writes them: since issue 13 their headers
//! put `sizes` ahead of `space dimension` (VTK's reader needs that order), and with those two
//! lines swapped back their bytes were still those recorded at 0e6afd0.

use std::path::Path;
use std::process::Command;

use nebula_testkit::fnv1a;

fn run(dir: &Path, args: &[&str]) {
    let out = Command::new(env!("CARGO_BIN_EXE_nebula")).current_dir(dir).args(args).output().unwrap();
    assert!(out.status.success(), "nebula {args:?}: {}", String::from_utf8_lossy(&out.stderr));
}

fn check(dir: &Path, file: &str, expected: u64) {
    let bytes = std::fs::read(dir.join(file)).unwrap();
    assert_eq!(fnv1a(&bytes), expected, "{file} ({} bytes) changed", bytes.len());
}

#[test]
fn the_thesis_preset_at_its_defaults_is_unchanged() {
    let dir = tempfile::tempdir().unwrap();
    run(dir.path(), &["render", "-q", "--preset", "thesis", "-o", "thesis.png"]);
    check(dir.path(), "thesis.png", 0xd058_18b4_46f9_0508);
}

/// The default preset's look has moved on since the checksums were recorded: its gas (octave
/// gain 0.6, contrast, coupled channels, ridges), its bands, its render-time detail and fronts, its
/// dither and its stars, its sculpted gas, sky, exposure, metering and palette, its reddening. With these set back as they
/// were, its pixels must not have moved.
const OLD_GAS_AND_LIGHT: [&str; 32] = [
    "--gain",
    "0.5",
    "--contrast",
    "0",
    "--coupling",
    "0",
    "--ridges",
    "0",
    "--oxygen-ramp=-0.2,0.4",
    "--hydrogen-ramp=0.15,0.4",
    "--sulfur-ramp=0.16,0.4",
    "--sharpness",
    "2",
    "--sculpt",
    "0",
    "--detail",
    "0",
    "--fronts",
    "0",
    "--dither",
    "off",
    "--no-stars",
    "--sky",
    "black",
    "--exposure",
    "1.6",
    "--meter",
    "off",
    "--palette",
    "sho",
    "--tone-map",
    "exponential",
];

/// The casters' dust, which dimmed every channel alike, their step, half the thesis's, and
/// their caster, the rays (render settings, so apart).
const OLD_DUST: [&str; 6] = ["--reddening", "0", "--step", "0.005", "--caster", "rays"];

/// Also its star, placed from the gas, and its camera, which frames the light.
const OLD_PLACEMENT: [&str; 4] = ["--star", "0,0,0", "--eye", "1.3,0.75,2.2"];

/// `nebula render -q` with the old default's pins and `args`.
fn render_old(dir: &Path, args: &[&str]) {
    let mut all = vec!["render", "-q"];
    all.extend(OLD_GAS_AND_LIGHT);
    all.extend(OLD_DUST);
    all.extend(OLD_PLACEMENT);
    all.extend(args);
    run(dir, &all);
}

#[test]
fn stills_and_volumes_are_unchanged() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let small_thesis = ["--preset", "thesis", "--size", "48", "--width", "96", "--height", "72"];
    run(d, &[&["render", "-q"][..], &small_thesis, &["-o", "thesis.png"]].concat());
    check(d, "thesis.png", 0xbd16_eae1_0368_1924);
    render_old(d, &["--size", "48", "--width", "96", "--height", "72", "-o", "default.png"]);
    check(d, "default.png", 0xaf7e_d27d_fb94_0ae7);
    // Its own star, curve and eye; the gas, light and stars set back.
    run(
        d,
        &[
            &["render", "-q"][..],
            &OLD_GAS_AND_LIGHT[..28],
            &OLD_DUST,
            &[
                "--size",
                "40",
                "--star",
                "0.3,-0.2,0.1",
                "--palette",
                "hydrogen",
                "--tone-map",
                "reinhard",
                "--eye",
                "0.2,0.1,0.3",
                "--width",
                "64",
                "--height",
                "48",
                "-o",
                "inside.png",
            ],
        ]
        .concat(),
    );
    check(d, "inside.png", 0x6a3b_cc59_8bd9_ab4e);
    render_old(d, &["--bake", "exact", "--size", "24", "--width", "48", "--height", "36", "-o", "exact.png"]);
    check(d, "exact.png", 0x81f2_9216_70d4_b9de);
    run(
        d,
        &[
            "export",
            "density",
            "-q",
            "--preset",
            "thesis",
            "--size",
            "24",
            "--seed",
            "11",
            "-o",
            "density.nrrd",
        ],
    );
    check(d, "density.nrrd", 0x3b43_4c31_bb1c_3581);
    run(
        d,
        &[
            &["export", "emission", "-q"][..],
            // The gas and the bands; detail, stars and tone are the renderer's.
            &OLD_GAS_AND_LIGHT[..15],
            &["--size", "24", "--star", "2,0.5,0", "-o", "emission.nrrd"],
        ]
        .concat(),
    );
    check(d, "emission.nrrd", 0x94f7_bb22_bf8e_d339);
    // A baked volume has its gas and star already: only the camera, the detail, the curve and the
    // stars.
    let view = [
        "--meter",
        "off",
        "--detail",
        "0",
        "--reddening",
        "0",
        "--step",
        "0.005",
        "--dither",
        "off",
        "--tone-map",
        "exponential",
        "--eye",
        "1.3,0.75,2.2",
        "--no-stars",
        "--sky",
        "black",
        "--exposure",
        "1.6",
        "--width",
        "40",
        "--height",
        "30",
        "--caster",
        "rays",
    ];
    run(d, &[&["render", "-q", "--emission", "emission.nrrd"][..], &view, &["-o", "from.png"]].concat());
    check(d, "from.png", 0xa26f_6c99_6eae_4f18);
}

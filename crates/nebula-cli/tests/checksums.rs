//! The same bytes as before: outputs of a few commands against checksums recorded with the
//! release that preceded the library's reorganisation by pipeline stage (commit 0e6afd0). A change
//! to any of these is a change in behaviour, and must be deliberate: the `thesis` preset above
//! all, which is the proof that the method is implemented faithfully.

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

#[test]
fn stills_and_volumes_are_unchanged() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    run(
        d,
        &[
            "render",
            "-q",
            "--preset",
            "thesis",
            "--size",
            "48",
            "--width",
            "96",
            "--height",
            "72",
            "-o",
            "thesis.png",
        ],
    );
    check(d, "thesis.png", 0xbd16_eae1_0368_1924);
    // The default preset's look moves on (its star is placed from the gas since, its tone is the
    // asinh stretch, its octave gain 0.6, its camera frames the light and it draws stars); with
    // those where they were, its pixels must not.
    run(
        d,
        &[
            "render",
            "-q",
            "--no-stars",
            "--eye",
            "1.3,0.75,2.2",
            "--gain",
            "0.5",
            "--size",
            "48",
            "--star",
            "0,0,0",
            "--tone-map",
            "exponential",
            "--width",
            "96",
            "--height",
            "72",
            "-o",
            "default.png",
        ],
    );
    check(d, "default.png", 0xaf7e_d27d_fb94_0ae7);
    run(
        d,
        &[
            "render",
            "-q",
            "--no-stars",
            "--gain",
            "0.5",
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
    );
    check(d, "inside.png", 0x6a3b_cc59_8bd9_ab4e);
    run(
        d,
        &[
            "render",
            "-q",
            "--no-stars",
            "--eye",
            "1.3,0.75,2.2",
            "--gain",
            "0.5",
            "--bake",
            "exact",
            "--star",
            "0,0,0",
            "--tone-map",
            "exponential",
            "--size",
            "24",
            "--width",
            "48",
            "--height",
            "36",
            "-o",
            "exact.png",
        ],
    );
    check(d, "exact.png", 0x81f2_9216_70d4_b9de);
    run(
        d,
        &["export", "density", "-q", "--gain", "0.5", "--size", "24", "--seed", "11", "-o", "density.nrrd"],
    );
    check(d, "density.nrrd", 0x4723_457f_8c34_fac1);
    run(
        d,
        &[
            "export",
            "emission",
            "-q",
            "--gain",
            "0.5",
            "--size",
            "24",
            "--star",
            "2,0.5,0",
            "-o",
            "emission.nrrd",
        ],
    );
    check(d, "emission.nrrd", 0x5599_5667_1f79_5559);
    run(
        d,
        &[
            "render",
            "-q",
            "--no-stars",
            "--eye",
            "1.3,0.75,2.2",
            "--emission",
            "emission.nrrd",
            "--tone-map",
            "exponential",
            "--width",
            "40",
            "--height",
            "30",
            "-o",
            "from.png",
        ],
    );
    check(d, "from.png", 0xa26f_6c99_6eae_4f18);
}

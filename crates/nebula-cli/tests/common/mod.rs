//! What the end-to-end tests share: running the binary and reading what it wrote.
#![allow(dead_code)] // each test binary uses its own part

use std::fs;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

pub fn nebula(dir: &Path, args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_nebula")).current_dir(dir).args(args).output().expect("nebula runs")
}

pub fn nebula_with_threads(dir: &Path, threads: &str, args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_nebula"))
        .current_dir(dir)
        .env("RAYON_NUM_THREADS", threads)
        .args(args)
        .output()
        .expect("nebula runs")
}

pub fn stderr(out: &Output) -> String {
    String::from_utf8_lossy(&out.stderr).into_owned()
}

pub fn assert_ok(out: &Output) {
    assert!(out.status.success(), "failed: {}", stderr(out));
}

pub fn files_in(dir: &Path) -> Vec<PathBuf> {
    let mut files: Vec<PathBuf> = fs::read_dir(dir).unwrap().map(|e| e.unwrap().path()).collect();
    files.sort();
    files
}

pub fn decode(path: &Path) -> (u32, u32, Vec<u8>) {
    let decoder = png::Decoder::new(std::io::BufReader::new(fs::File::open(path).unwrap()));
    let mut reader = decoder.read_info().unwrap();
    let mut buf = vec![0; reader.output_buffer_size().unwrap()];
    let info = reader.next_frame(&mut buf).unwrap();
    assert_eq!(info.color_type, png::ColorType::Rgb);
    buf.truncate(info.buffer_size());
    (info.width, info.height, buf)
}

/// Bad input: exit code 2, one line on stderr naming `names`, and nothing written.
pub fn assert_refused(args: &[&str], names: &str) {
    let dir = tempfile::tempdir().unwrap();
    let bad_volume = dir.path().join("bad.nrrd");
    fs::write(
        &bad_volume,
        b"NRRD0004\ntype: float\ndimension: 4\nsizes: 4 8 8 8\nencoding: raw\nendian: little\n\n\0\0\0\0",
    )
    .unwrap();
    let before = files_in(dir.path());
    let out = nebula(dir.path(), args);
    let text = stderr(&out);
    assert_eq!(out.status.code(), Some(2), "{args:?}: {text}");
    assert_eq!(text.trim_end().lines().count(), 1, "{args:?}: not one line: {text}");
    assert!(text.contains(names), "{args:?}: '{text}' does not name {names}");
    assert!(!text.contains("panicked"), "{args:?}: {text}");
    assert_eq!(files_in(dir.path()), before, "{args:?} left files behind");
}

/// Whether a `--gpu` run failed for want of a GPU adapter, and only for that: then `test` is
/// reported skipped (a failure under NEBULA_REQUIRE_GPU=1) and the caller returns. A run that
/// failed any other way fails the test, and so does one that failed while this process finds an
/// adapter: only a missing adapter is a reason to skip.
pub fn skipped_for_no_adapter(test: &str, out: &Output) -> bool {
    if out.status.success() {
        return false;
    }
    let text = stderr(out);
    let reason =
        no_adapter_here().unwrap_or_else(|why| panic!("{test}: the GPU run failed, but {why}: {text}"));
    let said = text.trim_end().lines().last().unwrap_or_default();
    assert_eq!(out.status.code(), Some(2), "{test}: {text}");
    assert!(
        said.starts_with(&format!("error: --gpu: {reason}")),
        "{test}: the GPU run failed, and not for want of an adapter: {text}"
    );
    nebula_testkit::skip(test, said, nebula_testkit::REQUIRE_GPU);
    true
}

/// `Ok` with how `GpuError::NoAdapter` begins where `nebula_gpu::Gpu::headless`, the CLI's way to
/// open a device, finds no adapter in this process; `Err` with what happened instead.
#[cfg(feature = "gpu")]
pub fn no_adapter_here() -> Result<String, String> {
    use nebula_gpu::{Gpu, GpuError};
    match Gpu::headless() {
        Err(GpuError::NoAdapter(_)) => Ok(GpuError::NoAdapter(String::new()).to_string()),
        Err(e) => Err(format!("opening the device failed otherwise than for want of an adapter: {e}")),
        Ok(gpu) => Err(format!("there is an adapter here ({})", gpu.adapter().name)),
    }
}

/// Without the `gpu` feature no adapter is looked for: a `--gpu` run's failure is no skip.
#[cfg(not(feature = "gpu"))]
pub fn no_adapter_here() -> Result<String, String> {
    Err("this build has no GPU support (the `gpu` feature is off), so no adapter was looked for".into())
}

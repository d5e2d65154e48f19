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

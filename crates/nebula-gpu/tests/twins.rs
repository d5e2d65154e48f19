//! Each GPU kernel names its CPU twin, and every `nebula::` path the shaders cite still exists:
//! the names are how a reader finds the code a shader mirrors, so a stale one is a bug.

use std::path::{Path, PathBuf};

fn shaders() -> Vec<(String, String)> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("shaders");
    let mut out: Vec<(String, String)> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "wgsl"))
        .map(|p| {
            (p.file_name().unwrap().to_string_lossy().into_owned(), std::fs::read_to_string(&p).unwrap())
        })
        .collect();
    out.sort();
    out
}

fn library_sources() -> (PathBuf, String) {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../nebula/src");
    let mut text = String::new();
    let mut stack = vec![root.clone()];
    while let Some(dir) = stack.pop() {
        for entry in std::fs::read_dir(&dir).unwrap() {
            let path = entry.unwrap().path();
            if path.is_dir() {
                stack.push(path);
            } else if path.extension().is_some_and(|e| e == "rs") {
                text.push_str(&std::fs::read_to_string(&path).unwrap());
            }
        }
    }
    (root, text)
}

/// The backticked `nebula::...` paths of a text.
fn cited_paths(text: &str) -> Vec<String> {
    text.split('`').skip(1).step_by(2).filter(|s| s.starts_with("nebula::")).map(str::to_string).collect()
}

#[test]
fn every_kernel_names_its_cpu_twin() {
    let shaders = shaders();
    assert!(shaders.len() >= 4, "found {} shaders", shaders.len());
    for (name, text) in &shaders {
        let lines: Vec<&str> = text.lines().collect();
        for (i, line) in lines.iter().enumerate() {
            if !line.starts_with("@compute") {
                continue;
            }
            let comment: Vec<&str> =
                lines[..i].iter().rev().take_while(|l| l.starts_with("//")).copied().collect();
            assert!(
                comment.iter().any(|l| l.contains("`nebula::")),
                "{name}:{}: the kernel `{}` names no CPU twin",
                i + 1,
                lines.get(i + 1).unwrap_or(&"")
            );
        }
    }
}

#[test]
fn every_cited_twin_exists() {
    let (root, library) = library_sources();
    for (name, text) in shaders() {
        let paths = cited_paths(&text);
        assert!(!paths.is_empty(), "{name} cites no CPU code");
        for path in paths {
            let segments: Vec<&str> = path.trim_start_matches("nebula::").split("::").collect();
            // Modules lead the path (folders or files under src/); items follow.
            let mut dir = root.clone();
            let mut items = &segments[..];
            while let Some((first, rest)) = items.split_first() {
                if !(dir.join(first).is_dir() || dir.join(format!("{first}.rs")).is_file()) {
                    break;
                }
                dir = dir.join(first);
                items = rest;
            }
            for item in items {
                let defined = ["fn", "struct", "enum", "const", "mod"]
                    .iter()
                    .any(|kind| library.contains(&format!("{kind} {item}")));
                assert!(defined, "{name}: `{path}` names `{item}`, which the library does not define");
            }
        }
    }
}

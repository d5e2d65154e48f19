//! The library's modules import one way: each stage only from the stages and layers before it.
//! This reads the sources, so a new `use` that points upward fails here, not in a review.

use std::path::{Path, PathBuf};

/// The layers, lowest first. A module may import from its own layer and those before it.
const LAYERS: &[&str] = &[
    "error", "sys", "grid", "params", "gas", "bake", "render", "tonemap", "skybox", "io", "memory",
    "pipeline",
];

/// Where the crate root's re-exports come from.
fn layer_of_reexport(name: &str) -> Option<&'static str> {
    Some(match name {
        "Error" | "Result" | "human_bytes" => "error",
        "Progress" | "Silent" | "Stage" => "sys",
        "Density" | "Emission" | "Volume" => "grid",
        "BakeMethod" | "Camera" | "EmissionParams" | "GasParams" | "Palette" | "Preset" | "Ramp"
        | "RenderParams" | "Scene" | "ToneMap" | "ToneParams" => "params",
        "generate" => "gas",
        "bake" => "bake",
        "render_reference" | "Image" => "render",
        "tonemap" => "tonemap",
        "io" => "io",
        "memory" => "memory",
        "Nebula" | "pipeline" => "pipeline",
        "Vec3" | "Vec4" => "error", // glam's, below everything
        other => return LAYERS.iter().copied().find(|l| *l == other),
    })
}

fn rank(layer: &str) -> usize {
    LAYERS.iter().position(|l| *l == layer).unwrap_or_else(|| panic!("unknown layer {layer}"))
}

fn sources(dir: &Path, out: &mut Vec<PathBuf>) {
    for entry in std::fs::read_dir(dir).unwrap() {
        let path = entry.unwrap().path();
        if path.is_dir() {
            sources(&path, out);
        } else if path.extension().is_some_and(|e| e == "rs") {
            out.push(path);
        }
    }
}

/// The library code of a file: everything before its test module.
fn library_code(text: &str) -> &str {
    text.find("#[cfg(test)]\nmod tests").map_or(text, |at| &text[..at])
}

/// Every `crate::name` a text mentions, with its line number.
fn crate_paths(text: &str) -> Vec<(usize, String)> {
    let mut found = Vec::new();
    for (number, line) in text.lines().enumerate() {
        let code = line.split("//").next().unwrap_or("");
        let mut rest = code;
        while let Some(at) = rest.find("crate::") {
            let before = rest[..at].chars().last();
            rest = &rest[at + "crate::".len()..];
            if before.is_some_and(|c| c.is_alphanumeric() || c == '_') {
                continue; // `$crate::` in macros counts too; `foocrate::` does not exist
            }
            let name: String = rest.chars().take_while(|c| c.is_alphanumeric() || *c == '_').collect();
            if !name.is_empty() {
                found.push((number + 1, name));
            }
        }
    }
    found
}

#[test]
fn layers_import_downward() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let mut files = Vec::new();
    sources(&root, &mut files);
    assert!(files.len() > 20, "found only {} sources", files.len());
    let mut upward = Vec::new();
    for file in &files {
        let relative = file.strip_prefix(&root).unwrap();
        let top = relative.components().next().unwrap().as_os_str().to_str().unwrap().trim_end_matches(".rs");
        if top == "lib" {
            continue;
        }
        let own = rank(top);
        let text = std::fs::read_to_string(file).unwrap();
        for (line, name) in crate_paths(library_code(&text)) {
            let layer = layer_of_reexport(&name)
                .unwrap_or_else(|| panic!("{}:{line}: crate::{name} is in no layer", relative.display()));
            if rank(layer) > own {
                upward.push(format!(
                    "{}:{line}: `{top}` imports crate::{name} from `{layer}`",
                    relative.display()
                ));
            }
        }
    }
    assert!(upward.is_empty(), "imports that point upward:\n{}", upward.join("\n"));
}

#[test]
fn the_checker_sees_paths_and_skips_comments() {
    let text = "use crate::grid::Volume;\n// crate::memory in a comment\nlet x = crate::render::fast::TERMINATION;\n";
    assert_eq!(crate_paths(text), vec![(1, "grid".to_string()), (3, "render".to_string())]);
    assert_eq!(library_code("a\n#[cfg(test)]\nmod tests {\n crate::memory\n}"), "a\n");
}

/// The library's sources, relative to `src/`, whose code (comments and test modules left out)
/// has a line matching `hits`.
fn sources_where(hits: impl Fn(&str) -> bool) -> Vec<String> {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let mut files = Vec::new();
    sources(&root, &mut files);
    let mut found: Vec<String> = files
        .iter()
        .filter(|file| {
            let text = std::fs::read_to_string(file).unwrap();
            library_code(&text).lines().any(|line| hits(line.split("//").next().unwrap_or("")))
        })
        .map(|file| file.strip_prefix(&root).unwrap().to_string_lossy().replace('\\', "/"))
        .collect();
    found.sort();
    found
}

/// `unsafe` is where ARCHITECTURE.md says it is: the SIMD kernels, large buffers and the
/// temporary file's link into place. A new `unsafe` elsewhere fails here, not in a review.
#[test]
fn unsafe_code_lives_in_the_kernels_the_buffers_and_the_atomic_file() {
    let word = |line: &str| {
        line.match_indices("unsafe").any(|(at, _)| {
            let before = line[..at].chars().last();
            let after = line[at + "unsafe".len()..].chars().next();
            !before.is_some_and(|c| c.is_alphanumeric() || c == '_')
                && !after.is_some_and(|c| c.is_alphanumeric() || c == '_')
        })
    };
    let expected = [
        "gas/grid_fbm.rs",
        "io/atomic.rs",
        "render/fast/march.rs",
        "render/fast/slices/blend.rs",
        "render/fast/slices/shaded.rs",
        "render/fast/slices/x86.rs",
        "render/fast/x86.rs",
        "sys/alloc.rs",
        "sys/simd.rs",
    ];
    assert_eq!(sources_where(word), expected);
}

/// Files are created, written, renamed and removed only in `io` (`sys::sysmem` reads `/proc`
/// and the cgroup files, which is reading only).
#[test]
fn only_io_writes_files() {
    let writes = |line: &str| {
        ["File::create", "fs::write", "OpenOptions", "create_dir", "fs::rename", "remove_file", "fs::copy"]
            .iter()
            .any(|call| line.contains(call))
    };
    let outside_io: Vec<String> =
        sources_where(writes).into_iter().filter(|f| !f.starts_with("io/")).collect();
    assert!(outside_io.is_empty(), "files written outside io: {outside_io:?}");
}

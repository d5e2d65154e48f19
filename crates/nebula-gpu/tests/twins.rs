//! Each GPU kernel names its CPU twin, and every `nebula::` path the shaders cite names what it
//! says: the names are how a reader finds the code a shader mirrors, so a stale one is a bug.
//!
//! A citation names the module where its item is defined, not a re-export: `nebula::a::b::f`
//! is `fn f` in `src/a/b.rs` or `src/a/b/mod.rs`, and `nebula::a::T::m` is `fn m` in an `impl`
//! of `T` in `src/a.rs` or `src/a/mod.rs`. A `fn` of that name elsewhere does not count.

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

fn library_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../nebula/src")
}

/// The backticked `nebula::...` paths of a text.
fn cited_paths(text: &str) -> Vec<String> {
    text.split('`').skip(1).step_by(2).filter(|s| s.starts_with("nebula::")).map(str::to_string).collect()
}

/// The source file of the module a citation's leading segments name, and the segments after it
/// (the item, or a type and its method). A module is `name.rs` or `name/mod.rs` in its parent's
/// folder; a module in `name.rs` keeps its own modules in `name/`.
fn resolve<'a>(root: &Path, path: &'a str) -> Result<(PathBuf, Vec<&'a str>), String> {
    let segments: Vec<&str> = path
        .strip_prefix("nebula::")
        .ok_or_else(|| format!("`{path}` is not a `nebula::` path"))?
        .split("::")
        .collect();
    let mut file = root.join("lib.rs");
    let mut dir = root.to_path_buf();
    let mut rest = &segments[..];
    while let Some((first, tail)) = rest.split_first() {
        let flat = dir.join(format!("{first}.rs"));
        let folder = dir.join(first).join("mod.rs");
        file = match (flat.is_file(), folder.is_file()) {
            (true, false) => flat,
            (false, true) => folder,
            (true, true) => {
                return Err(format!("`{path}`: both {} and {} exist", flat.display(), folder.display()));
            }
            (false, false) => break,
        };
        dir = dir.join(first);
        rest = tail;
    }
    Ok((file, rest.to_vec()))
}

/// The text with its `//` comments removed, so that a name in a comment defines nothing.
fn code_of(text: &str) -> String {
    text.lines().map(|line| line.split("//").next().unwrap_or("")).collect::<Vec<_>>().join("\n")
}

fn is_ident(c: char) -> bool {
    c.is_alphanumeric() || c == '_'
}

/// Where `word` stands as a whole word in `text` (not as part of a longer identifier).
fn word_positions<'a>(text: &'a str, word: &'a str) -> impl Iterator<Item = usize> + 'a {
    text.match_indices(word).map(|(i, _)| i).filter(move |&i| {
        let before = text[..i].chars().next_back();
        let after = text[i + word.len()..].chars().next();
        !before.is_some_and(is_ident) && !after.is_some_and(is_ident)
    })
}

/// Whether `code` defines `name` as an item (`fn`, `struct`, `enum`, `const`, ...) at its top
/// level: not within another item, such as a method in an `impl` or a helper in a `fn`.
fn defines(code: &str, name: &str) -> bool {
    ["fn", "struct", "enum", "union", "trait", "type", "const", "static", "mod", "macro_rules!"].iter().any(
        |kind| {
            let definition = format!("{kind} {name}");
            word_positions(code, &definition).any(|i| depth_at(code, i) == 0)
        },
    )
}

/// How many braces are open at byte `i` of `code`.
fn depth_at(code: &str, i: usize) -> isize {
    code[..i].chars().map(|c| (c == '{') as isize - (c == '}') as isize).sum()
}

/// The type an `impl` header (what lies between `impl` and `{`) implements for, without its path
/// or generics: `<T> Trait for a::Ty<T> where T: Copy` gives `Ty`.
fn impl_target(header: &str) -> &str {
    let mut header = header.trim_start();
    // The impl's own generics, which may hold `for<'a>` and `>`s of their own.
    if header.starts_with('<') {
        let mut depth = 0usize;
        for (i, c) in header.char_indices() {
            match c {
                '<' => depth += 1,
                '>' => {
                    depth -= 1;
                    if depth == 0 {
                        header = &header[i + 1..];
                        break;
                    }
                }
                _ => {}
            }
        }
    }
    let header = &header[..word_positions(header, "where").next().unwrap_or(header.len())];
    let target = word_positions(header, "for").last().map_or(header, |i| &header[i + "for".len()..]);
    let target = target.split('<').next().unwrap_or(target).trim();
    target.rsplit("::").next().unwrap_or(target)
}

/// The bodies of the `impl` blocks for type `ty` in `code`: `impl Ty {`, `impl<T> Trait for Ty<T> {`.
fn impl_bodies<'a>(code: &'a str, ty: &str) -> Vec<&'a str> {
    let mut bodies = Vec::new();
    for start in word_positions(code, "impl") {
        let Some(open) = code[start..].find('{').map(|o| start + o) else { continue };
        let target = impl_target(&code[start + "impl".len()..open]);
        if target != ty {
            continue;
        }
        let mut depth = 0usize;
        for (i, c) in code[open..].char_indices() {
            match c {
                '{' => depth += 1,
                '}' => {
                    depth -= 1;
                    if depth == 0 {
                        bodies.push(&code[open + 1..open + i]);
                        break;
                    }
                }
                _ => {}
            }
        }
    }
    bodies
}

/// Whether the citation `path` names an item defined where it says, or why not.
fn check_citation(root: &Path, path: &str) -> Result<(), String> {
    let (file, items) = resolve(root, path)?;
    let code = code_of(&std::fs::read_to_string(&file).map_err(|e| format!("{}: {e}", file.display()))?);
    let shown = file.strip_prefix(root).unwrap_or(&file).display().to_string();
    match items[..] {
        // A module.
        [] => Ok(()),
        [item] if defines(&code, item) => Ok(()),
        [item] => Err(format!("`{path}`: {shown} defines no `{item}`")),
        [ty, method] => {
            let found = impl_bodies(&code, ty).iter().any(|body| defines(body, method));
            if found {
                Ok(())
            } else {
                Err(format!("`{path}`: no `impl {ty}` in {shown} defines `fn {method}`"))
            }
        }
        _ => Err(format!("`{path}`: {shown} has no module `{}`", items[0])),
    }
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
fn every_cited_twin_is_defined_where_it_says() {
    let root = library_root();
    let mut wrong = Vec::new();
    for (name, text) in shaders() {
        let paths = cited_paths(&text);
        assert!(!paths.is_empty(), "{name} cites no CPU code");
        for path in paths {
            if let Err(why) = check_citation(&root, &path) {
                wrong.push(format!("{name}: {why}"));
            }
        }
    }
    assert!(wrong.is_empty(), "citations that name no such item:\n{}", wrong.join("\n"));
}

/// The checker itself: it accepts an item where it is defined and refuses the same name cited
/// from a module, or as a type's, that does not define it, though a `fn` of that name exists
/// elsewhere.
#[test]
fn a_twin_cited_from_the_wrong_module_is_refused() {
    let root = library_root();
    for right in [
        "nebula::params::emission::Ramp::strength_with",
        "nebula::bake::sweep::cell_update",
        "nebula::bake::photoionization::Octant::sweep",
        "nebula::render::fronts::MAX_SHIFT",
        "nebula::bake",
    ] {
        assert_eq!(check_citation(&root, right), Ok(()), "{right}");
    }
    for wrong in [
        // `strength_with` is `Ramp`'s, in params/emission.rs.
        "nebula::params::Ramp::strength_with",
        "nebula::render::fronts::strength_with",
        // `cell_update` is in bake/sweep.rs, not in its parent or a sibling.
        "nebula::bake::cell_update",
        "nebula::bake::photoionization::cell_update",
        // A method of another type in the same file.
        "nebula::bake::photoionization::Cell::sweep",
        // A method cited as a free function of its module.
        "nebula::bake::photoionization::sweep",
        // No such module.
        "nebula::bake::nowhere::cell_update",
    ] {
        assert!(check_citation(&root, wrong).is_err(), "{wrong} was accepted");
    }
}

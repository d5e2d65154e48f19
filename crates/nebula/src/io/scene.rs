//! Scene files: a [`Scene`] as TOML, one table per stage, keys named as the command line's flags
//! (`[gas] frequency`, `[emission] oxygen_ramp`, `[camera] fov`). Missing keys take their
//! defaults; unknown keys, wrong types and invalid values are refused with the key named.

use std::path::Path;

use crate::error::{Error, Result};
use crate::io::AtomicFile;
use crate::params::{Model, PhysicalParams, Scene};

/// Parses and validates a scene. The error is one line that names the key at fault.
pub fn from_toml(text: &str) -> std::result::Result<Scene, String> {
    let scene: Scene = toml::from_str(text).map_err(|e| describe(text, &e))?;
    scene.validate().map_err(|e| e.to_string())?;
    // The same values as flags are refused without `--model physical`; here too, rather than
    // ignored.
    if scene.emission.model == Model::Thesis && !scene.emission.physical.is_default() {
        return Err("emission.physical: the thesis model has no physical inputs, so these would be \
                    ignored; expected emission.model = \"physical\" beside them, or no such table"
            .into());
    }
    Ok(scene)
}

/// The scene as TOML; [`from_toml`] reads it back equal, except the physical model's inputs
/// under the thesis model, which nothing reads and which are left out.
pub fn to_toml(scene: &Scene) -> String {
    let unread = scene.emission.model == Model::Thesis && !scene.emission.physical.is_default();
    let scene = if unread {
        let mut kept = scene.clone();
        kept.emission.physical = PhysicalParams::default();
        std::borrow::Cow::Owned(kept)
    } else {
        std::borrow::Cow::Borrowed(scene)
    };
    // Every field is a number, a string, an array or a table: serialising cannot fail.
    toml::to_string_pretty(scene.as_ref()).unwrap_or_else(|e| unreachable!("a scene always serialises: {e}"))
}

/// The largest scene file read: scenes are a few hundred bytes.
const MAX_SCENE_BYTES: u64 = 1 << 20;

/// Reads a scene file; every part must be valid.
pub fn read(path: &Path) -> Result<Scene> {
    use std::io::Read;
    let file = crate::io::open_input(path)?;
    let mut bytes = Vec::new();
    file.take(MAX_SCENE_BYTES + 1).read_to_end(&mut bytes).map_err(|e| Error::io(path, e))?;
    if bytes.len() as u64 > MAX_SCENE_BYTES {
        return Err(Error::format(
            path,
            "is larger than 1 MiB; expected a scene file (a few hundred bytes of TOML)",
        ));
    }
    let text = String::from_utf8(bytes)
        .map_err(|_| Error::format(path, "is not UTF-8 text; expected a TOML scene"))?;
    from_toml(&text).map_err(|reason| Error::format(path, reason))
}

/// Writes a scene file atomically.
pub fn write(scene: &Scene, path: &Path) -> Result<()> {
    AtomicFile::create(path)?.write_all_and_commit(to_toml(scene).as_bytes())
}

/// A TOML error as one line: `[table] key: message` where the position is known.
fn describe(text: &str, error: &toml::de::Error) -> String {
    let message = error.message().trim().replace('\n', " ");
    let Some(span) = error.span() else {
        return message;
    };
    let start = span.start.min(text.len());
    let line_start = text[..start].rfind('\n').map_or(0, |i| i + 1);
    let line = text[line_start..].lines().next().unwrap_or("").trim();
    let table = text[..line_start]
        .lines()
        .rev()
        .map(str::trim)
        .find(|l| l.starts_with('['))
        .map(|l| l.trim_matches(|c| c == '[' || c == ']').trim().to_string());
    match (line.split_once('=').map(|(key, _)| key.trim()), table) {
        (Some(key), Some(table)) if !line.starts_with('[') => format!("{table}.{key}: {message}"),
        (Some(key), None) => format!("{key}: {message}"),
        _ if line.starts_with('[') => format!("{line}: {message}"),
        _ => format!("line {}: {message}", text[..start].lines().count().max(1)),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{Palette, Star, ToneMap, Vec3};

    #[test]
    fn physical_inputs_without_the_physical_model_are_refused() {
        let table = "[emission.physical]\nionizing_photons = [1e49]\n";
        let why = from_toml(table).unwrap_err();
        assert!(why.starts_with("emission.physical: the thesis model has no physical inputs"), "{why}");
        let scene = from_toml(&format!("[emission]\nmodel = \"physical\"\n{table}")).unwrap();
        assert_eq!(scene.emission.physical.ionizing_photons, vec![1e49]);
        // Such inputs, left under the thesis model (the viewer's panel keeps them when the model
        // is switched back), are not written, so the file reads back.
        let mut thesis = scene.clone();
        thesis.emission.model = Model::Thesis;
        let again = from_toml(&to_toml(&thesis)).unwrap();
        assert_eq!(again.emission.physical, PhysicalParams::default());
        assert_eq!(from_toml(&to_toml(&scene)).unwrap(), scene);
    }

    #[test]
    fn a_lone_star_as_older_files_write_it_still_loads() {
        let scene = from_toml("[emission]\nstar = [0.25, -0.5, 0.0]\n").unwrap();
        assert_eq!(scene.emission.stars, vec![Star::at(Vec3::new(0.25, -0.5, 0.0))]);
        let scene = from_toml("[emission]\nstar = [0.25, -0.5, 0.0, 2.0]\n").unwrap();
        assert_eq!(scene.emission.stars, vec![Star { position: Vec3::new(0.25, -0.5, 0.0), reach: 2.0 }]);
    }

    #[test]
    fn the_empty_file_is_the_default_scene() {
        assert_eq!(from_toml("").unwrap(), Scene::default());
    }

    #[test]
    fn keys_are_the_command_lines_names() {
        let text = "[gas]\nfrequency = 4.5\n[emission]\nstar = [[0.25, -0.5, 0.0], [1, 2, 3, 0.5]]\npalette = \"hydrogen\"\n\
                    oxygen_ramp = [-0.1, 0.3]\n[camera]\nfov = 60.0\n[tone]\ntone_map = \"reinhard\"\n";
        let scene = from_toml(text).unwrap();
        assert_eq!(scene.gas.base_frequency, 4.5);
        let stars =
            [Star::at(Vec3::new(0.25, -0.5, 0.0)), Star { position: Vec3::new(1.0, 2.0, 3.0), reach: 0.5 }];
        assert_eq!(scene.emission.stars, stars);
        assert_eq!(scene.emission.palette, Palette::Hydrogen);
        assert_eq!((scene.emission.oxygen.a, scene.emission.oxygen.b), (-0.1, 0.3));
        assert_eq!(scene.camera.fov_y_degrees, 60.0);
        assert_eq!(scene.tone.tone_map, ToneMap::Reinhard);
    }

    #[test]
    fn scenes_round_trip_through_text_and_files() {
        let mut scene = Scene::default();
        scene.gas.seed = 77;
        scene.emission.stars =
            vec![Star::at(Vec3::new(0.25, -0.5, 0.0)), Star { position: Vec3::ONE, reach: 2.0 }];
        scene.camera.eye = Vec3::new(0.1, 0.2, 0.3);
        scene.tone.tone_map = ToneMap::Reinhard;
        assert_eq!(from_toml(&to_toml(&scene)).unwrap(), scene);
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("scene.toml");
        write(&scene, &path).unwrap();
        assert_eq!(read(&path).unwrap(), scene);
    }

    #[test]
    fn the_readmes_example_is_the_default_scene() {
        let readme = include_str!("../../../../README.md");
        let start = readme.find("```toml\n[gas]").expect("a scene example in the README") + "```toml\n".len();
        let example = &readme[start..start + readme[start..].find("```").unwrap()];
        assert_eq!(from_toml(example).unwrap(), Scene::default());
        // And it names every key a saved scene holds.
        let keys = |text: &str| -> Vec<String> {
            text.lines().filter_map(|l| l.split_once(" = ").map(|(k, _)| k.trim().to_string())).collect()
        };
        assert_eq!(keys(example), keys(&to_toml(&Scene::default())));
    }

    #[test]
    fn bad_files_name_the_key() {
        let error = |text: &str| from_toml(text).unwrap_err();
        assert!(error("[gas]\nsize = 4\n").starts_with("size: expected"), "{}", error("[gas]\nsize = 4\n"));
        let unknown = error("[gas]\ncolour = 1\n");
        assert!(unknown.contains("colour"), "{unknown}");
        let wrong_type = error("[gas]\nseed = \"five\"\n");
        assert!(wrong_type.starts_with("gas.seed: "), "{wrong_type}");
        let palette = error("[emission]\npalette = \"rainbow\"\n");
        assert!(palette.starts_with("emission.palette: ") && palette.contains("rainbow"), "{palette}");
        let star = error("[emission]\nstar = [[0, 0]]\n");
        assert!(star.starts_with("emission.star: ") && star.contains("[x, y, z]"), "{star}");
        let star = error("[emission]\nstar = \"centre\"\n");
        assert!(star.starts_with("emission.star: ") && star.contains("[x, y, z]"), "{star}");
        let table = error("[lights]\nstar = [0, 0, 0]\n");
        assert!(table.contains("lights"), "{table}");
        for e in [unknown, wrong_type, palette, star, table] {
            assert!(!e.contains('\n'), "one line: {e}");
        }
        let missing = read(Path::new("/nonexistent/scene.toml")).unwrap_err();
        assert!(missing.to_string().starts_with("/nonexistent/scene.toml: "), "{missing}");
    }
}

//! Scenes in the viewer: the library's [`Scene`], read and written by `nebula::io::scene`, with
//! the one rule the viewer adds: it re-bakes live, so only with the sweep.

use std::path::Path;

use nebula::{BakeMethod, Scene};

/// Checks that the viewer can show the scene: valid, and baked with the sweep.
pub fn check_viewable(scene: &Scene) -> Result<(), String> {
    scene.validate().map_err(|e| e.to_string())?;
    if scene.emission.method != BakeMethod::Sweep {
        return Err(format!(
            "bake: the viewer re-bakes live with the sweep, not `{}`; render stills with the reference \
             bake with `nebula render --bake exact`",
            scene.emission.method.name()
        ));
    }
    Ok(())
}

/// Whether the scene's light is cast with render-time fronts: asked for, and from the thesis's
/// model (the physical model bakes its light from the ionization state).
pub fn fronts_at_render_time(scene: &Scene) -> bool {
    scene.render.fronts > 0.0 && scene.emission.model == nebula::Model::Thesis
}

/// Reads a scene file the viewer can show.
pub fn load(path: &Path) -> Result<Scene, String> {
    let scene = nebula::io::scene::read(path).map_err(|e| e.to_string())?;
    check_viewable(&scene).map_err(|e| format!("{}: {e}", path.display()))?;
    Ok(scene)
}

/// Writes the scene atomically.
pub fn save(scene: &Scene, path: &Path) -> Result<(), String> {
    nebula::io::scene::write(scene, path).map_err(|e| e.to_string())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_default_scene_is_viewable_and_round_trips() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("scene.toml");
        let mut scene = Scene::default();
        check_viewable(&scene).unwrap();
        scene.gas.seed = 77;
        save(&scene, &path).unwrap();
        assert_eq!(load(&path).unwrap(), scene);
    }

    #[test]
    fn bad_files_and_the_exact_bake_are_explained() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("s.toml");
        std::fs::write(&path, "[gas]\nseed = 9\n").unwrap();
        assert_eq!(load(&path).unwrap().gas.seed, 9);
        std::fs::write(&path, "[gas]\nsize = 4\n").unwrap();
        let e = load(&path).unwrap_err();
        assert!(e.starts_with(&format!("{}: size:", path.display())), "{e}");
        std::fs::write(&path, "[emission]\nbake = \"exact\"\n").unwrap();
        let e = load(&path).unwrap_err();
        assert!(e.contains("bake: the viewer re-bakes live with the sweep"), "{e}");
    }
}

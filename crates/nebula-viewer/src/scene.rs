//! A scene: everything that decides the picture, saved and loaded as TOML.

use std::path::Path;

use nebula::{
    BakeMethod, Camera, EmissionParams, GasParams, Palette, Preset, Ramp, RenderParams, ToneMap, ToneParams,
    Vec3,
};
use serde::{Deserialize, Serialize};

/// The viewer's state that a file keeps. Field names match the command line's flags.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Scene {
    pub gas: Gas,
    pub emission: Light,
    pub camera: View,
    pub render: Quality,
    pub tone: Tone,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Gas {
    pub size: usize,
    pub seed: u64,
    pub frequency: f32,
    pub fade_radius: f32,
    pub density_scale: [f32; 4],
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Light {
    pub star: [f32; 3],
    pub palette: String,
    pub oxygen_ramp: [f32; 2],
    pub hydrogen_ramp: [f32; 2],
    pub sulfur_ramp: [f32; 2],
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct View {
    pub eye: [f32; 3],
    pub target: [f32; 3],
    pub up: [f32; 3],
    pub fov: f32,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Quality {
    pub step: f32,
    pub jitter: bool,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Tone {
    pub exposure: f32,
    pub tone_map: String,
    pub srgb: bool,
}

impl Default for Gas {
    fn default() -> Self {
        Gas::from(&GasParams::default())
    }
}

impl From<&GasParams> for Gas {
    fn from(p: &GasParams) -> Self {
        Gas {
            size: p.size,
            seed: p.seed,
            frequency: p.base_frequency,
            fade_radius: p.fade_radius,
            density_scale: p.density_scale,
        }
    }
}

impl Default for Light {
    fn default() -> Self {
        Light::from(&EmissionParams::default())
    }
}

impl From<&EmissionParams> for Light {
    fn from(p: &EmissionParams) -> Self {
        Light {
            star: p.star.to_array(),
            palette: p.palette.name().to_string(),
            oxygen_ramp: [p.oxygen.a, p.oxygen.b],
            hydrogen_ramp: [p.hydrogen.a, p.hydrogen.b],
            sulfur_ramp: [p.sulfur.a, p.sulfur.b],
        }
    }
}

impl Default for View {
    fn default() -> Self {
        View::from(&Camera::default())
    }
}

impl From<&Camera> for View {
    fn from(c: &Camera) -> Self {
        View { eye: c.eye.to_array(), target: c.target.to_array(), up: c.up.to_array(), fov: c.fov_y_degrees }
    }
}

impl Default for Quality {
    fn default() -> Self {
        let p = Preset::default().render_params();
        Quality { step: p.step, jitter: p.jitter }
    }
}

impl Default for Tone {
    fn default() -> Self {
        Tone::from(&Preset::default().tone_params())
    }
}

impl From<&ToneParams> for Tone {
    fn from(t: &ToneParams) -> Self {
        Tone { exposure: t.exposure, tone_map: t.tone_map.name().to_string(), srgb: t.srgb }
    }
}

impl Scene {
    /// The gas parameters, validated.
    pub fn gas_params(&self) -> nebula::Result<GasParams> {
        let g = &self.gas;
        let p = GasParams {
            size: g.size,
            seed: g.seed,
            base_frequency: g.frequency,
            fade_radius: g.fade_radius,
            density_scale: g.density_scale,
        };
        p.validate()?;
        Ok(p)
    }

    /// The emission parameters (always the sweep bake), validated.
    pub fn emission_params(&self) -> nebula::Result<EmissionParams> {
        let e = &self.emission;
        let palette = Palette::ALL
            .into_iter()
            .find(|p| p.name() == e.palette)
            .ok_or_else(|| nebula::Error::invalid("palette", "sho or hydrogen", &e.palette))?;
        let ramp = |r: [f32; 2]| Ramp { a: r[0], b: r[1] };
        let p = EmissionParams {
            star: Vec3::from_array(e.star),
            palette,
            oxygen: ramp(e.oxygen_ramp),
            hydrogen: ramp(e.hydrogen_ramp),
            sulfur: ramp(e.sulfur_ramp),
            method: BakeMethod::Sweep,
        };
        p.validate()?;
        Ok(p)
    }

    /// The camera, validated.
    pub fn camera(&self) -> nebula::Result<Camera> {
        let c = &self.camera;
        let camera = Camera {
            eye: Vec3::from_array(c.eye),
            target: Vec3::from_array(c.target),
            up: Vec3::from_array(c.up),
            fov_y_degrees: c.fov,
        };
        camera.validate()?;
        Ok(camera)
    }

    /// Ray-caster settings for an image of this size, validated.
    pub fn render_params(&self, width: u32, height: u32) -> nebula::Result<RenderParams> {
        let p = RenderParams { width, height, step: self.render.step, jitter: self.render.jitter };
        p.validate()?;
        Ok(p)
    }

    /// Tone settings, validated.
    pub fn tone_params(&self) -> nebula::Result<ToneParams> {
        let tone_map =
            ToneMap::ALL.into_iter().find(|t| t.name() == self.tone.tone_map).ok_or_else(|| {
                nebula::Error::invalid("tone-map", "clamp, exponential or reinhard", &self.tone.tone_map)
            })?;
        let p = ToneParams { exposure: self.tone.exposure, tone_map, srgb: self.tone.srgb };
        p.validate()?;
        Ok(p)
    }

    /// Checks every part.
    pub fn validate(&self) -> nebula::Result<()> {
        self.gas_params()?;
        self.emission_params()?;
        self.camera()?;
        self.render_params(16, 16)?;
        self.tone_params()?;
        Ok(())
    }

    /// Reads a scene file; every part must be valid.
    pub fn load(path: &Path) -> Result<Scene, String> {
        let text = std::fs::read_to_string(path).map_err(|e| format!("{}: {e}", path.display()))?;
        let scene: Scene =
            toml::from_str(&text).map_err(|e| format!("{}: not a scene: {}", path.display(), e.message()))?;
        scene.validate().map_err(|e| format!("{}: {e}", path.display()))?;
        Ok(scene)
    }

    /// Writes the scene atomically.
    pub fn save(&self, path: &Path) -> Result<(), String> {
        let text = toml::to_string_pretty(self).map_err(|e| e.to_string())?;
        nebula::io::AtomicFile::create(path)
            .and_then(|f| f.write_all_and_commit(text.as_bytes()))
            .map_err(|e| e.to_string())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_default_scene_is_the_library_default() {
        let scene = Scene::default();
        assert_eq!(scene.gas_params().unwrap(), GasParams::default());
        assert_eq!(scene.emission_params().unwrap(), EmissionParams::default());
        assert_eq!(scene.camera().unwrap(), Camera::default());
        assert_eq!(scene.tone_params().unwrap(), Preset::default().tone_params());
    }

    #[test]
    fn scenes_round_trip_through_files() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("scene.toml");
        let mut scene = Scene::default();
        scene.gas.seed = 77;
        scene.emission.star = [0.25, -0.5, 0.0];
        scene.camera.eye = [0.1, 0.2, 0.3];
        scene.tone.tone_map = "reinhard".into();
        scene.save(&path).unwrap();
        assert_eq!(Scene::load(&path).unwrap(), scene);
    }

    #[test]
    fn partial_files_take_defaults_and_bad_ones_are_explained() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("s.toml");
        std::fs::write(&path, "[gas]\nseed = 9\n").unwrap();
        let scene = Scene::load(&path).unwrap();
        assert_eq!(scene.gas.seed, 9);
        assert_eq!(scene.gas.size, GasParams::default().size);
        std::fs::write(&path, "[gas]\nsize = 4\n").unwrap();
        assert!(Scene::load(&path).unwrap_err().contains("size"));
        std::fs::write(&path, "[gas]\ncolour = 1\n").unwrap();
        assert!(Scene::load(&path).unwrap_err().contains("not a scene"));
        std::fs::write(&path, "[emission]\npalette = \"rainbow\"\n").unwrap();
        assert!(Scene::load(&path).unwrap_err().contains("palette"));
    }
}

//! The library as a product: a [`Nebula`] is a scene prepared once — its gas generated or read,
//! its stars placed, its light baked (or for render-time fronts only the depths), the fast
//! caster's copy made, on the CPU or on a [`Device`] — and then rendered from any camera: stills,
//! skybox faces, animation frames. The command line and the viewer render through it.
//!
//! The crate's documentation and `examples/quickstart.rs` show it whole.

mod animated;
pub mod device;
mod source;
mod stars;
pub mod still;

use glam::Vec3;

pub use animated::{Animated, Prepare};
pub use device::Device;
pub use source::{Lighting, STREAM_ABOVE, Source, Unstreamable, placed_stars, streams_unless};

use crate::error::{Error, Result};
use crate::grid::Emission;
use crate::params::colour::LineColours;
use crate::params::extinction::LINE_NM;
use crate::params::{
    Camera, EmissionParams, Framing, GasParams, Preset, RenderParams, Scene, Sky, Spikes, ToneParams,
};
use crate::render::Image;
use crate::render::fast::{self, Canvas, RenderVolume};
use crate::render::framing;
use crate::render::fronts::stored_depth_cap;
use crate::render::light::{CpuLight, Light};
use crate::render::sky::SkyGlow;
use crate::skybox::{self, Apron, FaceFrame};
use crate::sys::progress::{Progress, timed};
use stars::DrawnStars;

/// What a nebula is prepared for, beside its source.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Options {
    /// Render-time fronts (`RenderParams::fronts` above 0): only the depths are baked, and the
    /// caster applies the bands at every sample.
    pub fronts: bool,
    /// The camera will be framed on the light ([`Nebula::frame`]): the light is kept for it, and
    /// the volumes are not streamed.
    pub framed: bool,
    /// Stars drawn into the pictures: the background field of this seed and the ionizing stars.
    pub star_seed: Option<u64>,
    /// How [`Nebula::frame`] crops, where the camera is framed.
    pub framing: Framing,
    /// What lies behind the gas (`render::sky`).
    pub sky: Sky,
    /// The diffraction spikes on bright stars.
    pub spikes: Spikes,
}

impl Options {
    /// What a preset prepares for, with the gas of `seed`.
    pub fn of_preset(preset: Preset, seed: u64) -> Options {
        Options {
            fronts: preset.render_params().fronts > 0.0,
            framed: preset.framing(),
            star_seed: preset.stars().then_some(seed),
            framing: Framing::Fill,
            sky: preset.sky(),
            spikes: Spikes::None,
        }
    }

    /// What a scene (a scene file's) prepares for: its fronts, its own camera (not framed), and
    /// the stars drawn, as `nebula render --scene` draws them.
    pub fn of_scene(scene: &Scene) -> Options {
        Options {
            fronts: scene.render.fronts > 0.0,
            framed: false,
            star_seed: Some(scene.gas.seed),
            framing: Framing::Fill,
            sky: scene.sky,
            spikes: scene.spikes,
        }
    }
}

impl Source {
    /// The gas `gas` lit as `preset` lights it.
    pub fn of_preset(preset: Preset, gas: GasParams) -> Source {
        Source::generate(gas, Lighting::of_preset(preset))
    }

    /// A scene's gas, lit by its stars.
    pub fn of_scene(scene: &Scene) -> Source {
        let lighting = Lighting { emission: scene.emission.clone(), auto_stars: 0, low_memory: false };
        Source::generate(scene.gas.clone(), lighting)
    }
}

/// The widest preview [`Nebula::metered`] meters on.
pub const METER_WIDTH: u32 = 128;

/// A nebula ready to render from any camera.
pub struct Nebula {
    caster: Caster,
    colours: Option<LineColours>,
    stars: Option<DrawnStars>,
    /// The bake's parameters with the stars as placed (none for a read emission volume).
    emission: Option<EmissionParams>,
    /// Whether it was prepared to be framed ([`Options::framed`]), and how.
    framed: bool,
    framing: Framing,
    /// The sky behind the gas, where there is one.
    sky: Option<SkyGlow>,
}

impl std::fmt::Debug for Nebula {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let on = match &self.caster {
            Caster::Cpu { .. } => "cpu",
            Caster::Device { .. } => "device",
        };
        f.debug_struct("Nebula").field("on", &on).field("emission", &self.emission).finish_non_exhaustive()
    }
}

// One per nebula: the variants' sizes do not matter.
#[allow(clippy::large_enum_variant)]
/// What casts the rays, and the light kept beside it for framing and for dimming the ionizing
/// stars (what the caster holds is quantised; these read the light as baked).
enum Caster {
    Cpu {
        volume: RenderVolume,
        /// None where the volumes were streamed: the stars are then dimmed through `volume`.
        light: Option<CpuLight>,
    },
    Device {
        caster: Box<dyn DeviceCaster>,
        /// The light read back (at the device's precision), where framing or the ionizing stars
        /// need it.
        read_back: Option<Emission>,
    },
}

/// A device holding a nebula's light, its type forgotten once prepared.
trait DeviceCaster: Send + Sync {
    fn cast(&self, camera: &Camera, params: &RenderParams) -> Result<Image>;
}

/// The light on device `D`: the emission, and for render-time fronts the density and depths.
struct OnDevice<D: Device> {
    device: D,
    emission: D::Volume,
    fronts: Option<(D::Volume, D::Volume, crate::bake::Bands)>,
}

impl<D: Device> DeviceCaster for OnDevice<D> {
    fn cast(&self, camera: &Camera, params: &RenderParams) -> Result<Image> {
        let light = match &self.fronts {
            Some((density, depths, bands)) => Light::Fronts { density, depths, bands: *bands },
            None => Light::Baked(&self.emission),
        };
        self.device.render(light, camera, params)
    }
}

impl Nebula {
    /// A scene prepared on the CPU as `nebula render --scene` prepares it: render it with
    /// `nebula.render(&scene.camera, &scene.render, progress)`, encode it with `scene.tone`.
    pub fn of_scene(scene: &Scene, progress: &dyn Progress) -> Result<Nebula> {
        Nebula::prepare(Source::of_scene(scene), Options::of_scene(scene), progress)
    }

    /// Prepares `source` on the CPU: baked (with fronts, only the depths) and copied for the fast
    /// caster, or generated, baked and copied slice by slice where the volumes stream
    /// ([`Source::streams`]).
    pub fn prepare(source: Source, options: Options, progress: &dyn Progress) -> Result<Nebula> {
        let fronts = options.fronts && !source.is_physical();
        let colours = source.line_colours();
        if source.streams(fronts, options.framed, false)? {
            let streamed = source.streamed_bake(progress)?;
            let params = streamed.params().clone();
            let volume = timed(progress, "prepare", || RenderVolume::from_streamed(streamed, progress))?;
            let stars =
                options.star_seed.map(|seed| DrawnStars::new(seed, positions(&params), options.spikes));
            let caster = Caster::Cpu { volume, light: None };
            let sky = sky_glow(&options, Some(&params));
            let framing = options.framing;
            return Ok(Nebula {
                caster,
                colours,
                stars,
                emission: Some(params),
                framed: false,
                framing,
                sky,
            });
        }
        let (light, emission) = source.light(progress, fronts)?;
        let volume = timed(progress, "prepare", || match &light {
            Light::Baked(emission) => RenderVolume::new(emission),
            Light::Fronts { density, depths, bands } => RenderVolume::with_fronts(density, depths, *bands),
        })?;
        let stars = options.star_seed.map(|seed| {
            DrawnStars::new(seed, emission.as_ref().map_or(Vec::new(), positions), options.spikes)
        });
        let caster = Caster::Cpu { volume, light: Some(light) };
        let sky = sky_glow(&options, emission.as_ref());
        Ok(Nebula { caster, colours, stars, emission, framed: options.framed, framing: options.framing, sky })
    }

    /// Prepares `source` on `device`: gas generated there (or read on the CPU and uploaded),
    /// the stars placed on the CPU from a copy read back, the light baked there. The light is read
    /// back where framing or the ionizing stars need it.
    pub fn prepare_on<D: Device>(
        device: D,
        source: Source,
        options: Options,
        progress: &dyn Progress,
    ) -> Result<Nebula> {
        let fronts = options.fronts && !source.is_physical();
        // A device holds the volumes whole: `--low-memory` is refused, naming why.
        source.streams(fronts, options.framed, true)?;
        progress.note("gpu", device.describe());
        let colours = source.line_colours();
        // The density and the bake's parameters, or a read emission volume.
        let (density, params) = match source {
            Source::Generate { gas, lighting } => {
                let density = timed(progress, "generate", || device.generate(&gas))?;
                // The star is placed from the gas on the CPU: read it back.
                let params = if lighting.auto_stars > 0 {
                    let cpu = timed(progress, "download", || device.download(&density))?;
                    lighting.place(&crate::grid::Density(cpu), progress)
                } else {
                    lighting.emission
                };
                (density, Some(params))
            }
            source @ Source::Emission { .. } => {
                let (light, _) = source.light(progress, false)?;
                let Light::Baked(emission) = light else { unreachable!("an emission file is baked light") };
                (timed(progress, "upload", || device.upload(&emission.0))?, None)
            }
            source => {
                let (density, params) = source.density(progress)?.expect("a density source");
                (timed(progress, "upload", || device.upload(&density.0))?, Some(params))
            }
        };
        let (emission, fronts) = match &params {
            None => (density, None),
            Some(params) if params.sculpt > 0.0 && params.model != crate::params::Model::Physical => {
                // The gas shaped on the CPU (`bake::sculpt::shape`), its depths taken there too:
                // globules are chosen by thresholds on the depths and their rims cross the bands
                // within a voxel, where the device's rounding and the CPU's would part the two
                // paths' pictures. The gas's light and depths are sent back.
                let mut gas =
                    crate::grid::Density(timed(progress, "download", || device.download(&density))?);
                drop(density);
                let bands = crate::bake::Bands::of(params);
                let cap = stored_depth_cap(&bands);
                let x = crate::bake::sculpt::shape(
                    &mut gas,
                    params,
                    |gas| crate::bake::depths(gas, params, progress),
                    cap,
                    progress,
                )?;
                let light = timed(progress, "bake", || crate::bake::emission_at_depths(&gas, &x, params))?;
                let emission = timed(progress, "upload", || device.upload(&light.0))?;
                drop(light);
                let sculpted = if fronts {
                    // The depths capped as the device keeps those it bakes.
                    let voxels = x.iter().map(|&d| [d.min(cap), 0.0, 0.0, 0.0]).collect();
                    let kept = crate::grid::Volume::from_voxels(gas.0.size(), voxels)?;
                    let depths = timed(progress, "upload", || device.upload(&kept))?;
                    Some((timed(progress, "upload", || device.upload(&gas.0))?, depths, bands))
                } else {
                    None
                };
                (emission, sculpted)
            }
            Some(params) if fronts => {
                let (emission, depths) =
                    timed(progress, "bake", || device.bake_keeping_depths(&density, params))?;
                (emission, Some((density, depths, crate::bake::Bands::of(params))))
            }
            Some(params) => (timed(progress, "bake", || device.bake(&density, params))?, None),
        };
        let ionizing = params.as_ref().map_or(Vec::new(), positions);
        // (The background field alone needs nothing read back; the ionizing stars need the gas.)
        let read_back = if options.framed || (options.star_seed.is_some() && !ionizing.is_empty()) {
            Some(Emission(timed(progress, "download", || device.download(&emission))?))
        } else {
            None
        };
        timed(progress, "prepare", || ());
        let stars = options.star_seed.map(|seed| DrawnStars::new(seed, ionizing, options.spikes));
        let caster = Caster::Device { caster: Box::new(OnDevice { device, emission, fronts }), read_back };
        let sky = sky_glow(&options, params.as_ref());
        Ok(Nebula {
            caster,
            colours,
            stars,
            emission: params,
            framed: options.framed,
            framing: options.framing,
            sky,
        })
    }

    /// The bake's parameters with the stars as placed (none for a read emission volume): what a
    /// saved scene holds.
    pub fn emission(&self) -> Option<&EmissionParams> {
        self.emission.as_ref()
    }

    /// The fast caster's copy of the light, where the nebula is on the CPU.
    pub fn render_volume(&self) -> Option<&RenderVolume> {
        match &self.caster {
            Caster::Cpu { volume, .. } => Some(volume),
            Caster::Device { .. } => None,
        }
    }

    /// `camera` moved to frame the light (`render::framing`), in an image of width/height
    /// `aspect`: on a device, from the light read back at the device's precision. A nebula
    /// prepared without [`Options::framed`] keeps the camera.
    pub fn frame(&self, camera: &Camera, aspect: f32, progress: &dyn Progress) -> Camera {
        let light = match &self.caster {
            _ if !self.framed => return camera.clone(),
            Caster::Cpu { light: Some(light), .. } => light.as_ref(),
            Caster::Device { read_back: Some(emission), .. } => Light::Baked(emission),
            // Framed nebulae keep their light (`Source::streams` does not stream them).
            _ => return camera.clone(),
        };
        let framed = timed(progress, "frame", || framing::frame(light, camera, aspect, self.framing));
        let (e, t) = (framed.eye, framed.target);
        progress
            .note("camera", format!("eye {},{},{} target {},{},{} (framed)", e.x, e.y, e.z, t.x, t.y, t.z));
        framed
    }

    /// `params` with the wavelengths this nebula's channels hold, for the dust to redden them:
    /// its palette's; for a read emission volume, whose palette is unknown, the Hubble layout's.
    fn with_channels(&self, params: &RenderParams) -> RenderParams {
        let channel_nm = self.emission.as_ref().map_or(LINE_NM, EmissionParams::channel_nm);
        RenderParams { channel_nm, ..params.clone() }
    }

    /// Casts the rays of `camera`: the linear image before colour and stars.
    pub fn cast(&self, camera: &Camera, params: &RenderParams, progress: &dyn Progress) -> Result<Image> {
        let params = &self.with_channels(params);
        match &self.caster {
            Caster::Cpu { volume, .. } => {
                let mut canvas = Canvas::default();
                fast::cast(volume, camera, params, &mut canvas, progress)?;
                Ok(canvas.image)
            }
            Caster::Device { caster, .. } => caster.cast(camera, params),
        }
    }

    /// [`Nebula::cast`] into `canvas`, whose buffers are kept from frame to frame (the viewer's
    /// frames); [`Nebula::finish_with`] makes its image final. On the CPU only.
    pub fn cast_into(
        &self,
        camera: &Camera,
        params: &RenderParams,
        canvas: &mut Canvas,
        progress: &dyn Progress,
    ) -> Result<()> {
        let Caster::Cpu { volume, .. } = &self.caster else {
            return Err(Error::refused("a canvas is cast into on the CPU; this nebula is on a device"));
        };
        fast::cast(volume, camera, &self.with_channels(params), canvas, progress)?;
        Ok(())
    }

    /// Drops the light kept beside the caster's copy, for a front end that holds many frames'
    /// worth of nebulae (the viewer): the ionizing stars are then dimmed through the copy, as
    /// for streamed volumes, and the camera is no longer framed.
    pub fn release_light(&mut self) {
        if let Caster::Cpu { light, .. } = &mut self.caster {
            *light = None;
            self.framed = false;
        }
    }

    /// Makes a cast image final: true colour where the palette asks, then the stars, each
    /// ionizing star dimmed by the gas between it and the eye.
    pub fn finish(
        &self,
        image: &mut Image,
        camera: &Camera,
        step: f32,
        progress: &dyn Progress,
    ) -> Result<()> {
        let lines = self.stars.as_ref().map(|s| s.spikes.as_slice());
        self.finish_drawing(image, camera, step, lines, progress)
    }

    /// [`Nebula::finish`], drawing the stars (where the nebula has them) only where `stars` asks,
    /// with its diffraction spikes (the viewer's choice, not the prepared one).
    pub fn finish_with(
        &self,
        image: &mut Image,
        camera: &Camera,
        step: f32,
        stars: Option<Spikes>,
        progress: &dyn Progress,
    ) -> Result<()> {
        let lines = stars.map(crate::render::stars::spike_lines);
        self.finish_drawing(image, camera, step, lines.as_deref(), progress)
    }

    /// [`Nebula::finish`] with the stars drawn with spikes `lines`, or not drawn (`None`).
    fn finish_drawing(
        &self,
        image: &mut Image,
        camera: &Camera,
        step: f32,
        lines: Option<&[[f32; 3]]>,
        progress: &dyn Progress,
    ) -> Result<()> {
        if let Some(colours) = &self.colours {
            timed(progress, "colour", || crate::tonemap::true_colour(image, colours));
        }
        if let Some(sky) = &self.sky {
            timed(progress, "sky", || sky.draw(image, camera))?;
        }
        let (Some(stars), Some(lines)) = (self.stars.as_ref(), lines) else { return Ok(()) };
        timed(progress, "stars", || match &self.caster {
            Caster::Cpu { light: Some(light), .. } => {
                stars.draw(image, camera, step, Some(&|p| light.as_ref().opacity_at(p)), lines)
            }
            Caster::Cpu { volume, light: None } => {
                stars.draw(image, camera, step, Some(&|p| volume.opacity_at(p)), lines)
            }
            Caster::Device { read_back: Some(emission), .. } => {
                stars.draw(image, camera, step, Some(&|p| emission.0.sample(p).w), lines)
            }
            Caster::Device { read_back: None, .. } => stars.draw(image, camera, step, None, lines),
        })
    }

    /// The tone to encode the pictures of `camera` with: `tone` itself, or where it meters
    /// ([`ToneParams::meter`]), `tone` with the gain metered on the picture's highlights
    /// (`tonemap::metering_gain`). Metered on a preview of at most [`METER_WIDTH`] pixels across,
    /// cast at `params` with the sky but not the stars, so that a picture, a sequence and any
    /// shard of it, or a skybox, metered from the same camera, take the same gain whatever
    /// their size.
    pub fn metered(
        &self,
        camera: &Camera,
        params: &RenderParams,
        tone: &ToneParams,
        progress: &dyn Progress,
    ) -> Result<ToneParams> {
        if !tone.meter {
            return Ok(tone.clone());
        }
        Ok(tone.with_gain(self.metering_gain(camera, params, progress)?))
    }

    /// The gain [`Nebula::metered`] gives the pictures of `camera` at `params`.
    pub fn metering_gain(
        &self,
        camera: &Camera,
        params: &RenderParams,
        progress: &dyn Progress,
    ) -> Result<f32> {
        let width = params.width.clamp(1, METER_WIDTH);
        let height = ((f64::from(params.height) * f64::from(width) / f64::from(params.width.max(1))).round()
            as u32)
            .max(1);
        let preview = RenderParams { width, height, ..params.clone() };
        let gain = timed(progress, "meter", || {
            let mut image = self.cast(camera, &preview, &crate::Silent)?;
            self.finish_with(&mut image, camera, preview.step, None, &crate::Silent)?;
            Ok::<_, crate::Error>(crate::tonemap::metering_gain(&image))
        })?;
        progress.note("metered", format!("{gain:.3}"));
        Ok(gain)
    }

    /// [`Nebula::cast`] and [`Nebula::finish`]: a still in linear light, ready to encode
    /// ([`still::Still`]).
    pub fn render(&self, camera: &Camera, params: &RenderParams, progress: &dyn Progress) -> Result<Image> {
        let mut image = self.cast(camera, params, progress)?;
        self.finish(&mut image, camera, params.step, progress)?;
        Ok(image)
    }

    /// One face of the sky seen from `eye` (`skybox`), `size` pixels a side with `apron` more
    /// around it, mirrored where the engine's face is: `params`' size is the face's with its
    /// apron.
    pub fn render_face(
        &self,
        face: &FaceFrame,
        eye: Vec3,
        (size, apron): (u32, Apron),
        params: &RenderParams,
        progress: &dyn Progress,
    ) -> Result<Image> {
        let (camera, mirrored) = face.camera(eye, size, apron);
        let mut image = self.render(&camera, params, progress)?;
        if mirrored {
            skybox::mirror(&mut image);
        }
        Ok(image)
    }
}

/// The sky of `options`, its diffuse gas coloured as the palette shows hydrogen with a third as
/// much [S II]: the Galaxy's warm ionized gas has [S II]/Hα of 0.2 to 0.6, more than H II
/// regions (Haffner, Reynolds & Tufte 1999, ApJ 523, 223). A read emission volume, whose palette
/// is unknown, gets the Hubble palette's.
fn sky_glow(options: &Options, emission: Option<&EmissionParams>) -> Option<SkyGlow> {
    if options.sky == Sky::Black {
        return None;
    }
    // The baked channels' weights: hydrogen, oxygen and sulfur.
    let weights = [1.0, 0.0, 0.3];
    let colour = match emission {
        Some(params) => match params.line_colours() {
            // Those palettes bake sulfur, hydrogen and oxygen in r, g and b.
            Some(colours) => Vec3::from(colours.apply([weights[2], weights[0], weights[1]])),
            None => params.element_colours().iter().zip(weights).map(|(c, w)| *c * w).sum(),
        },
        None => Vec3::from(LineColours::hubble().apply([weights[2], weights[0], weights[1]])),
    };
    let colour = colour / colour.max_element().max(1e-6);
    Some(SkyGlow::new(options.star_seed.unwrap_or(0), colour.to_array()))
}

fn positions(params: &EmissionParams) -> Vec<Vec3> {
    params.stars.iter().map(|s| s.position).collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::Silent;

    fn small(preset: Preset, size: usize) -> (Source, Options, RenderParams) {
        let gas = GasParams { size, ..preset.gas() };
        let options = Options::of_preset(preset, gas.seed);
        let render = RenderParams { width: 48, height: 36, ..preset.render_params() };
        (Source::of_preset(preset, gas), options, render)
    }

    #[test]
    fn metering_takes_the_pictures_highlight_whatever_their_size() {
        let (source, options, render) = small(Preset::Default, 24);
        let nebula = Nebula::prepare(source, options, &Silent).unwrap();
        let camera = nebula.frame(&Camera::default(), 4.0 / 3.0, &Silent);
        let tone = Preset::Default.tone_params();
        assert!(tone.meter, "the default preset meters");
        // A still, a 4K frame and a sequence's frame of one camera take one gain.
        let at = |width: u32, height: u32| RenderParams { width, height, ..render.clone() };
        let gain = nebula.metering_gain(&camera, &at(640, 480), &Silent).unwrap();
        assert_eq!(nebula.metering_gain(&camera, &at(4096, 3072), &Silent).unwrap(), gain);
        // The preview's own highlight, cast and finished without stars, scaled to the target.
        let mut preview = nebula.cast(&camera, &at(METER_WIDTH, 96), &Silent).unwrap();
        nebula.finish_with(&mut preview, &camera, render.step, None, &Silent).unwrap();
        let highlight = crate::tonemap::highlight(&preview).unwrap();
        assert_eq!(gain, (crate::tonemap::METERED_HIGHLIGHT / highlight).clamp(1.0 / 16.0, 16.0));
        let metered = nebula.metered(&camera, &at(640, 480), &tone, &Silent).unwrap();
        assert_eq!((metered.exposure, metered.meter), (tone.exposure * gain, false));
        // Off, the tone is left as it is.
        let fixed = ToneParams { meter: false, ..tone };
        assert_eq!(nebula.metered(&camera, &render, &fixed, &Silent).unwrap(), fixed);
    }

    #[test]
    fn a_nebula_renders_what_its_stages_make_by_hand() {
        let (source, options, render) = small(Preset::Default, 24);
        let nebula = Nebula::prepare(source, options, &Silent).unwrap();
        // By hand: the gas, the star placed from it, the depths, the caster's copy, the stars.
        let gas = GasParams { size: 24, ..Preset::Default.gas() };
        let density = crate::generate(&gas, &Silent).unwrap();
        let mut params = Lighting::of_preset(Preset::Default).emission;
        params.stars = placed_stars(&density, 1);
        assert_eq!(nebula.emission(), Some(&params));
        let mut density = density;
        let depths = crate::bake::sculpt::shape(
            &mut density,
            &params,
            |gas| crate::bake::depths(gas, &params, &Silent),
            stored_depth_cap(&crate::bake::Bands::of(&params)),
            &Silent,
        )
        .unwrap();
        let volume = RenderVolume::with_fronts(&density, &depths, crate::bake::Bands::of(&params)).unwrap();
        let light =
            Light::Fronts { density: &density, depths: &depths[..], bands: crate::bake::Bands::of(&params) };
        let camera = framing::frame(light, &Camera::default(), 48.0 / 36.0, Framing::Fill);
        assert_eq!(nebula.frame(&Camera::default(), 48.0 / 36.0, &Silent), camera);
        // The cast, in the Hubble palette's colours, over the sky.
        let coloured_over_sky = || {
            let mut image =
                fast::cast(&volume, &camera, &render, &mut Canvas::default(), &Silent).unwrap().clone();
            crate::tonemap::true_colour(&mut image, &params.line_colours().unwrap());
            sky_glow(&options, Some(&params)).unwrap().draw(&mut image, &camera).unwrap();
            image
        };
        let mut by_hand = coloured_over_sky();
        let stars = DrawnStars::new(gas.seed, positions(&params), Spikes::None);
        stars
            .draw(&mut by_hand, &camera, render.step, Some(&|p| light.opacity_at(p)), &stars.spikes)
            .unwrap();
        assert_eq!(nebula.render(&camera, &render, &Silent).unwrap(), by_hand);
        // Without stars asked for, none are drawn.
        let mut canvas = Canvas::default();
        nebula.cast_into(&camera, &render, &mut canvas, &Silent).unwrap();
        nebula.finish_with(&mut canvas.image, &camera, render.step, None, &Silent).unwrap();
        assert_eq!(canvas.image, coloured_over_sky());
        // The spikes asked for (the viewer's) are drawn, not the prepared ones.
        let mut spiked = coloured_over_sky();
        let jwst = DrawnStars::new(gas.seed, positions(&params), Spikes::Jwst);
        jwst.draw(&mut spiked, &camera, render.step, Some(&|p| light.opacity_at(p)), &jwst.spikes).unwrap();
        assert_ne!(spiked, by_hand);
        let mut spiked_by_nebula = Canvas::default();
        nebula.cast_into(&camera, &render, &mut spiked_by_nebula, &Silent).unwrap();
        nebula
            .finish_with(&mut spiked_by_nebula.image, &camera, render.step, Some(Spikes::Jwst), &Silent)
            .unwrap();
        assert_eq!(spiked_by_nebula.image, spiked);
        // With its light released, the ionizing stars are dimmed through the caster's copy.
        let mut released = Nebula::prepare(small(Preset::Default, 24).0, options, &Silent).unwrap();
        released.release_light();
        assert_eq!(released.frame(&Camera::default(), 1.0, &Silent), Camera::default());
        let mut through_copy = coloured_over_sky();
        stars
            .draw(&mut through_copy, &camera, render.step, Some(&|p| volume.opacity_at(p)), &stars.spikes)
            .unwrap();
        assert_eq!(released.render(&camera, &render, &Silent).unwrap(), through_copy);
    }

    #[test]
    fn streamed_volumes_render_the_same_bits_as_volumes_held_whole() {
        let (source, _, render) = small(Preset::Thesis, 20);
        let whole = Nebula::prepare(source, Options::default(), &Silent).unwrap();
        let (source, _, _) = small(Preset::Thesis, 20);
        let streamed =
            Nebula::prepare(source.low_memory(true).unwrap(), Options::default(), &Silent).unwrap();
        assert!(matches!(streamed.caster, Caster::Cpu { light: None, .. }), "streamed");
        let camera = Camera::default();
        assert_eq!(
            whole.render(&camera, &render, &Silent).unwrap(),
            streamed.render(&camera, &render, &Silent).unwrap()
        );
        // A streamed nebula keeps no light to frame from: the camera stays.
        assert_eq!(streamed.frame(&camera, 1.0, &Silent), camera);
    }

    #[test]
    fn an_animation_bakes_again_only_when_its_stars_move() {
        let (source, options, render) = small(Preset::Thesis, 16);
        let mut prepared = 0;
        let mut prepare = |source, options| {
            prepared += 1;
            Nebula::prepare(source, options, &Silent)
        };
        let mut animated = Animated::new(source, options, true, &mut prepare, &Silent).unwrap();
        let at = |x: f32| crate::params::animation::Moment {
            eye: Camera::default().eye,
            target: Vec3::ZERO,
            up: Vec3::Y,
            fov: 40.0,
            exposure: 1.0,
            stars: Some(vec![Vec3::new(x, 0.0, 0.0)]),
        };
        let first =
            animated.at(&at(0.0), &mut prepare).unwrap().render(&at(0.0).camera(), &render, &Silent).unwrap();
        animated.at(&at(0.0), &mut prepare).unwrap();
        let moved =
            animated.at(&at(0.3), &mut prepare).unwrap().render(&at(0.0).camera(), &render, &Silent).unwrap();
        assert_eq!(prepared, 2, "baked for the first frame and when the star moved");
        assert_ne!(first, moved);
        // The star where the frame has it: as a nebula prepared with it there.
        let (source, options, _) = small(Preset::Thesis, 16);
        let Source::Generate { gas, mut lighting } = source else { unreachable!() };
        lighting.emission.stars[0].position = Vec3::new(0.3, 0.0, 0.0);
        let there = Nebula::prepare(Source::generate(gas, lighting), options, &Silent).unwrap();
        assert_eq!(there.render(&at(0.0).camera(), &render, &Silent).unwrap(), moved);
    }
}

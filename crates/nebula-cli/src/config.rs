//! From parsed flags to the library's parameters, validated. Every check lives in the library's
//! `validate` methods; this module only translates.

use nebula::params::{Framing, Sky, Spikes};
use nebula::{
    Camera, EmissionParams, GasParams, Model, PhysicalParams, Preset, Ramp, RenderParams, Star,
    StarPlacement, ToneParams, Vec3,
};

use std::path::Path;

use nebula::params::Scene;
use nebula::params::animation::Animation;
use nebula::pipeline::{Lighting, Source};

use crate::args::{BakeArgs, GasArgs, LookArgs, Numbers, PhysicalArgs, StarArg, ViewArgs};

fn vec3(n: [f32; 3]) -> Vec3 {
    Vec3::from_array(n)
}

/// Gas parameters from the flags, validated: the preset's shape, with any override applied.
pub fn gas(args: &GasArgs, preset: Preset) -> nebula::Result<GasParams> {
    let shape = preset.gas();
    let params = GasParams {
        size: args.size,
        seed: args.seed,
        base_frequency: args.frequency,
        fade_radius: args.fade_radius,
        density_scale: args.density_scale.0,
        gain: args.gain.unwrap_or(shape.gain),
        contrast: args.contrast.unwrap_or(shape.contrast),
        coupling: args.coupling.unwrap_or(shape.coupling),
        ridges: args.ridges.unwrap_or(shape.ridges),
        warp: args.warp.unwrap_or(shape.warp),
    };
    params.validate()?;
    Ok(params)
}

/// Emission parameters from the flags, validated, and how many stars are still to be placed from
/// the gas (0 for none; they are left out of `stars` until they are, which may then be empty).
pub fn emission(args: &BakeArgs, preset: Preset) -> nebula::Result<(EmissionParams, usize)> {
    let bands = preset.ramps();
    let ramp = |n: Option<Numbers<2>>, preset: Ramp| n.map_or(preset, |n| Ramp { a: n.0[0], b: n.0[1] });
    let given = if args.star.is_empty() {
        vec![match preset.star() {
            StarPlacement::Auto => StarArg::Auto(1),
            StarPlacement::At(position) => StarArg::At(Star::at(position)),
        }]
    } else {
        args.star.clone()
    };
    let (stars, auto) = stars(&given)?;
    check_physical_flags(&args.physical, args.physical.model)?;
    let params = EmissionParams {
        stars,
        palette: args.palette.unwrap_or(preset.palette()),
        oxygen: ramp(args.oxygen_ramp, bands.oxygen),
        hydrogen: ramp(args.hydrogen_ramp, bands.hydrogen),
        sulfur: ramp(args.sulfur_ramp, bands.sulfur),
        sharpness: args.sharpness.unwrap_or(preset.sharpness()),
        sculpt: args.sculpt.unwrap_or(preset.sculpt()),
        globules: args.globules.unwrap_or(preset.globules()),
        method: args.bake,
        colours: args.colors,
        model: args.physical.model,
        physical: physical(&args.physical, PhysicalParams::default()),
    };
    check_with_placeholders(&params, auto)?;
    Ok((params, auto))
}

/// Refuses the physical model's flags where the model is the thesis's, which would ignore them.
fn check_physical_flags(args: &PhysicalArgs, model: Model) -> nebula::Result<()> {
    if model == Model::Physical {
        return Ok(());
    }
    let given = [
        ("cube-size-pc", args.cube_size_pc.map(|v| v.to_string())),
        ("hydrogen-density", args.hydrogen_density.map(|v| v.to_string())),
        ("ionizing-photons", args.ionizing_photons.as_ref().map(|r| format!("{:?}", r.0))),
        ("temperature", args.temperature.map(|v| v.to_string())),
        ("age", args.age.map(|v| v.to_string())),
    ];
    match given.into_iter().find_map(|(name, value)| value.map(|v| (name, v))) {
        Some((name, value)) => Err(nebula::Error::invalid(
            name,
            "--model physical beside it (the thesis model has no physical inputs)",
            value,
        )),
        None => Ok(()),
    }
}

/// The physical model's inputs: `base` with the flags given put over it.
fn physical(args: &PhysicalArgs, base: PhysicalParams) -> PhysicalParams {
    PhysicalParams {
        cube_size_pc: args.cube_size_pc.unwrap_or(base.cube_size_pc),
        hydrogen_density: args.hydrogen_density.unwrap_or(base.hydrogen_density),
        ionizing_photons: args.ionizing_photons.as_ref().map_or(base.ionizing_photons, |r| r.0.clone()),
        temperature: args.temperature.unwrap_or(base.temperature),
        age: args.age.or(base.age),
    }
}

/// The stars given, and how many `auto` asks to place (it may appear once).
fn stars(given: &[StarArg]) -> nebula::Result<(Vec<Star>, usize)> {
    let autos: Vec<usize> =
        given.iter().filter_map(|s| if let StarArg::Auto(n) = s { Some(*n) } else { None }).collect();
    if autos.len() > 1 {
        return Err(nebula::Error::invalid(
            "star",
            "auto at most once",
            format!("auto {} times", autos.len()),
        ));
    }
    let stars = given.iter().filter_map(|s| if let StarArg::At(s) = s { Some(*s) } else { None }).collect();
    Ok((stars, autos.first().copied().unwrap_or(0)))
}

/// Checks the bake with the stars still to be placed standing in at the centre: the count is final.
fn check_with_placeholders(params: &EmissionParams, auto: usize) -> nebula::Result<()> {
    let mut checked = params.clone();
    checked.stars.splice(0..0, std::iter::repeat_n(Star::at(Vec3::ZERO), auto));
    checked.validate()
}

/// A scene file's parameters with the flags typed beside it (`given`, by name) put over them, and
/// how many stars `--star auto` leaves to place. Validated.
/// The flags a scene stands for, grouped as every subcommand that reads scenes has them.
pub struct SceneFlags<'a> {
    pub gas: &'a GasArgs,
    pub bake: &'a BakeArgs,
    pub look: &'a LookArgs,
    /// The camera's and image's flags, for the subcommands that have them all.
    pub view: Option<&'a ViewArgs>,
    /// The flags typed on the command line, by name.
    pub given: &'a [String],
}

impl<'a> SceneFlags<'a> {
    /// The flags of a subcommand with the camera's and image's flags (`render`, `view`,
    /// `animate`).
    pub fn with_view(gas: &'a GasArgs, bake: &'a BakeArgs, view: &'a ViewArgs, given: &'a [String]) -> Self {
        SceneFlags { gas, bake, look: &view.look, view: Some(view), given }
    }
}

pub fn scene_with_flags(mut s: Scene, flags: SceneFlags) -> nebula::Result<(Scene, usize)> {
    let typed = |name: &str| flags.given.iter().any(|g| g == name);
    let (g, b, look) = (flags.gas, flags.bake, flags.look);
    if typed("size") {
        s.gas.size = g.size;
    }
    if typed("seed") {
        s.gas.seed = g.seed;
    }
    if typed("frequency") {
        s.gas.base_frequency = g.frequency;
    }
    if typed("fade_radius") {
        s.gas.fade_radius = g.fade_radius;
    }
    if typed("density_scale") {
        s.gas.density_scale = g.density_scale.0;
    }
    let set = |field: &mut f32, flag: Option<f32>| *field = flag.unwrap_or(*field);
    set(&mut s.gas.gain, g.gain);
    set(&mut s.gas.contrast, g.contrast);
    set(&mut s.gas.coupling, g.coupling);
    set(&mut s.gas.ridges, g.ridges);
    set(&mut s.gas.warp, g.warp);
    let mut auto = 0;
    if !b.star.is_empty() {
        (s.emission.stars, auto) = stars(&b.star)?;
    }
    if let Some(palette) = b.palette {
        s.emission.palette = palette;
    }
    if b.colors.is_some() {
        s.emission.colours = b.colors;
    }
    let ramp = |field: &mut Ramp, flag: Option<Numbers<2>>| {
        if let Some(n) = flag {
            *field = Ramp { a: n.0[0], b: n.0[1] };
        }
    };
    ramp(&mut s.emission.oxygen, b.oxygen_ramp);
    ramp(&mut s.emission.hydrogen, b.hydrogen_ramp);
    ramp(&mut s.emission.sulfur, b.sulfur_ramp);
    set(&mut s.emission.sharpness, b.sharpness);
    set(&mut s.emission.sculpt, b.sculpt);
    if let Some(count) = b.globules {
        s.emission.globules = count;
    }
    if typed("bake") {
        s.emission.method = b.bake;
    }
    if typed("model") {
        s.emission.model = b.physical.model;
    }
    check_physical_flags(&b.physical, s.emission.model)?;
    s.emission.physical = physical(&b.physical, s.emission.physical);
    if let Some(v) = flags.view {
        if let Some(eye) = v.eye {
            s.camera.eye = vec3(eye.0);
        }
        if let Some(target) = v.target {
            s.camera.target = vec3(target.0);
        }
        if typed("up") {
            s.camera.up = vec3(v.up.0);
        }
        if typed("fov") {
            s.camera.fov_y_degrees = v.fov;
        }
        if typed("width") {
            s.render.width = v.width;
        }
        if typed("height") {
            s.render.height = v.height;
        }
    }
    set(&mut s.render.step, look.step);
    s.render.jitter = look.jitter.unwrap_or(s.render.jitter);
    s.render.caster = look.caster.unwrap_or(s.render.caster);
    set(&mut s.render.detail, look.detail);
    set(&mut s.render.fronts, look.fronts);
    set(&mut s.render.reddening, look.reddening);
    set(&mut s.tone.exposure, look.exposure);
    s.tone.meter = look.meter.unwrap_or(s.tone.meter);
    s.tone.tone_map = look.tone_map.unwrap_or(s.tone.tone_map);
    s.tone.srgb = look.encoding.unwrap_or(s.tone.srgb);
    s.tone.dither = look.dither.unwrap_or(s.tone.dither);
    s.gas.validate()?;
    check_with_placeholders(&s.emission, auto)?;
    s.camera.validate()?;
    s.render.validate()?;
    s.tone.validate()?;
    Ok((s, auto))
}

/// Whether the camera is to frame the lit nebula: the preset says so and neither the eye nor the
/// target is given.
pub fn frames_the_light(args: &ViewArgs) -> bool {
    args.look.preset.framing() && args.eye.is_none() && args.target.is_none()
}

/// Camera, ray-caster and tone settings from the flags: the preset's, with any override applied.
/// The camera is the one framing starts from where [`frames_the_light`].
pub fn view(args: &ViewArgs) -> nebula::Result<(Camera, RenderParams, ToneParams)> {
    let default = Camera::default();
    let camera = Camera {
        eye: args.eye.map_or(default.eye, |n| vec3(n.0)),
        target: args.target.map_or(default.target, |n| vec3(n.0)),
        up: vec3(args.up.0),
        fov_y_degrees: args.fov,
    };
    camera.validate()?;
    let (render, tone) = look(&args.look, (args.width, args.height))?;
    Ok((camera, render, tone))
}

/// Ray-caster and tone settings for images of `(width, height)`: the preset's, with any override
/// applied.
pub fn look(args: &LookArgs, (width, height): (u32, u32)) -> nebula::Result<(RenderParams, ToneParams)> {
    let preset_render = args.preset.render_params();
    let render = RenderParams {
        width,
        height,
        step: args.step.unwrap_or(preset_render.step),
        jitter: args.jitter.unwrap_or(preset_render.jitter),
        detail: args.detail.unwrap_or(preset_render.detail),
        fronts: args.fronts.unwrap_or(preset_render.fronts),
        caster: args.caster.unwrap_or(preset_render.caster),
        reddening: args.reddening.unwrap_or(preset_render.reddening),
        channel_nm: preset_render.channel_nm,
    };
    render.validate()?;
    let preset_tone = args.preset.tone_params();
    let tone = ToneParams {
        exposure: args.exposure.unwrap_or(preset_tone.exposure),
        tone_map: args.tone_map.unwrap_or(preset_tone.tone_map),
        srgb: args.encoding.unwrap_or(preset_tone.srgb),
        dither: args.dither.unwrap_or(preset_tone.dither),
        meter: args.meter.unwrap_or(preset_tone.meter),
    };
    tone.validate()?;
    Ok((render, tone))
}

/// What a subcommand that makes pictures starts from: a scene file with the flags typed beside it
/// over it, or the flags alone.
pub struct Opening {
    pub source: Source,
    pub camera: Camera,
    pub render: RenderParams,
    pub tone: ToneParams,
    /// A scene's animation, if it has one.
    pub animation: Option<Animation>,
    /// Whether the camera is framed on the light (never for a scene: its camera is its own).
    pub framed: bool,
    /// Stars drawn, from the gas's seed: unless asked not to, for a scene (which does not say
    /// which preset made it), and where the preset draws them otherwise.
    pub star_seed: Option<u64>,
    /// What lies behind the gas: the scene's or the preset's, unless `--sky` says.
    pub sky: Sky,
    /// How a framed camera crops.
    pub framing: Framing,
    /// The diffraction spikes on bright stars: the scene's, unless `--spikes` says.
    pub spikes: Spikes,
}

impl Opening {
    /// What the nebula is prepared for, with render-time fronts where `fronts`.
    pub fn options(&self, fronts: bool) -> nebula::pipeline::Options {
        nebula::pipeline::Options {
            fronts,
            framed: self.framed,
            star_seed: self.star_seed,
            framing: self.framing,
            sky: self.sky,
            spikes: self.spikes,
        }
    }
}

/// The opening of every subcommand that makes pictures: the scene at `scene` with `flags` over it,
/// or the flags alone, reading the gas from `files` (`--density`, `--emission`) where given.
/// Subcommands without camera flags (`flags.view` none) get the default camera and image size.
pub fn open(
    scene: Option<&Path>,
    flags: SceneFlags,
    files: (Option<&Path>, Option<&Path>),
    no_stars: bool,
) -> Result<Opening, crate::jobs::Failure> {
    if let Some(path) = scene {
        let scene =
            nebula::io::scene::read(path).map_err(|e| crate::jobs::Failure(format!("--scene {e}")))?;
        let sky = flags.look.sky.unwrap_or(scene.sky);
        let spikes = flags.look.spikes.unwrap_or(scene.spikes);
        let framing = flags.look.framing.unwrap_or_default();
        let (scene, auto_stars) = scene_with_flags(scene, flags)?;
        let lighting = Lighting { emission: scene.emission, auto_stars, low_memory: false };
        return Ok(Opening {
            sky,
            spikes,
            framing,
            star_seed: (!no_stars).then_some(scene.gas.seed),
            source: Source::generate(scene.gas, lighting),
            camera: scene.camera,
            render: scene.render,
            tone: scene.tone,
            animation: scene.animation,
            framed: false,
        });
    }
    let preset = flags.look.preset;
    let (camera, render, tone) = match flags.view {
        Some(view) => self::view(view)?,
        None => {
            let size = preset.render_params();
            let (render, tone) = look(flags.look, (size.width, size.height))?;
            (Camera::default(), render, tone)
        }
    };
    Ok(Opening {
        source: source(flags.gas, flags.bake, preset, files)?,
        camera,
        render,
        tone,
        animation: None,
        framed: flags.view.is_some_and(frames_the_light),
        star_seed: (preset.stars() && !no_stars).then_some(flags.gas.seed),
        sky: flags.look.sky.unwrap_or(preset.sky()),
        spikes: flags.look.spikes.unwrap_or_default(),
        framing: flags.look.framing.unwrap_or_default(),
    })
}

/// Where the light comes from by the flags: an emission file, a density file lit by the bake's
/// flags, or gas generated from the gas's flags.
pub fn source(
    gas_args: &GasArgs,
    bake: &BakeArgs,
    preset: Preset,
    (density, emission_file): (Option<&Path>, Option<&Path>),
) -> nebula::Result<Source> {
    if let Some(path) = emission_file {
        return Source::emission_file(path);
    }
    let (params, auto_stars) = emission(bake, preset)?;
    let lighting = Lighting { emission: params, auto_stars, low_memory: false };
    match density {
        Some(path) => Source::density_file(path, lighting),
        None => Ok(Source::generate(gas(gas_args, preset)?, lighting)),
    }
}

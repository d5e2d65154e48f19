//! From parsed flags to the library's parameters, validated. Every check lives in the library's
//! `validate` methods; this module only translates.

use nebula::{
    Camera, EmissionParams, GasParams, Preset, Ramp, RenderParams, Star, StarPlacement, ToneParams, Vec3,
};

use crate::args::{BakeArgs, GasArgs, Numbers, StarArg, ViewArgs};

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
    let autos: Vec<usize> =
        given.iter().filter_map(|s| if let StarArg::Auto(n) = s { Some(*n) } else { None }).collect();
    if autos.len() > 1 {
        return Err(nebula::Error::invalid(
            "star",
            "auto at most once",
            format!("auto {} times", autos.len()),
        ));
    }
    let auto = autos.first().copied().unwrap_or(0);
    let stars: Vec<Star> =
        given.iter().filter_map(|s| if let StarArg::At(s) = s { Some(*s) } else { None }).collect();
    let params = EmissionParams {
        stars,
        palette: args.palette,
        oxygen: ramp(args.oxygen_ramp, bands.oxygen),
        hydrogen: ramp(args.hydrogen_ramp, bands.hydrogen),
        sulfur: ramp(args.sulfur_ramp, bands.sulfur),
        sharpness: args.sharpness.unwrap_or(preset.sharpness()),
        method: args.bake,
        colours: args.colors,
    };
    // Checked with the stars still to be placed standing in at the centre: the count is final.
    let mut checked = params.clone();
    checked.stars.splice(0..0, std::iter::repeat_n(Star::at(Vec3::ZERO), auto));
    checked.validate()?;
    Ok((params, auto))
}

/// Whether the camera is to frame the lit nebula: the preset says so and neither the eye nor the
/// target is given.
pub fn frames_the_light(args: &ViewArgs) -> bool {
    args.preset.framing() && args.eye.is_none() && args.target.is_none()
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
    let preset_render = args.preset.render_params();
    let render = RenderParams {
        width: args.width,
        height: args.height,
        step: args.step.unwrap_or(preset_render.step),
        jitter: args.jitter.unwrap_or(preset_render.jitter),
        detail: args.detail.unwrap_or(preset_render.detail),
        fronts: args.fronts.unwrap_or(preset_render.fronts),
    };
    render.validate()?;
    let preset_tone = args.preset.tone_params();
    let tone = ToneParams {
        exposure: args.exposure.unwrap_or(preset_tone.exposure),
        tone_map: args.tone_map.unwrap_or(preset_tone.tone_map),
        srgb: args.encoding.unwrap_or(preset_tone.srgb),
        dither: args.dither.unwrap_or(preset_tone.dither),
    };
    tone.validate()?;
    Ok((camera, render, tone))
}

// From linear light to display pixels for the viewer. Mirrors `nebula::tonemap::true_colour` (where
// the palette colours per pixel, a pass of its own before the stars are added) and
// `nebula::tonemap::tone_pixel`.

// Keep in sync with `ToneUniforms` in src/params.rs.
struct ToneUniforms {
    width: u32,
    height: u32,
    curve: u32,     // 0 clamp, 1 exponential, 2 reinhard, 3 asinh, 4 asinh on each channel
    srgb: u32,
    exposure: f32,
    _pad0: u32,
    _pad1: f32,
    _pad2: f32,
    colours: array<vec4<f32>, 3>, // the colours of the r, g and b channels (sulfur, hydrogen, oxygen)
}

@group(0) @binding(0) var<uniform> u: ToneUniforms;
@group(0) @binding(1) var<storage, read> pixels: array<vec4<f32>>;
@group(0) @binding(2) var display: texture_storage_2d<rgba8unorm, write>;
@group(0) @binding(3) var<storage, read_write> light: array<vec4<f32>>;

fn srgb_encode(linear: f32) -> f32 {
    if linear <= 0.0031308 {
        return linear * 12.92;
    }
    return 1.055 * pow(linear, 1.0 / 2.4) - 0.055;
}

// `nebula::tonemap::curve`, with `ASINH_SOFTENING` 0.1 and `ASINH_WHITE` 4.
fn curve(v: f32) -> f32 {
    if u.curve == 1u {
        return 1.0 - exp(-v);
    }
    if u.curve == 3u || u.curve == 4u {
        return min(asinh(v / 0.1) / asinh(4.0 / 0.1), 1.0);
    }
    return v / (1.0 + v);
}

// `nebula::params::colour::gamut_map`: white of the colour's own luminance mixed in until no
// channel is negative.
fn gamut_map(rgb: vec3<f32>) -> vec3<f32> {
    let low = min(rgb.x, min(rgb.y, rgb.z));
    if low >= 0.0 {
        return rgb;
    }
    let y = dot(rgb, vec3<f32>(0.2126, 0.7152, 0.0722));
    if y <= 0.0 {
        return vec3<f32>(0.0);
    }
    let t = y / (y - low);
    return max(vec3<f32>(y) + (rgb - vec3<f32>(y)) * t, vec3<f32>(0.0));
}

// `nebula::tonemap::tone_pixel` for each pixel, into the display texture.
@compute @workgroup_size(8, 8)
fn main(@builtin(global_invocation_id) id: vec3<u32>) {
    if id.x >= u.width || id.y >= u.height {
        return;
    }
    let exposed = max(pixels[id.y * u.width + id.x].xyz * u.exposure, vec3<f32>(0.0));
    var mapped = min(exposed, vec3<f32>(1.0));
    if u.curve == 4u {
        mapped = vec3<f32>(curve(exposed.x), curve(exposed.y), curve(exposed.z));
    } else if u.curve != 0u {
        let peak = max(exposed.x, max(exposed.y, exposed.z));
        mapped = select(vec3<f32>(0.0), exposed * (curve(peak) / peak), peak > 0.0);
    }
    if u.srgb != 0u {
        mapped = vec3<f32>(srgb_encode(mapped.x), srgb_encode(mapped.y), srgb_encode(mapped.z));
    }
    textureStore(display, vec2<u32>(id.xy), vec4<f32>(clamp(mapped, vec3<f32>(0.0), vec3<f32>(1.0)), 1.0));
}

// `nebula::tonemap::true_colour`: each pixel's channels through `colours`, into gamut, in place.
@compute @workgroup_size(8, 8)
fn true_colour(@builtin(global_invocation_id) id: vec3<u32>) {
    if id.x >= u.width || id.y >= u.height {
        return;
    }
    let i = id.y * u.width + id.x;
    let c = light[i];
    light[i] = vec4<f32>(gamut_map(u.colours[0].xyz * c.x + u.colours[1].xyz * c.y + u.colours[2].xyz * c.z), c.w);
}

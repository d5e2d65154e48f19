// The ray caster on the GPU. Mirrors `nebula::render::fast::cast` (the fast CPU caster: samples at
// t0 + (k + offset) s from the cube's entry, front-to-back blending with step-scaled factors,
// transmittance cut-off) with the emission volume in a 3D texture sampled with hardware
// trilinear filtering; texel centres sit at (i + 0.5) / N, the convention of `nebula::grid`.
// geometry.wgsl and bands.wgsl are prepended.

// Keep in sync with `RenderUniforms` in src/params.rs.
struct RenderUniforms {
    eye: vec4<f32>,
    forward: vec4<f32>,
    right: vec4<f32>,       // scaled to the image plane's half-width at distance 1
    up: vec4<f32>,          // scaled to its half-height
    colour: vec4<f32>,      // per channel: 0.016 * step / (2/200)
    width: u32,
    height: u32,
    step: f32,
    alpha: f32,             // 0.02 * step / (2/200)
    jitter: u32,
    termination: f32,
    _pad: vec2<u32>,
    detail: vec4<f32>,      // amount (0: off), light norm, opacity norm, texels per cube unit
    fronts: vec4<f32>,      // on (1) or off (0), correlation length, depth cap, sharpness
    ramps: array<vec4<f32>, 2>, // (aH, bH, aO, bO), (aS, bS, 0, 0)
    colours: array<vec4<f32>, 3>, // hydrogen, oxygen, sulfur in xyz
    channel_opacity: vec4<f32>, // `RenderParams::channel_opacity`: red, green, blue, the image's
}

@group(0) @binding(0) var<uniform> u: RenderUniforms;
@group(0) @binding(1) var emission: texture_3d<f32>;
@group(0) @binding(2) var linear_clamp: sampler;
@group(0) @binding(3) var<storage, read_write> pixels: array<vec4<f32>>;
@group(0) @binding(4) var<storage, read> detail_texels: array<f32>;
// With fronts: the depths in red, and `emission` is the density.
@group(0) @binding(5) var depths: texture_3d<f32>;

const H: f32 = 2.0 / 400.0;
const MAX_SHIFT: f32 = 0.15; // `nebula::render::fronts::MAX_SHIFT`
const DETAIL_INTERIOR: f32 = 0.3; // `nebula::render::fronts::DETAIL_INTERIOR`
const DENSE_START: f32 = 16.0; // `nebula::render::detail::DENSE_START`
const DENSE_END: f32 = 64.0; // `nebula::render::detail::DENSE_END`

// `nebula::render::fronts::SampledBands::detail_weight`: the share of the detail a sample at
// depth `x` takes, from the partly ionized layer (`bake::sculpt::ionized_layer`).
fn detail_weight(x: f32) -> f32 {
    let start = min(u.ramps[1].x, u.ramps[0].y);
    let end = u.ramps[0].y;
    var ionized = 1.0;
    if x > start {
        ionized = 0.0;
        if x < end && end > start {
            let t = (end - x) / (end - start);
            ionized = t * t * (3.0 - 2.0 * t);
        }
    }
    return 1.0 - (1.0 - DETAIL_INTERIOR) * ionized;
}

// `nebula::render::detail::damped_in_dense_gas`: the detail's factors `m` eased toward 1 from
// neutral density DENSE_START to DENSE_END, where a globule keeps its smooth surface.
fn damped_detail(m: vec2<f32>, neutral: f32) -> vec2<f32> {
    let share = clamp((DENSE_END - neutral) * (1.0 / (DENSE_END - DENSE_START)), 0.0, 1.0);
    return select(1.0 + share * (m - 1.0), m, neutral <= DENSE_START);
}

// `nebula::render::fronts::shade`: density `rho` at depth `x`, with the detail's (light, opacity)
// factors `m` ((1, 1) without detail, which shifts nothing).
fn front_sample(rho: vec4<f32>, x: f32, detail: vec2<f32>) -> vec4<f32> {
    if x >= u.fronts.z {
        return vec4<f32>(0.0, 0.0, 0.0, rho.w * detail.y);
    }
    // Toward no modulation in the ionized interior (none without detail: the factors are 1).
    let m = 1.0 + detail_weight(x) * (detail - 1.0);
    let kappa = (rho.x + rho.y + rho.z) / (1000.0 * H) + rho.w / (10.0 * H);
    let shifted = x + clamp(u.fronts.y * kappa * (m.y - 1.0), -MAX_SHIFT, MAX_SHIFT);
    let light = u.colours[0].xyz * (band_strength(u.ramps[0].x, u.ramps[0].y, u.fronts.w, shifted) * rho.x)
        + u.colours[1].xyz * (band_strength(u.ramps[0].z, u.ramps[0].w, u.fronts.w, shifted) * rho.y)
        + u.colours[2].xyz * (band_strength(u.ramps[1].x, u.ramps[1].y, u.fronts.w, shifted) * rho.z);
    return vec4<f32>(light * m.x, rho.w * m.y);
}

const DETAIL_TEXELS: u32 = 64u;

fn detail_texel(c: vec3<u32>) -> f32 {
    return detail_texels[c.x + DETAIL_TEXELS * (c.y + DETAIL_TEXELS * c.z)];
}

// `nebula::render::detail::DetailField::sample`: trilinear and wrapping, z, then y, then x.
fn detail_sample(q: vec3<f32>) -> f32 {
    let g = max(q - 0.5 + 4.0 * f32(DETAIL_TEXELS), vec3<f32>(0.0));
    let fl = floor(g);
    let f = g - fl;
    let mask = vec3<u32>(DETAIL_TEXELS - 1u);
    let c0 = vec3<u32>(fl) & mask;
    let c1 = (c0 + 1u) & mask;
    let r00 = mix(detail_texel(c0), detail_texel(vec3<u32>(c0.x, c0.y, c1.z)), f.z);
    let r10 = mix(detail_texel(vec3<u32>(c1.x, c0.y, c0.z)), detail_texel(vec3<u32>(c1.x, c0.y, c1.z)), f.z);
    let r01 = mix(detail_texel(vec3<u32>(c0.x, c1.y, c0.z)), detail_texel(vec3<u32>(c0.x, c1.y, c1.z)), f.z);
    let r11 = mix(detail_texel(vec3<u32>(c1.x, c1.y, c0.z)), detail_texel(c1), f.z);
    return mix(mix(r00, r01, f.y), mix(r10, r11, f.y), f.x);
}

// `nebula::render::detail::Modulation::factors_at`: (light, opacity) factors at a point, clamped
// to the outermost voxel centres as the fast caster's positions are.
fn detail_at(p: vec3<f32>) -> vec2<f32> {
    let inner = 1.0 - 1.0 / f32(textureDimensions(emission).x);
    let q = (clamp(p, vec3<f32>(-inner), vec3<f32>(inner)) + 1.0) * u.detail.w;
    let e = exp(u.detail.x * detail_sample(q));
    return vec2<f32>(e * u.detail.y, e * e * u.detail.z);
}

// `nebula::render::sampling::jitter_offset`.
fn jitter_offset(i: u32, j: u32) -> f32 {
    let jm = j * 0x85ebca6bu;
    var h = (i * 0x9e3779b9u) ^ ((jm << 16u) | (jm >> 16u));
    for (var r = 0; r < 2; r++) {
        h ^= h >> 16u;
        h *= 0x7feb352du;
        h ^= h >> 15u;
        h *= 0x846ca68bu;
        h ^= h >> 16u;
    }
    return f32(h >> 8u) * (1.0 / 16777216.0);
}

fn cast_ray(i: u32, j: u32) -> vec4<f32> {
    let sx = (f32(i) + 0.5) / f32(u.width) * 2.0 - 1.0;
    let sy = 1.0 - (f32(j) + 0.5) / f32(u.height) * 2.0;
    let dir = normalize(u.forward.xyz + u.right.xyz * sx + u.up.xyz * sy);
    let hit = intersect_cube(u.eye.xyz, dir);
    let t0 = max(hit.x, 0.0);
    if !(t0 < hit.y) {
        return vec4<f32>(0.0);
    }
    let offset = select(0.5, jitter_offset(i, j), u.jitter != 0u);
    let samples = sample_count(hit.y - t0, u.step, offset);
    let entry = u.eye.xyz + dir * t0;
    var colour = vec3<f32>(0.0);
    // Per channel, then the image's: the dust may dim the channels differently.
    var transmittance = vec4<f32>(1.0);
    let alpha = u.alpha * u.channel_opacity;
    for (var k = 0u; k < samples; k++) {
        let p = entry + dir * ((f32(k) + offset) * u.step);
        var v = textureSampleLevel(emission, linear_clamp, (p + 1.0) * 0.5, 0.0);
        if u.fronts.x > 0.0 {
            let x = textureSampleLevel(depths, linear_clamp, (p + 1.0) * 0.5, 0.0).x;
            var m = vec2<f32>(1.0);
            if u.detail.x > 0.0 {
                m = damped_detail(detail_at(p), v.w);
            }
            v = front_sample(v, x, m);
        } else if u.detail.x > 0.0 {
            let m = damped_detail(detail_at(p), v.w);
            v *= vec4<f32>(m.x, m.x, m.x, m.y);
        }
        colour += transmittance.xyz * (u.colour.xyz * v.xyz);
        // Capped at 1 so that very dense gas saturates instead of overshooting.
        transmittance -= transmittance * min(alpha * v.w, vec4<f32>(1.0));
        if all(transmittance < vec4<f32>(u.termination)) {
            break;
        }
    }
    return vec4<f32>(colour, 1.0 - transmittance.w);
}

// `nebula::render::fast::cast`: one ray per pixel.
@compute @workgroup_size(8, 8)
fn main(@builtin(global_invocation_id) id: vec3<u32>) {
    if id.x >= u.width || id.y >= u.height {
        return;
    }
    pixels[id.y * u.width + id.x] = cast_ray(id.x, id.y);
}

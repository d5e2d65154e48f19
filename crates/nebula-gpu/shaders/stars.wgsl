// Stars added to the linear image before the tone pass. Mirrors `nebula::render::stars::draw_splats`:
// each pixel adds, in the splats' order, every splat whose reach covers it, spread by the
// point-spread function (a Moffat core and halo) and dimmed and reddened: stars behind the gas
// by the pixel's opacity, embedded stars by the gas before them. The CPU bins the splats by
// 16x16-pixel tile (keeping their order), so a pixel reads only its tile's.
// geometry.wgsl is prepended.

// Keep in sync with `StarUniforms` in src/params.rs.
struct StarUniforms {
    width: u32,
    height: u32,
    tiles_x: u32,
    spike_count: u32,
    core: vec4<f32>,       // `nebula::render::stars::PSF_CORE`: alpha, beta, peak, 0
    halo: vec4<f32>,       // `nebula::render::stars::PSF_HALO`
    extinction: vec4<f32>, // A_λ / A_V of r, g, b (`nebula::params::extinction`), 0
    spike_shape: vec4<f32>, // `stars::SPIKE_WIDTH`, `stars::SPIKE_CORE`, 0, 0
    spikes: array<vec4<f32>, 4>, // `stars::spike_lines`: cos, sin, share, 0
}

struct Splat {
    at: vec4<f32>,    // x, y, 1 if behind the gas, the embedded star's index (or -1)
    light: vec4<f32>, // linear rgb, the reach in pixels
}

// Keep in sync with `TransmittanceUniforms` in src/params.rs.
struct TransmittanceUniforms {
    eye: vec4<f32>,
    count: u32,
    step: f32,
    alpha: f32,     // the blending factor at this step (`nebula::render::sampling::Blend`)
    _pad: f32,
}

const TILE: u32 = 16u;

@group(0) @binding(0) var<uniform> u: StarUniforms;
@group(0) @binding(1) var<storage, read_write> pixels: array<vec4<f32>>;
@group(0) @binding(2) var<storage, read> splats: array<Splat>;
@group(0) @binding(3) var<storage, read> tile_start: array<u32>;
@group(0) @binding(4) var<storage, read> tile_splats: array<u32>;
// Per ionizing star, the transmittance of the gas between it and the eye.
@group(0) @binding(5) var<storage, read_write> transmittances: array<f32>;
@group(0) @binding(6) var<uniform> t: TransmittanceUniforms;
@group(0) @binding(7) var emission: texture_3d<f32>;
@group(0) @binding(8) var linear_clamp: sampler;
@group(0) @binding(9) var<storage, read> ionizing: array<vec4<f32>>;

// `nebula::render::stars::transmittance_through`, one ionizing star per invocation, through the
// emission volume's opacity.
@compute @workgroup_size(8)
fn transmittance(@builtin(global_invocation_id) id: vec3<u32>) {
    if id.x >= t.count {
        return;
    }
    let star = ionizing[id.x].xyz;
    let to_star = star - t.eye.xyz;
    let length = sqrt(dot(to_star, to_star));
    var result = 1.0;
    if length > 0.0 {
        let dir = to_star / length;
        let hit = intersect_cube(t.eye.xyz, dir);
        let start = max(hit.x, 0.0);
        let end = min(hit.y, length);
        if end > start {
            let k = sample_count(end - start, t.step, 0.5);
            for (var s = 0u; s < k; s++) {
                let p = t.eye.xyz + dir * (start + (f32(s) + 0.5) * t.step);
                let a = textureSampleLevel(emission, linear_clamp, (p + 1.0) * 0.5, 0.0).w;
                result -= result * min(t.alpha * a, 1.0);
            }
        }
    }
    transmittances[id.x] = result;
}

// `nebula::render::stars::Moffat::at`.
fn moffat(m: vec4<f32>, r2: f32) -> f32 {
    return m.z * pow(1.0 + r2 / (m.x * m.x), -m.y);
}

// `nebula::render::stars::spike_weight`.
fn spike_weight(d: vec2<f32>) -> f32 {
    let width = u.spike_shape.x;
    let core = u.spike_shape.y;
    let across_norm = 1.0 / (width * sqrt(6.2831855));
    let along_norm = core / 3.1415927;
    var sum = 0.0;
    for (var k = 0u; k < u.spike_count; k++) {
        let line = u.spikes[k];
        let along = d.x * line.x + d.y * line.y;
        let across = d.y * line.x - d.x * line.y;
        let a = exp(-across * across / (2.0 * width * width)) * across_norm;
        sum += line.z * a * along_norm / (core * core + along * along);
    }
    return sum;
}

// `nebula::render::stars::psf`.
fn psf(at: vec2<f32>, i: u32, j: u32) -> f32 {
    let d = vec2<f32>(f32(i) + 0.5, f32(j) + 0.5) - at;
    let r2 = d.x * d.x + d.y * d.y;
    var glow = moffat(u.core, r2) + moffat(u.halo, r2);
    if u.spike_count > 0u {
        glow += spike_weight(d);
    }
    return glow;
}

// `nebula::params::extinction::reddened`: light through gas of transmittance `t` at V.
fn reddened(t: f32) -> vec3<f32> {
    let kept = clamp(t, 0.0, 1.0);
    if kept <= 0.0 {
        return vec3<f32>(0.0);
    }
    return exp(u.extinction.xyz * log(kept));
}

// `nebula::render::stars::draw_splats`, one pixel at a time.
@compute @workgroup_size(8, 8)
fn main(@builtin(global_invocation_id) id: vec3<u32>) {
    if id.x >= u.width || id.y >= u.height {
        return;
    }
    let index = id.y * u.width + id.x;
    var p = pixels[index];
    let tile = id.x / TILE + u.tiles_x * (id.y / TILE);
    let behind = reddened(1.0 - p.w);
    for (var k = tile_start[tile]; k < tile_start[tile + 1u]; k++) {
        let s = splats[tile_splats[k]];
        let centre = vec2<i32>(floor(s.at.xy));
        let off = vec2<i32>(id.xy) - centre;
        let reach = i32(s.light.w);
        if abs(off.x) <= reach && abs(off.y) <= reach {
            var dim = select(vec3<f32>(1.0), behind, s.at.z != 0.0);
            if s.at.w >= 0.0 {
                dim *= reddened(transmittances[u32(s.at.w)]);
            }
            p = vec4<f32>(p.xyz + psf(s.at.xy, id.x, id.y) * dim * s.light.xyz, p.w);
        }
    }
    pixels[index] = p;
}

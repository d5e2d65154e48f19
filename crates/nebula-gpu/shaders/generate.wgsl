// Gas generation on the GPU. Mirrors `nebula::gas::generate_reference` (point-by-point
// improved noise, `nebula::gas::noise::Fbm::sample`) and `finish` (normalise, clip, fade, scale).
//
// Two passes over the grid: `ranges` evaluates every voxel's four octave sums and reduces their
// minimum and maximum; `store` evaluates them again, normalises with those ranges and writes the
// density texture. Evaluating twice costs less than a 256^3 rgba32float scratch texture. Under a
// warp each voxel's sums are the trilinear blend of the eight voxels' around its warped position,
// evaluated there (eight times the noise, and still no scratch texture).

// Keep in sync with `GenerateUniforms` in src/params.rs.
struct GenerateUniforms {
    size: u32,
    octaves: u32,
    base_frequency: f32,
    fade_radius: f32,
    density_scale: vec4<f32>,
    gain: f32,
    contrast: f32,
    coupling: f32,
    ridges: f32,
    warp: f32,
    offset_stride: u32,     // offsets per channel: max(octaves, WARP_OCTAVES)
    _pad0: u32,
    _pad1: u32,
}

// `nebula::gas::WARP_OCTAVES`.
const WARP_OCTAVES: u32 = 2u;

@group(0) @binding(0) var<uniform> u: GenerateUniforms;
// Four permutations of 0..=255, each repeated twice (512 entries a channel).
@group(0) @binding(1) var<storage, read> perm: array<u32>;
// Per channel and octave (channel-major): the octave's offset in xyz.
@group(0) @binding(2) var<storage, read> offsets: array<vec4<f32>>;
// Order-preserving keys: minimum of channel c at 2c, maximum at 2c + 1.
@group(0) @binding(3) var<storage, read_write> range_keys: array<atomic<u32>, 8>;
@group(0) @binding(4) var density: texture_storage_3d<rgba16float, write>;

fn lerp(t: f32, a: f32, b: f32) -> f32 {
    return a + t * (b - a);
}

fn fade(t: f32) -> f32 {
    return t * t * t * (t * (t * 6.0 - 15.0) + 10.0);
}

fn grad(hash: u32, x: f32, y: f32, z: f32) -> f32 {
    let h = hash & 15u;
    let u = select(y, x, h < 8u);
    let v = select(select(z, x, h == 12u || h == 14u), y, h < 4u);
    return select(-u, u, (h & 1u) == 0u) + select(-v, v, (h & 2u) == 0u);
}

fn p(channel: u32, i: u32) -> u32 {
    return perm[channel * 512u + i];
}

// `nebula::gas::noise::ImprovedNoise::sample`.
fn noise(channel: u32, at: vec3<f32>) -> f32 {
    let fl = floor(at);
    let xi = u32(i32(fl.x) & 255);
    let yi = u32(i32(fl.y) & 255);
    let zi = u32(i32(fl.z) & 255);
    let x = at.x - fl.x;
    let y = at.y - fl.y;
    let z = at.z - fl.z;
    let fu = fade(x);
    let fv = fade(y);
    let fw = fade(z);
    let a = p(channel, xi) + yi;
    let aa = p(channel, a) + zi;
    let ab = p(channel, a + 1u) + zi;
    let b = p(channel, xi + 1u) + yi;
    let ba = p(channel, b) + zi;
    let bb = p(channel, b + 1u) + zi;
    return lerp(
        fw,
        lerp(
            fv,
            lerp(fu, grad(p(channel, aa), x, y, z), grad(p(channel, ba), x - 1.0, y, z)),
            lerp(fu, grad(p(channel, ab), x, y - 1.0, z), grad(p(channel, bb), x - 1.0, y - 1.0, z)),
        ),
        lerp(
            fv,
            lerp(fu, grad(p(channel, aa + 1u), x, y, z - 1.0), grad(p(channel, ba + 1u), x - 1.0, y, z - 1.0)),
            lerp(fu, grad(p(channel, ab + 1u), x, y - 1.0, z - 1.0), grad(p(channel, bb + 1u), x - 1.0, y - 1.0, z - 1.0)),
        ),
    );
}

// `nebula::gas::noise::Fbm::sample` at noise coordinates `at` (units of the base wavelength).
// `nebula::gas::noise::Ridges::apply`: v (1 - r) + (1 - 2|v|) r, in this order.
fn ridged(v: f32) -> f32 {
    if u.ridges == 0.0 {
        return v;
    }
    return v * (1.0 - u.ridges) + (1.0 - abs(v) * 2.0) * u.ridges;
}

// `nebula::gas::noise::Fbm::sample` of one field: `octaves` octaves of gain `gain`, ridged or not.
fn octave_sum(channel: u32, at: vec3<f32>, octaves: u32, gain: f32, shaped: bool) -> f32 {
    var sum = 0.0;
    var frequency = 1.0;
    var amplitude = 1.0;
    for (var o = 0u; o < octaves; o++) {
        let offset = offsets[channel * u.offset_stride + o].xyz;
        let v = noise(channel, at * frequency + offset);
        sum += amplitude * select(v, ridged(v), shaped);
        frequency *= 2.0;
        amplitude *= gain;
    }
    return sum;
}

fn fbm(channel: u32, at: vec3<f32>) -> f32 {
    return octave_sum(channel, at, u.octaves, u.gain, true);
}

// `nebula::gas::Coupling::apply`: each channel moved toward hydrogen's (channel 0) octave sum.
fn couple(v: vec4<f32>) -> vec4<f32> {
    if u.coupling == 0.0 {
        return v;
    }
    return v * (1.0 - u.coupling) + vec4<f32>(v.x) * u.coupling;
}

fn voxel_sums(voxel: vec3<u32>) -> vec4<f32> {
    let n = f32(u.size);
    let at = (vec3<f32>(voxel) + 0.5) / n * u.base_frequency;
    return couple(vec4<f32>(fbm(0u, at), fbm(1u, at), fbm(2u, at), fbm(3u, at)));
}

// `nebula::gas::warp` for one voxel: its coupled octave sums read at `nebula::gas::warp_target`,
// blended between the eight voxels around it as `nebula::grid::volume::Volume::sample` does (x,
// then y, then z).
fn warped(voxel: vec3<u32>) -> vec4<f32> {
    let n = f32(u.size);
    let at = (vec3<f32>(voxel) + 0.5) / n * u.base_frequency;
    let d = vec3<f32>(
        octave_sum(4u, at, WARP_OCTAVES, 0.5, false),
        octave_sum(5u, at, WARP_OCTAVES, 0.5, false),
        octave_sum(6u, at, WARP_OCTAVES, 0.5, false),
    );
    let p = vec3<f32>(voxel_centre(voxel.x), voxel_centre(voxel.y), voxel_centre(voxel.z));
    let q = clamp(p + d * u.warp, vec3<f32>(-1.0), vec3<f32>(1.0));
    let half = n * 0.5;
    let g = clamp((q + 1.0) * half - 0.5, vec3<f32>(0.0), vec3<f32>(n - 1.0));
    let i = min(vec3<u32>(g), vec3<u32>(u.size - 2u));
    let f = g - vec3<f32>(i);
    let x00 = mix(voxel_sums(i), voxel_sums(i + vec3<u32>(1u, 0u, 0u)), f.x);
    let x10 = mix(voxel_sums(i + vec3<u32>(0u, 1u, 0u)), voxel_sums(i + vec3<u32>(1u, 1u, 0u)), f.x);
    let x01 = mix(voxel_sums(i + vec3<u32>(0u, 0u, 1u)), voxel_sums(i + vec3<u32>(1u, 0u, 1u)), f.x);
    let x11 = mix(voxel_sums(i + vec3<u32>(0u, 1u, 1u)), voxel_sums(i + vec3<u32>(1u, 1u, 1u)), f.x);
    return mix(mix(x00, x10, f.y), mix(x01, x11, f.y), f.z);
}

fn octave_sums(voxel: vec3<u32>) -> vec4<f32> {
    if u.warp > 0.0 {
        return warped(voxel);
    }
    return voxel_sums(voxel);
}

// Floats mapped to unsigned integers in the same order, so that atomics can take min and max.
fn order_key(f: f32) -> u32 {
    let bits = bitcast<u32>(f);
    return select(bits | 0x80000000u, ~bits, (bits & 0x80000000u) != 0u);
}

fn from_key(k: u32) -> f32 {
    return bitcast<f32>(select(~k, k & 0x7fffffffu, (k & 0x80000000u) != 0u));
}

var<workgroup> group_keys: array<atomic<u32>, 8>;

// `nebula::gas::generate_reference`: each voxel's octave sums, and the channel ranges that
// `finish` normalises by.
@compute @workgroup_size(4, 4, 4)
fn ranges(@builtin(global_invocation_id) id: vec3<u32>, @builtin(local_invocation_index) local: u32) {
    if local < 4u {
        atomicStore(&group_keys[2u * local], 0xffffffffu);
        atomicStore(&group_keys[2u * local + 1u], 0u);
    }
    workgroupBarrier();
    if all(id < vec3<u32>(u.size)) {
        let v = octave_sums(id);
        for (var c = 0u; c < 4u; c++) {
            let k = order_key(v[c]);
            atomicMin(&group_keys[2u * c], k);
            atomicMax(&group_keys[2u * c + 1u], k);
        }
    }
    workgroupBarrier();
    if local < 4u {
        atomicMin(&range_keys[2u * local], atomicLoad(&group_keys[2u * local]));
        atomicMax(&range_keys[2u * local + 1u], atomicLoad(&group_keys[2u * local + 1u]));
    }
}

fn voxel_centre(i: u32) -> f32 {
    return -1.0 + (f32(i) + 0.5) * 2.0 / f32(u.size);
}

// `nebula::gas::fade`.
fn sphere_fade(distance: f32) -> f32 {
    let m = min(distance / u.fade_radius, 1.0);
    let v = m * m;
    return 1.0 - v * v * (3.0 - 2.0 * v);
}

// `nebula::gas::Contrast::apply`.
fn contrast(v: f32) -> f32 {
    if u.contrast > 0.0 {
        return v * exp(u.contrast * (v - 0.5));
    }
    return v;
}

// `nebula::gas::finish`: normalise, clip, fade and scale each voxel, and store it.
@compute @workgroup_size(4, 4, 4)
fn store(@builtin(global_invocation_id) id: vec3<u32>) {
    if any(id >= vec3<u32>(u.size)) {
        return;
    }
    let v = octave_sums(id);
    let centre = vec3<f32>(voxel_centre(id.x), voxel_centre(id.y), voxel_centre(id.z));
    let f = sphere_fade(sqrt(centre.x * centre.x + centre.y * centre.y + centre.z * centre.z));
    var out = vec4<f32>(0.0);
    for (var c = 0u; c < 4u; c++) {
        let lo = from_key(atomicLoad(&range_keys[2u * c]));
        let hi = from_key(atomicLoad(&range_keys[2u * c + 1u]));
        var offset = lo;
        var inv = select(0.0, 1.0 / (hi - lo), hi > lo);
        if c == 3u {
            // The neutral gas: clipped at zero, then scaled to a peak of one.
            offset = 0.0;
            inv = select(0.0, 1.0 / hi, hi > 0.0);
        }
        out[c] = contrast(max((v[c] - offset) * inv, 0.0)) * f * u.density_scale[c];
    }
    textureStore(density, id, out);
}

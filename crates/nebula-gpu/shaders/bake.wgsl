// The emission bake on the GPU. Mirrors `nebula::bake::sweep` (the mean opacity toward the star
// by short characteristics, octant by octant) and `nebula::bake::emit`, in the layer order of
// `nebula::bake::schedule`, whose tests check it. `layers.wgsl` and `bands.wgsl` are prepended.
//
// The CPU sweeps each octant in lexicographic order; here an octant is swept in layers, each in
// three dispatches (faces, edges, corner), as `nebula::bake::schedule` explains. The value each
// voxel gets does not depend on the order, only on its neighbours'.

// Keep in sync with `SweepUniforms` in src/params.rs.
struct SweepUniforms {
    star: vec4<f32>,        // grid coordinates of the star in xyz, its reach in w
    size: u32,
    octant_count: u32,
    side_counts: vec2<u32>, // sides of the star along x and y (z follows from octant_count)
    // Per axis (x, y, z) and side (0, 1): start, length, step (+1 or -1), 0.
    sides: array<vec4<i32>, 6>,
    // Emission: hydrogen, oxygen and sulfur colours in xyz, ramp (a, b) in the rest.
    hydrogen: vec4<f32>,
    oxygen: vec4<f32>,
    sulfur: vec4<f32>,
    ramps: array<vec4<f32>, 2>, // (aH, bH, aO, bO), (aS, bS, sharpness, 0)
    first: u32,             // 1 for the first star: its depths replace the buffer's
    depth_cap: f32,         // where `keep_depths` caps the depths
    _pad1: u32,
    _pad2: u32,
}

@group(0) @binding(0) var<uniform> u: SweepUniforms;
@group(0) @binding(1) var<storage, read> octants: array<Octant>;
@group(0) @binding(2) var<storage, read_write> mean: array<f32>;
@group(0) @binding(3) var density: texture_3d<f32>;
@group(0) @binding(4) var<uniform> layer: LayerUniforms;
@group(0) @binding(5) var emission: texture_storage_3d<rgba16float, write>;
@group(0) @binding(6) var<storage, read_write> depths: array<f32>;
@group(0) @binding(7) var kept_depths: texture_storage_3d<rgba16float, write>;

const H: f32 = 2.0 / 400.0;

// `nebula::bake::opacity::kappa`.
fn kappa(rho: vec4<f32>) -> f32 {
    return (rho.x + rho.y + rho.z) / (1000.0 * H) + rho.w / (10.0 * H);
}

// Global index along `axis` of outward index `o` (-1 is the ghost); -1 outside the cube.
fn global_index(oct: Octant, axis: u32, o: i32) -> i32 {
    if o < 0 && oct.across[axis] == 2u {
        return oct.start[axis];
    }
    let g = oct.start[axis] + oct.step[axis] * o;
    return select(-1, g, g >= 0 && g < i32(u.size));
}

fn kappa_at(oct: Octant, o: vec3<i32>) -> f32 {
    let g = vec3<i32>(global_index(oct, 0u, o.x), global_index(oct, 1u, o.y), global_index(oct, 2u, o.z));
    if any(g < vec3<i32>(0)) {
        return 0.0;
    }
    return kappa(textureLoad(density, g, 0));
}

// kappa at the star: `nebula::grid::volume::Volume::sample` (trilinear, clamped to the edge,
// zero outside the cube) at the star's grid position.
fn kappa_star() -> f32 {
    let n = i32(u.size);
    let world = (u.star.xyz + 0.5) * (2.0 / f32(u.size)) - 1.0;
    if any(abs(world) > vec3<f32>(1.0)) {
        return 0.0;
    }
    let g = clamp(u.star.xyz, vec3<f32>(0.0), vec3<f32>(f32(n - 1)));
    let c = min(vec3<i32>(floor(g)), vec3<i32>(n - 2));
    let f = g - vec3<f32>(c);
    var corner: array<vec4<f32>, 8>;
    for (var k = 0; k < 8; k++) {
        let o = vec3<i32>(k & 1, (k >> 1) & 1, (k >> 2) & 1);
        corner[k] = textureLoad(density, c + o, 0);
    }
    let x00 = mix(corner[0], corner[1], f.x);
    let x10 = mix(corner[2], corner[3], f.x);
    let x01 = mix(corner[4], corner[5], f.x);
    let x11 = mix(corner[6], corner[7], f.x);
    return kappa(mix(mix(x00, x10, f.y), mix(x01, x11, f.y), f.z));
}

// `nebula::bake::sweep::Octant::voxel`: the general rule for one voxel, ending in
// `nebula::bake::sweep::cell_update`.
fn sweep_voxel(oct: Octant, o: vec3<i32>) {
    var d: vec3<f32>;
    for (var axis = 0u; axis < 3u; axis++) {
        d[axis] = abs(f32(oct.start[axis] + oct.step[axis] * o[axis]) - u.star[axis]);
    }
    let m = dominant_axis(d);
    let dm = d[m];
    let kp = kappa_at(oct, o);
    if dm < 1.0 {
        // Within a voxel of the star on every axis: straight to it.
        mean[box_index(oct, o)] = 0.5 * (kp + kappa_star());
        return;
    }
    let inv = 1.0 / dm;
    let p = (m + 1u) % 3u;
    let q = (m + 2u) % 3u;
    let fp = d[p] * inv;
    let fq = d[q] * inv;
    // Mean opacity does not flow across the star's plane.
    let mp = select(fp, 0.0, o[p] == 0 && oct.across[p] != 0u);
    let mq = select(fq, 0.0, o[q] == 0 && oct.across[q] != 0u);
    var mu_q = 0.0;
    var k_q = 0.0;
    for (var ep = 0; ep < 2; ep++) {
        let wp = select(1.0 - fp, fp, ep == 1);
        let wmp = select(1.0 - mp, mp, ep == 1);
        for (var eq = 0; eq < 2; eq++) {
            let wq = select(1.0 - fq, fq, eq == 1);
            let wmq = select(1.0 - mq, mq, eq == 1);
            var n = o;
            n[m] -= 1;
            n[p] -= ep;
            n[q] -= eq;
            k_q += wp * wq * kappa_at(oct, n);
            mu_q += wmp * wmq * mean[box_index(oct, n)];
        }
    }
    mean[box_index(oct, o)] = mu_q + (0.5 * (kp + k_q) - mu_q) * inv;
}

// Which side along `axis` holds global index g, and g's outward index on it.
fn side_of(axis: u32, g: i32) -> vec2<i32> {
    var count = 2u;
    if axis == 0u {
        count = u.side_counts.x;
    } else if axis == 1u {
        count = u.side_counts.y;
    } else {
        count = u.octant_count / (u.side_counts.x * u.side_counts.y);
    }
    for (var k = 0u; k < count; k++) {
        let s = u.sides[axis * 2u + k];
        let o = (g - s.x) * s.z;
        if o >= 0 && o < s.y {
            return vec2<i32>(i32(k), o);
        }
    }
    return vec2<i32>(0, 0);
}

fn voxel_index(g: vec3<i32>) -> u32 {
    return u32(g.x) + u.size * (u32(g.y) + u.size * u32(g.z));
}

// `nebula::bake::sweep::Octant::write_depths` and `nebula::bake::combine`: this star's optical
// depth over its reach, folded into the smallest so far.
@compute @workgroup_size(4, 4, 4)
fn combine(@builtin(global_invocation_id) id: vec3<u32>) {
    if any(id >= vec3<u32>(u.size)) {
        return;
    }
    let g = vec3<i32>(id);
    let sx = side_of(0u, g.x);
    let sy = side_of(1u, g.y);
    let sz = side_of(2u, g.z);
    let index = u32(sx.x) + u.side_counts.x * (u32(sy.x) + u.side_counts.y * u32(sz.x));
    let mu = mean[box_index(octants[index], vec3<i32>(sx.y, sy.y, sz.y))];
    let dx = f32(g.x) - u.star.x;
    let dy = f32(g.y) - u.star.y;
    let dz = f32(g.z) - u.star.z;
    let x = mu * (sqrt(dx * dx + (dy * dy + dz * dz)) * (2.0 / f32(u.size)));
    let i = voxel_index(g);
    if u.first != 0u {
        depths[i] = x / u.star.w;
    } else {
        depths[i] = min(depths[i], x / u.star.w);
    }
}

// `nebula::bake::emit`, at the smallest scaled depth over the stars.
@compute @workgroup_size(4, 4, 4)
fn emit(@builtin(global_invocation_id) id: vec3<u32>) {
    if any(id >= vec3<u32>(u.size)) {
        return;
    }
    let g = vec3<i32>(id);
    let x = depths[voxel_index(g)];
    let rho = textureLoad(density, g, 0);
    let k = u.ramps[1].z;
    let light = u.hydrogen.xyz * (band_strength(u.ramps[0].x, u.ramps[0].y, k, x) * rho.x)
        + u.oxygen.xyz * (band_strength(u.ramps[0].z, u.ramps[0].w, k, x) * rho.y)
        + u.sulfur.xyz * (band_strength(u.ramps[1].x, u.ramps[1].y, k, x) * rho.z);
    textureStore(emission, g, vec4<f32>(light, rho.w));
}

// The depths `nebula::render::fast::storage::RenderVolume::with_fronts` stores for render-time
// fronts: capped a little past where anything glows, so that interpolation near a front sees the
// same values as on the CPU.
@compute @workgroup_size(4, 4, 4)
fn keep_depths(@builtin(global_invocation_id) id: vec3<u32>) {
    if any(id >= vec3<u32>(u.size)) {
        return;
    }
    let g = vec3<i32>(id);
    let x = clamp(depths[voxel_index(g)], 0.0, u.depth_cap);
    textureStore(kept_depths, g, vec4<f32>(x, 0.0, 0.0, 0.0));
}

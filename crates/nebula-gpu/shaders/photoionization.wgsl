// The physical model's bake on the GPU. Mirrors `nebula::bake::photoionization`: per star, the
// sweep outward in the layer order of `layers.wgsl` (prepended), each voxel's ionization balance
// solved as its upwind square is done; then the other stars' rates, the survival of the flux and
// the lines.

// Keep in sync with `PhysicalUniforms` in src/params.rs.
struct PhysicalUniforms {
    star: vec4<f32>,        // grid coordinates of the star in xyz, its strength S in w
    size: u32,
    octant_count: u32,
    voxel_depth: f32,       // N0 sigma h
    dt: f32,                // the time step, in recombination times of N0
    hydrogen: vec4<f32>,    // colours; the temperature scale of H-alpha in hydrogen.w
    oxygen: vec4<f32>,
    sulfur: vec4<f32>,
    equilibrium: u32,       // 1: the step is infinite
    several: u32,           // 1: more than one star, so the others' rates count
    first: u32,             // 1: this pass sets its sums instead of adding to them
    _pad: u32,
}

@group(0) @binding(0) var<uniform> u: PhysicalUniforms;
@group(0) @binding(1) var<storage, read> octants: array<Octant>;
@group(0) @binding(2) var<storage, read_write> mean: array<f32>;       // the boxes' mean opacity
@group(0) @binding(3) var density: texture_3d<f32>;
@group(0) @binding(4) var<uniform> layer: LayerUniforms;
@group(0) @binding(5) var<storage, read_write> kappa: array<f32>;      // the boxes' opacity
// Per voxel: the step's starting neutral fraction and the other stars' rates (the sweep); the
// flux reached and the flux unattenuated (the survival's sums).
@group(0) @binding(6) var<storage, read_write> inputs: array<vec2<f32>>;
@group(0) @binding(7) var<storage, read_write> neutral: array<f32>;    // at the step's end
@group(0) @binding(8) var<storage, read_write> mean_neutral: array<f32>; // over the step
@group(0) @binding(9) var<storage, read_write> flux: array<f32>;       // this star's
@group(0) @binding(10) var<storage, read_write> change: array<atomic<u32>>;
@group(0) @binding(11) var emission: texture_storage_3d<rgba16float, write>;

const THIN: f32 = 0.6;
const ROOT_ITERATIONS: i32 = 60;

fn voxel_index(g: vec3<i32>) -> u32 {
    return u32(g.x) + u.size * (u32(g.y) + u.size * u32(g.z));
}

fn voxel_coords(i: u32) -> vec3<i32> {
    return vec3<i32>(vec3<u32>(i % u.size, (i / u.size) % u.size, i / (u.size * u.size)));
}

fn hydrogen_at(g: vec3<i32>) -> f32 {
    return max(textureLoad(density, g, 0).x, 0.0);
}

// `nebula::bake::photoionization::absorbed_per_depth`.
fn absorbed_per_depth(t: f32) -> f32 {
    if t < 1e-3 {
        return 1.0 - t * (0.5 - t * (1.0 / 6.0));
    }
    return (1.0 - exp(-t)) / t;
}

struct Cell {
    hydrogen: f32,
    depth: f32,
    flux: f32,
    others: f32,
}

fn rate(c: Cell, y: f32) -> f32 {
    return c.others + c.flux * absorbed_per_depth(c.depth * y);
}

// `nebula::bake::photoionization::Cell::evolve`: (end, mean) with the rate and electrons held at
// the mean `m`.
fn evolve(c: Cell, start: f32, m: f32) -> vec2<f32> {
    let electrons = c.hydrogen * (1.0 - m);
    let lambda = rate(c, m) + electrons;
    if lambda <= 0.0 {
        return vec2<f32>(start, start);
    }
    let balance = electrons / lambda;
    if u.equilibrium != 0u {
        return vec2<f32>(balance, balance);
    }
    let decay = lambda * u.dt;
    return vec2<f32>(balance + (start - balance) * exp(-decay), balance + (start - balance) * absorbed_per_depth(decay));
}

// `nebula::bake::photoionization::Cell::step`: the Illinois root search on [0, 1].
fn cell_step(c: Cell, start: f32) -> vec2<f32> {
    var a = 0.0;
    var fa = evolve(c, start, 0.0).y;
    if fa <= 0.0 {
        return evolve(c, start, 0.0);
    }
    var b = 1.0;
    var fb = evolve(c, start, 1.0).y - 1.0;
    if fb >= 0.0 {
        return evolve(c, start, 1.0);
    }
    for (var k = 0; k < ROOT_ITERATIONS; k++) {
        let x = b - fb * (b - a) / (fb - fa);
        let fx = evolve(c, start, x).y - x;
        if fx * fb < 0.0 {
            a = b;
            fa = fb;
        } else {
            fa *= 0.5;
        }
        b = x;
        fb = fx;
        if fx == 0.0 || abs(b - a) <= 1e-6 * b + 1e-12 {
            break;
        }
    }
    return evolve(c, start, b);
}

// `nebula::bake::photoionization::interpolate_at_q`: mean opacity and opacity at q, each corner's
// bilinear weight divided by its optical depth where that is over THIN.
fn interpolate_at_q(w: vec4<f32>, mu: vec4<f32>, k: vec4<f32>, r_q: f32) -> vec2<f32> {
    let weights = w / max(mu * r_q, vec4<f32>(THIN));
    let total = weights.x + weights.y + weights.z + weights.w;
    if total > 0.0 {
        return vec2<f32>(dot(weights, mu), dot(weights, k)) / total;
    }
    return vec2<f32>(0.0);
}

// `nebula::bake::photoionization::Octant::sweep`, for one voxel.
fn sweep_voxel(oct: Octant, o: vec3<i32>) {
    var d: vec3<f32>;
    var g: vec3<i32>;
    for (var axis = 0u; axis < 3u; axis++) {
        g[axis] = oct.start[axis] + oct.step[axis] * o[axis];
        d[axis] = abs(f32(g[axis]) - u.star[axis]);
    }
    let i = voxel_index(g);
    let r = length(d);
    let m = dominant_axis(d);
    let dm = d[m];
    let rho = hydrogen_at(g);
    let here = box_index(oct, o);
    var tau_in = 0.0;
    var ds = 1.0;
    var inv = 0.0;
    var at_q = vec2<f32>(0.0);
    let near = dm < 1.0;
    if !near {
        inv = 1.0 / dm;
        let p = (m + 1u) % 3u;
        let q = (m + 2u) % 3u;
        let fp = select(d[p] * inv, 0.0, o[p] == 0 && oct.across[p] != 0u);
        let fq = select(d[q] * inv, 0.0, o[q] == 0 && oct.across[q] != 0u);
        ds = r * inv;
        var w: vec4<f32>;
        var mus: vec4<f32>;
        var ks: vec4<f32>;
        for (var k = 0; k < 4; k++) {
            let ep = k & 1;
            let eq = k >> 1u;
            var n = o;
            n[m] -= 1;
            n[p] -= ep;
            n[q] -= eq;
            let at = box_index(oct, n);
            w[k] = select(1.0 - fp, fp, ep == 1) * select(1.0 - fq, fq, eq == 1);
            mus[k] = mean[at];
            ks[k] = kappa[at];
        }
        at_q = interpolate_at_q(w, mus, ks, r - ds);
        tau_in = (r - ds) * at_q.x + 0.5 * at_q.y * ds;
    }
    let distance = max(r, 0.5);
    let f = u.star.w * exp(-tau_in) / (distance * distance);
    var others = 0.0;
    if u.several != 0u {
        others = inputs[i].y;
    }
    let c = Cell(rho, u.voxel_depth * rho * ds, f, others);
    let result = cell_step(c, inputs[i].x);
    let k_p = u.voxel_depth * rho * result.y;
    kappa[here] = k_p;
    if near {
        mean[here] = k_p;
    } else {
        mean[here] = at_q.x + (0.5 * (k_p + at_q.y) - at_q.x) * inv;
    }
    // How far the neutral hydrogen moved; positive floats order as their bits do.
    atomicMax(&change[0], bitcast<u32>(abs(mean_neutral[i] - result.y) * rho));
    neutral[i] = result.x;
    mean_neutral[i] = result.y;
    flux[i] = f;
}


// `nebula::bake::photoionization::path_across`.
fn path_across(d: vec3<f32>) -> f32 {
    let dm = max(d.x, max(d.y, d.z));
    if dm < 1.0 {
        return 1.0;
    }
    return length(d) / dm;
}

// The start of a time step: the neutral fraction the step starts from (all neutral at first).
// `nebula::bake::photoionization::ionize` swaps its fields for this.
@compute @workgroup_size(64)
fn begin_step(@builtin(global_invocation_id) id: vec3<u32>) {
    let i = id.x + id.y * 65535u * 64u;
    if i >= u.size * u.size * u.size {
        return;
    }
    if u.first != 0u {
        neutral[i] = 1.0;
        mean_neutral[i] = 1.0;
    }
    inputs[i].x = neutral[i];
}

// `nebula::bake::photoionization::other_rates`: this pass's star (not the one about to be swept)
// adds its rate at the current mean neutral fraction.
@compute @workgroup_size(64)
fn other_rates(@builtin(global_invocation_id) id: vec3<u32>) {
    let i = id.x + id.y * 65535u * 64u;
    if i >= u.size * u.size * u.size {
        return;
    }
    let g = voxel_coords(i);
    let d = abs(vec3<f32>(g) - u.star.xyz);
    let depth = u.voxel_depth * hydrogen_at(g) * path_across(d);
    let added = flux[i] * absorbed_per_depth(depth * mean_neutral[i]);
    if u.first != 0u {
        inputs[i].y = added;
    } else {
        inputs[i].y += added;
    }
}

// `nebula::bake::photoionization::survival`'s sums, one star at a time: the flux that reached the
// voxel and the flux that would have.
@compute @workgroup_size(64)
fn survival(@builtin(global_invocation_id) id: vec3<u32>) {
    let i = id.x + id.y * 65535u * 64u;
    if i >= u.size * u.size * u.size {
        return;
    }
    let d = abs(vec3<f32>(voxel_coords(i)) - u.star.xyz);
    let distance = max(length(d), 0.5);
    let sums = vec2<f32>(flux[i], u.star.w / (distance * distance));
    if u.first != 0u {
        inputs[i] = sums;
    } else {
        inputs[i] += sums;
    }
}

// `nebula::bake::photoionization::emit`.
@compute @workgroup_size(4, 4, 4)
fn emit(@builtin(global_invocation_id) id: vec3<u32>) {
    if any(id >= vec3<u32>(u.size)) {
        return;
    }
    let g = vec3<i32>(id);
    let i = voxel_index(g);
    let sums = inputs[i];
    var p = 0.0;
    if sums.y > 0.0 {
        p = min(sums.x / sums.y, 1.0);
    }
    let rho = max(textureLoad(density, g, 0), vec4<f32>(0.0));
    let x = 1.0 - neutral[i];
    let h = rho.x;
    let light = u.hydrogen.xyz * (x * x * h * h * u.hydrogen.w)
        + u.oxygen.xyz * (x * h * rho.y * p)
        + u.sulfur.xyz * (x * h * rho.z * (1.0 - p));
    textureStore(emission, g, vec4<f32>(light, textureLoad(density, g, 0).w));
}

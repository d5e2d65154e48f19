// The sweep's octants and their layer order, shared by bake.wgsl and photoionization.wgsl, which
// it is prepended to (WGSL has no include): `nebula::bake::schedule` lays them out and tests them.
// Each of the two declares the bindings `u` (with `octant_count`), `octants` and `layer`, and
// its own `sweep_voxel`, which the `sweep` kernel below runs.

// Keep in sync with `Octant` in src/params.rs.
struct Octant {
    start: vec4<i32>,
    step: vec4<i32>,
    lens: vec4<u32>,
    across: vec4<u32>,      // per axis: ghost density 0: none, 1: across the star's plane, 2: own first voxel
    shift: vec4<u32>,       // per axis: floor(|offset|) of the first column
    offset: u32,            // where the octant's box starts in `mean`
    _pad0: u32,
    _pad1: u32,
    _pad2: u32,
}

// Keep in sync with `LayerUniforms` in src/params.rs.
struct LayerUniforms {
    layer: u32,
    phase: u32,
    _pad: vec2<u32>,
}

// Where voxel o's value sits in its octant's box, ghosts included.
fn box_index(oct: Octant, o: vec3<i32>) -> u32 {
    let l = oct.lens.xyz + 1u;
    let s = vec3<u32>(o + 1);
    return oct.offset + s.x + l.x * (s.y + l.y * s.z);
}

// The axis along which a voxel at |offset| `d` from the star steps toward it, x before y before
// z on ties, as `nebula::bake::sweep::Octant::voxel` picks it.
fn dominant_axis(d: vec3<f32>) -> u32 {
    if d.x >= d.y && d.x >= d.z {
        return 0u;
    }
    if d.y >= d.z {
        return 1u;
    }
    return 2u;
}

// `nebula::bake::schedule::layer_voxel`: the `t`-th voxel of phase `phase` of layer `l` in an
// octant of lengths `len` and shifts `shift`, or (-1, -1, -1). Phase 1: exactly one axis at l
// (the layer's faces); 2: exactly two (its edges); 3: all three (its corner). An axis is at l
// where its outward index is l - shift.
fn layer_voxel(len: vec3<i32>, shift: vec3<i32>, l: i32, phase: u32, t_in: i32) -> vec3<i32> {
    var t = t_in;
    let at = vec3<i32>(l) - shift;                   // the outward index that puts an axis at l
    let on = (at >= vec3<i32>(0)) & (at < len);        // whether that index exists
    let below = clamp(at, vec3<i32>(0), len);         // how many indices lie below l
    let none = vec3<i32>(-1);
    if phase == 1u {
        for (var axis = 0; axis < 3; axis++) {
            if !on[axis] {
                continue;
            }
            let i = (axis + 1) % 3;
            let j = (axis + 2) % 3;
            let count = below[i] * below[j];
            if t < count {
                var v = vec3<i32>(0);
                v[axis] = at[axis];
                v[i] = t % max(below[i], 1);
                v[j] = t / max(below[i], 1);
                return v;
            }
            t -= count;
        }
        return none;
    }
    if phase == 2u {
        for (var free = 0; free < 3; free++) {
            let i = (free + 1) % 3;
            let j = (free + 2) % 3;
            if !on[i] || !on[j] {
                continue;
            }
            if t < below[free] {
                var v = at;
                v[free] = t;
                return v;
            }
            t -= below[free];
        }
        return none;
    }
    if t == 0 && all(on) {
        return at;
    }
    return none;
}


// `nebula::bake::sweep::Octant::sweep_layer` (in bake.wgsl) or `nebula::bake::photoionization::Octant::sweep`
// (in photoionization.wgsl), one phase of one layer of every octant at a time, in the order of
// `nebula::bake::schedule::layer_voxel`.
@compute @workgroup_size(64)
fn sweep(@builtin(global_invocation_id) id: vec3<u32>) {
    if id.y >= u.octant_count {
        return;
    }
    let oct = octants[id.y];
    let o = layer_voxel(vec3<i32>(oct.lens.xyz), vec3<i32>(oct.shift.xyz), i32(layer.layer), layer.phase, i32(id.x));
    if o.x < 0 {
        return;
    }
    sweep_voxel(oct, o);
}

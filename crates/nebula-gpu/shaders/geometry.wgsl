// Ray geometry that more than one shader needs; prepended to render.wgsl and stars.wgsl (WGSL
// has no include).

// `nebula::grid::geometry::intersect_cube`: (t_near, t_far), or t_near > t_far when the ray misses.
fn intersect_cube(origin: vec3<f32>, dir: vec3<f32>) -> vec2<f32> {
    var t_near = -3.4e38;
    var t_far = 3.4e38;
    for (var axis = 0; axis < 3; axis++) {
        let o = origin[axis];
        let d = dir[axis];
        if d == 0.0 {
            if abs(o) > 1.0 {
                return vec2<f32>(1.0, -1.0);
            }
            continue;
        }
        let a = (-1.0 - o) / d;
        let b = (1.0 - o) / d;
        t_near = max(t_near, min(a, b));
        t_far = min(t_far, max(a, b));
    }
    return vec2<f32>(t_near, t_far);
}

// `nebula::render::sampling::sample_count`: how many k >= 0 have (k + offset) step < length.
fn sample_count(length: f32, step: f32, offset: f32) -> u32 {
    var k = u32(max(ceil(length / step - offset), 0.0));
    while k > 0u && (f32(k - 1u) + offset) * step >= length {
        k -= 1u;
    }
    while (f32(k) + offset) * step < length {
        k += 1u;
    }
    return k;
}

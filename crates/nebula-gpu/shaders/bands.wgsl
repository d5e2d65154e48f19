// An element's band, shared by bake.wgsl (the bake's emission) and render.wgsl (render-time
// fronts), which it is prepended to (WGSL has no include).

// `nebula::params::emission::Ramp::strength_with`: the strength at optical depth `x` of the band
// (a, b) of sharpness `k`, `1 - |u|^k` for a < x < b, else 0, rounded as the CPU rounds it: `u`
// is `(x - centre) * 2 / width`, a sharpness of 2 is `u * u`, and a whole one is
// `nebula::params::emission::whole_power`'s product of squarings. The CPU's fast caster evaluates
// the same bands in `nebula::render::fronts::SampledBands::light_with`, equal to rounding.
fn band_strength(a: f32, b: f32, k: f32, x: f32) -> f32 {
    if !(x > a && x < b) {
        return 0.0;
    }
    let v = (x - (a + (b - a) * 0.5)) * 2.0 / (b - a);
    if k == 2.0 {
        return 1.0 - v * v;
    }
    if fract(k) == 0.0 {
        return 1.0 - whole_power(abs(v), u32(k));
    }
    return 1.0 - pow(abs(v), k);
}

// `nebula::params::emission::whole_power`: `base` to a whole `exponent`, by squarings.
fn whole_power(base_in: f32, exponent_in: u32) -> f32 {
    var base = base_in;
    var exponent = exponent_in;
    var power = 1.0;
    while exponent > 0u {
        if (exponent & 1u) == 1u {
            power *= base;
        }
        base *= base;
        exponent >>= 1u;
    }
    return power;
}

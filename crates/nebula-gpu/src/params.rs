//! Parameter blocks shared with the shaders. Each is `#[repr(C)]` and `Pod`, laid out as the WGSL
//! struct of the same name in `shaders/*.wgsl` (keep in sync; `tests::layouts_match_the_wgsl`
//! parses the shaders and compares every member's offset).

use bytemuck::{Pod, Zeroable};

/// `shaders/generate.wgsl`: `GenerateUniforms`.
#[repr(C)]
#[derive(Debug, Clone, Copy, Pod, Zeroable)]
pub struct GenerateUniforms {
    pub size: u32,
    pub octaves: u32,
    pub base_frequency: f32,
    pub fade_radius: f32,
    pub density_scale: [f32; 4],
    pub gain: f32,
    pub contrast: f32,
    pub coupling: f32,
    pub ridges: f32,
    pub warp: f32,
    pub offset_stride: u32,
    pub _pad0: u32,
    pub _pad1: u32,
}

/// `shaders/bake.wgsl`: `SweepUniforms`.
#[repr(C)]
#[derive(Debug, Clone, Copy, Pod, Zeroable)]
pub struct SweepUniforms {
    /// The star in grid coordinates (xyz) and its reach (w).
    pub star: [f32; 4],
    pub size: u32,
    pub octant_count: u32,
    pub side_counts: [u32; 2],
    /// Per axis and side: start, length, step, 0.
    pub sides: [[i32; 4]; 6],
    pub hydrogen: [f32; 4],
    pub oxygen: [f32; 4],
    pub sulfur: [f32; 4],
    /// (aH, bH, aO, bO), (aS, bS, sharpness, 0).
    pub ramps: [[f32; 4]; 2],
    /// 1 for the first star, whose depths replace the buffer's.
    pub first: u32,
    /// Where kept depths are capped (`nebula::render::fronts::stored_depth_cap`).
    pub depth_cap: f32,
    pub _pad1: u32,
    pub _pad2: u32,
}

/// `shaders/photoionization.wgsl`: `PhysicalUniforms`.
#[repr(C)]
#[derive(Debug, Clone, Copy, Pod, Zeroable)]
pub struct PhysicalUniforms {
    /// The star in grid coordinates (xyz) and its strength (w, `Units::strengths`).
    pub star: [f32; 4],
    pub size: u32,
    pub octant_count: u32,
    pub voxel_depth: f32,
    pub dt: f32,
    /// Colours; the temperature scale of H-alpha in `hydrogen[3]`.
    pub hydrogen: [f32; 4],
    pub oxygen: [f32; 4],
    pub sulfur: [f32; 4],
    pub equilibrium: u32,
    pub several: u32,
    pub first: u32,
    pub _pad: u32,
}

/// `shaders/bake.wgsl`: `Octant`.
#[repr(C)]
#[derive(Debug, Clone, Copy, Pod, Zeroable)]
pub struct Octant {
    pub start: [i32; 4],
    pub step: [i32; 4],
    pub lens: [u32; 4],
    pub across: [u32; 4],
    pub shift: [u32; 4],
    pub offset: u32,
    pub _pad0: u32,
    pub _pad1: u32,
    pub _pad2: u32,
}

/// `shaders/bake.wgsl`: `LayerUniforms`, one per dispatch at a 256-byte stride.
#[repr(C)]
#[derive(Debug, Clone, Copy, Pod, Zeroable)]
pub struct LayerUniforms {
    pub layer: u32,
    pub phase: u32,
    pub _pad: [u32; 2],
}

/// `shaders/render.wgsl`: `RenderUniforms`.
#[repr(C)]
#[derive(Debug, Clone, Copy, Pod, Zeroable)]
pub struct RenderUniforms {
    pub eye: [f32; 4],
    pub forward: [f32; 4],
    pub right: [f32; 4],
    pub up: [f32; 4],
    pub colour: [f32; 4],
    pub width: u32,
    pub height: u32,
    pub step: f32,
    pub alpha: f32,
    pub jitter: u32,
    pub termination: f32,
    pub _pad: [u32; 2],
    /// Render-time detail: amount (0 is off), light norm, opacity norm, texels per cube unit.
    pub detail: [f32; 4],
    /// Render-time fronts: on (1) or off (0), the correlation length, the depth cap, sharpness.
    pub fronts: [f32; 4],
    /// The bands: (aH, bH, aO, bO), (aS, bS, 0, 0).
    pub ramps: [[f32; 4]; 2],
    /// Hydrogen's, oxygen's and sulfur's colours, in xyz.
    pub colours: [[f32; 4]; 3],
    /// `RenderParams::channel_opacity`: the opacity factor of the red, green and blue channels
    /// and of the image's opacity.
    pub channel_opacity: [f32; 4],
}

/// `shaders/tonemap.wgsl`: `ToneUniforms`.
#[repr(C)]
#[derive(Debug, Clone, Copy, Pod, Zeroable)]
pub struct ToneUniforms {
    pub width: u32,
    pub height: u32,
    pub curve: u32,
    pub srgb: u32,
    pub exposure: f32,
    pub _pad0: u32,
    pub _pad1: f32,
    pub _pad2: f32,
    /// The colours of the r, g and b channels, for the `true_colour` pass.
    pub colours: [[f32; 4]; 3],
}

/// `shaders/stars.wgsl`: `StarUniforms`.
#[repr(C)]
#[derive(Debug, Clone, Copy, Pod, Zeroable)]
pub struct StarUniforms {
    pub width: u32,
    pub height: u32,
    pub tiles_x: u32,
    /// How many lines of diffraction spikes `spikes` holds.
    pub spike_count: u32,
    /// The point-spread function's core and halo: alpha, beta, peak per unit light, 0.
    pub core: [f32; 4],
    pub halo: [f32; 4],
    /// `A_λ / A_V` of r, g and b, and 0.
    pub extinction: [f32; 4],
    /// `stars::SPIKE_WIDTH`, `stars::SPIKE_CORE`, 0, 0.
    pub spike_shape: [f32; 4],
    /// The spikes' lines (`stars::spike_lines`): cos, sin, share, 0.
    pub spikes: [[f32; 4]; 4],
}

/// `shaders/stars.wgsl`: `TransmittanceUniforms`.
#[repr(C)]
#[derive(Debug, Clone, Copy, Pod, Zeroable)]
pub struct TransmittanceUniforms {
    pub eye: [f32; 4],
    pub count: u32,
    pub step: f32,
    pub alpha: f32,
    pub _pad: f32,
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::mem::{offset_of, size_of};

    /// (member offsets, size) of the WGSL struct `name` in `source`.
    fn wgsl_layout(source: &str, name: &str) -> (Vec<(String, u32)>, u32) {
        // The WGSL front end lays structs out as the WGSL rules say: offsets and span are there.
        let module = naga::front::wgsl::parse_str(source).expect("the shader parses");
        for (_, ty) in module.types.iter() {
            if ty.name.as_deref() == Some(name)
                && let naga::TypeInner::Struct { members, span } = &ty.inner
            {
                let offsets =
                    members.iter().map(|m| (m.name.clone().unwrap_or_default(), m.offset)).collect();
                return (offsets, *span);
            }
        }
        panic!("no struct {name}");
    }

    macro_rules! check {
        ($source:expr, $ty:ident { $($field:ident),* $(,)? }) => {{
            let (offsets, span) = wgsl_layout($source, stringify!($ty));
            let rust: Vec<(String, u32)> =
                vec![$((stringify!($field).to_string(), offset_of!($ty, $field) as u32)),*];
            assert_eq!(offsets, rust, "member offsets of {}", stringify!($ty));
            assert_eq!(span as usize, size_of::<$ty>(), "size of {}", stringify!($ty));
        }};
    }

    #[test]
    fn layouts_match_the_wgsl() {
        let generate = include_str!("../shaders/generate.wgsl");
        let bake = crate::bake::BAKE_WGSL;
        let render = crate::render::RENDER_WGSL;
        let tonemap = include_str!("../shaders/tonemap.wgsl");
        let stars = crate::render::STARS_WGSL;
        check!(
            stars,
            StarUniforms { width, height, tiles_x, spike_count, core, halo, extinction, spike_shape, spikes }
        );
        check!(stars, TransmittanceUniforms { eye, count, step, alpha, _pad });
        check!(
            generate,
            GenerateUniforms {
                size,
                octaves,
                base_frequency,
                fade_radius,
                density_scale,
                gain,
                contrast,
                coupling,
                ridges,
                warp,
                offset_stride,
                _pad0,
                _pad1
            }
        );
        check!(
            bake,
            SweepUniforms {
                star,
                size,
                octant_count,
                side_counts,
                sides,
                hydrogen,
                oxygen,
                sulfur,
                ramps,
                first,
                depth_cap,
                _pad1,
                _pad2
            }
        );
        check!(bake, Octant { start, step, lens, across, shift, offset, _pad0, _pad1, _pad2 });
        check!(bake, LayerUniforms { layer, phase, _pad });
        let physical = crate::photoionization::PHOTOIONIZATION_WGSL;
        check!(
            physical,
            PhysicalUniforms {
                star,
                size,
                octant_count,
                voxel_depth,
                dt,
                hydrogen,
                oxygen,
                sulfur,
                equilibrium,
                several,
                first,
                _pad
            }
        );
        check!(physical, Octant { start, step, lens, across, shift, offset, _pad0, _pad1, _pad2 });
        check!(
            render,
            RenderUniforms {
                eye,
                forward,
                right,
                up,
                colour,
                width,
                height,
                step,
                alpha,
                jitter,
                termination,
                _pad,
                detail,
                fronts,
                ramps,
                colours,
                channel_opacity
            }
        );
        check!(tonemap, ToneUniforms { width, height, curve, srgb, exposure, _pad0, _pad1, _pad2, colours });
    }
}

//! The emission bake: `shaders/bake.wgsl`, mirroring `nebula::bake::sweep` and
//! `nebula::bake::emit`, in the order `nebula::bake::schedule` lays out and tests.

use nebula::bake::schedule::{self, LayerOctant};
use nebula::bake::sweep::Side;
use nebula::{BakeMethod, EmissionParams, Model, Star};

use crate::params::{LayerUniforms, Octant, SweepUniforms};
use crate::{Gpu, GpuError, GpuVolume, Result, buffer_with};

/// `shaders/bake.wgsl` after the layer order it shares with the physical bake and the band it
/// shares with the ray caster.
pub(crate) const BAKE_WGSL: &str = concat!(
    include_str!("../shaders/layers.wgsl"),
    include_str!("../shaders/bands.wgsl"),
    include_str!("../shaders/bake.wgsl")
);

/// Layer uniforms sit at this stride so that each dispatch can bind its own with a dynamic offset.
pub(crate) const LAYER_STRIDE: u64 = 256;

#[derive(Debug)]
pub(crate) struct Pipelines {
    sweep: wgpu::ComputePipeline,
    sweep_layout: wgpu::BindGroupLayout,
    combine: wgpu::ComputePipeline,
    combine_layout: wgpu::BindGroupLayout,
    emit: wgpu::ComputePipeline,
    emit_layout: wgpu::BindGroupLayout,
    keep_depths: wgpu::ComputePipeline,
    keep_depths_layout: wgpu::BindGroupLayout,
}

pub(crate) fn entry(binding: u32, ty: wgpu::BindingType) -> wgpu::BindGroupLayoutEntry {
    wgpu::BindGroupLayoutEntry { binding, visibility: wgpu::ShaderStages::COMPUTE, ty, count: None }
}

pub(crate) fn uniform(dynamic: bool) -> wgpu::BindingType {
    wgpu::BindingType::Buffer {
        ty: wgpu::BufferBindingType::Uniform,
        has_dynamic_offset: dynamic,
        min_binding_size: None,
    }
}

pub(crate) fn storage(read_only: bool) -> wgpu::BindingType {
    wgpu::BindingType::Buffer {
        ty: wgpu::BufferBindingType::Storage { read_only },
        has_dynamic_offset: false,
        min_binding_size: None,
    }
}

pub(crate) const DENSITY: wgpu::BindingType = wgpu::BindingType::Texture {
    sample_type: wgpu::TextureSampleType::Float { filterable: true },
    view_dimension: wgpu::TextureViewDimension::D3,
    multisampled: false,
};

impl Pipelines {
    pub(crate) fn new(device: &wgpu::Device) -> Self {
        let module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some("bake.wgsl"),
            source: wgpu::ShaderSource::Wgsl(BAKE_WGSL.into()),
        });
        let make = |label: &str, entries: &[wgpu::BindGroupLayoutEntry]| {
            compute_pipeline(device, &module, label, entries)
        };
        let (sweep, sweep_layout) = make(
            "sweep",
            &[
                entry(0, uniform(false)),
                entry(1, storage(true)),
                entry(2, storage(false)),
                entry(3, DENSITY),
                entry(4, uniform(true)),
            ],
        );
        let write = wgpu::BindingType::StorageTexture {
            access: wgpu::StorageTextureAccess::WriteOnly,
            format: wgpu::TextureFormat::Rgba16Float,
            view_dimension: wgpu::TextureViewDimension::D3,
        };
        let (combine, combine_layout) = make(
            "combine",
            &[
                entry(0, uniform(false)),
                entry(1, storage(true)),
                entry(2, storage(false)),
                entry(6, storage(false)),
            ],
        );
        let (emit, emit_layout) = make(
            "emit",
            &[entry(0, uniform(false)), entry(3, DENSITY), entry(5, write), entry(6, storage(false))],
        );
        let (keep_depths, keep_depths_layout) =
            make("keep_depths", &[entry(0, uniform(false)), entry(6, storage(false)), entry(7, write)]);
        Pipelines {
            sweep,
            sweep_layout,
            combine,
            combine_layout,
            emit,
            emit_layout,
            keep_depths,
            keep_depths_layout,
        }
    }
}

/// The compute pipeline of entry point `label` with a bind group layout of `entries`, and that
/// layout (explicit, for the dynamic offsets of the layer uniforms).
pub(crate) fn compute_pipeline(
    device: &wgpu::Device,
    module: &wgpu::ShaderModule,
    label: &str,
    entries: &[wgpu::BindGroupLayoutEntry],
) -> (wgpu::ComputePipeline, wgpu::BindGroupLayout) {
    let layout =
        device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor { label: Some(label), entries });
    let pipeline_layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
        label: Some(label),
        bind_group_layouts: &[Some(&layout)],
        immediate_size: 0,
    });
    let pipeline = device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
        label: Some(label),
        layout: Some(&pipeline_layout),
        module,
        entry_point: Some(label),
        compilation_options: Default::default(),
        cache: None,
    });
    (pipeline, layout)
}

/// The shader's view of one octant.
pub(crate) fn octant_uniforms(octant: &LayerOctant) -> Octant {
    let [x, y, z] = octant.sides;
    let ghosts = octant.ghosts.map(|g| g as u32);
    Octant {
        start: [x.start as i32, y.start as i32, z.start as i32, 0],
        step: [x.step as i32, y.step as i32, z.step as i32, 0],
        lens: [x.len as u32, y.len as u32, z.len as u32, 0],
        across: [ghosts[0], ghosts[1], ghosts[2], 0],
        shift: [octant.shift[0], octant.shift[1], octant.shift[2], 0],
        offset: octant.offset,
        _pad0: 0,
        _pad1: 0,
        _pad2: 0,
    }
}

fn side_vec(side: Side) -> [i32; 4] {
    [side.start as i32, side.len as i32, side.step as i32, 0]
}

/// One star's sweep, laid out: its uniforms, octants and dispatches.
struct StarSweep {
    uniforms: SweepUniforms,
    octants: Vec<Octant>,
    dispatches: Vec<(u32, u32, u32)>,
    mean_bytes: u64,
}

impl StarSweep {
    fn new(n: usize, star: Star, first: bool, params: &EmissionParams) -> Result<Self> {
        let (grid_star, axes, layer_octants) = schedule::octants(n, star.position)?;
        let octants: Vec<Octant> = layer_octants.iter().map(octant_uniforms).collect();
        let mean_bytes = layer_octants.iter().map(LayerOctant::box_len).sum::<u64>() * 4;
        let mut sides = [[0i32; 4]; 6];
        for (axis, list) in axes.iter().enumerate() {
            for (k, side) in list.iter().enumerate() {
                sides[axis * 2 + k] = side_vec(*side);
            }
        }
        let [hydrogen, oxygen, sulfur] = params.element_colours().map(|c| [c.x, c.y, c.z, 0.0]);
        let uniforms = SweepUniforms {
            star: [grid_star.x, grid_star.y, grid_star.z, star.reach],
            size: n as u32,
            octant_count: octants.len() as u32,
            side_counts: [axes[0].len() as u32, axes[1].len() as u32],
            sides,
            hydrogen,
            oxygen,
            sulfur,
            ramps: [
                [params.hydrogen.a, params.hydrogen.b, params.oxygen.a, params.oxygen.b],
                [params.sulfur.a, params.sulfur.b, params.sharpness, 0.0],
            ],
            first: u32::from(first),
            depth_cap: nebula::render::fronts::stored_depth_cap(&nebula::bake::Bands::of(params)),
            _pad1: 0,
            _pad2: 0,
        };
        Ok(StarSweep { uniforms, octants, dispatches: schedule::dispatches(&layer_octants), mean_bytes })
    }
}

/// One dynamic-offset block of layer uniforms per dispatch.
pub(crate) fn layer_data(dispatches: &[(u32, u32, u32)]) -> Vec<u8> {
    let mut data = vec![0u8; dispatches.len().max(1) * LAYER_STRIDE as usize];
    for (k, &(layer, phase, _)) in dispatches.iter().enumerate() {
        let at = k * LAYER_STRIDE as usize;
        let block = LayerUniforms { layer, phase, _pad: [0; 2] };
        data[at..at + std::mem::size_of::<LayerUniforms>()].copy_from_slice(bytemuck::bytes_of(&block));
    }
    data
}

impl Gpu {
    /// Bakes the emission volume from a density volume on the GPU, like `nebula::bake` with the
    /// `sweep` method: one sweep per star, each folded into the smallest scaled depth, then the
    /// bands.
    ///
    /// With `model = physical`, the physical model's bake instead (`bake_physical`).
    pub fn bake(&self, density: &GpuVolume, params: &EmissionParams) -> Result<GpuVolume> {
        if params.model == Model::Physical {
            return self.bake_physical(density, params);
        }
        self.bake_inner(density, params, false).map(|(emission, _)| emission)
    }

    /// [`Gpu::bake`], also keeping what render-time fronts need: like
    /// `nebula::bake::bake_keeping_depths` and `RenderVolume::with_fronts`, the smallest scaled
    /// depths (capped where nothing glows, in the red channel) in a volume of their own: the
    /// emission and the depths.
    pub fn bake_keeping_depths(
        &self,
        density: &GpuVolume,
        params: &EmissionParams,
    ) -> Result<(GpuVolume, GpuVolume)> {
        if params.model == Model::Physical {
            return Err(GpuError::Unsupported(
                "the physical model bakes an emission volume: it has no render-time fronts".into(),
            ));
        }
        let (emission, depths) = self.bake_inner(density, params, true)?;
        Ok((emission, depths.expect("asked for")))
    }

    fn bake_inner(
        &self,
        density: &GpuVolume,
        params: &EmissionParams,
        keep_depths: bool,
    ) -> Result<(GpuVolume, Option<GpuVolume>)> {
        self.checked(|| {
            params.validate()?;
            if params.method != BakeMethod::Sweep {
                return Err(GpuError::Unsupported(format!(
                    "the GPU bakes with the sweep only, not `{}`",
                    params.method.name()
                )));
            }
            let n = density.size as usize;
            let sweeps = params
                .stars
                .iter()
                .enumerate()
                .map(|(k, &star)| StarSweep::new(n, star, k == 0, params))
                .collect::<Result<Vec<_>>>()?;
            let mean_bytes = sweeps.iter().map(|s| s.mean_bytes).max().unwrap_or(0);
            let depth_bytes = (n as u64).pow(3) * 4;
            let limits = self.device.limits();
            for (what, bytes) in [("the sweep", mean_bytes), ("the optical depths", depth_bytes)] {
                if bytes > limits.max_storage_buffer_binding_size || bytes > limits.max_buffer_size {
                    return Err(GpuError::TooLarge(format!(
                        "{what} needs a {bytes}-byte buffer; this device binds at most {}",
                        limits.max_storage_buffer_binding_size
                    )));
                }
            }

            let d = &self.device;
            use wgpu::BufferUsages as U;
            let storage_buffer = |label, size: u64| {
                d.create_buffer(&wgpu::BufferDescriptor {
                    label: Some(label),
                    size: size.max(4),
                    // Cleared (a copy into it) between stars.
                    usage: U::STORAGE | U::COPY_DST,
                    mapped_at_creation: false,
                })
            };
            // Shared by the stars in turn: the passes run in order, each on a cleared buffer.
            let mean = storage_buffer("mean opacity", mean_bytes);
            let depths = storage_buffer("optical depths", depth_bytes);
            let emission = self.volume(n as u32, "emission")?;
            let group = |layout: &wgpu::BindGroupLayout, entries: &[wgpu::BindGroupEntry<'_>]| {
                d.create_bind_group(&wgpu::BindGroupDescriptor { label: None, layout, entries })
            };
            let density_view = wgpu::BindingResource::TextureView(&density.view);

            let mut encoder =
                d.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("bake") });
            let groups = (n as u32).div_ceil(4);
            let mut last_uniform = None;
            for sweep in &sweeps {
                let uniform =
                    buffer_with(d, "sweep uniforms", bytemuck::bytes_of(&sweep.uniforms), U::UNIFORM);
                let octants = buffer_with(d, "octants", bytemuck::cast_slice(&sweep.octants), U::STORAGE);
                let layers = buffer_with(d, "layers", &layer_data(&sweep.dispatches), U::UNIFORM);
                let sweep_group = group(
                    &self.bake.sweep_layout,
                    &[
                        wgpu::BindGroupEntry { binding: 0, resource: uniform.as_entire_binding() },
                        wgpu::BindGroupEntry { binding: 1, resource: octants.as_entire_binding() },
                        wgpu::BindGroupEntry { binding: 2, resource: mean.as_entire_binding() },
                        wgpu::BindGroupEntry { binding: 3, resource: density_view.clone() },
                        wgpu::BindGroupEntry {
                            binding: 4,
                            resource: wgpu::BindingResource::Buffer(wgpu::BufferBinding {
                                buffer: &layers,
                                offset: 0,
                                size: wgpu::BufferSize::new(std::mem::size_of::<LayerUniforms>() as u64),
                            }),
                        },
                    ],
                );
                let combine_group = group(
                    &self.bake.combine_layout,
                    &[
                        wgpu::BindGroupEntry { binding: 0, resource: uniform.as_entire_binding() },
                        wgpu::BindGroupEntry { binding: 1, resource: octants.as_entire_binding() },
                        wgpu::BindGroupEntry { binding: 2, resource: mean.as_entire_binding() },
                        wgpu::BindGroupEntry { binding: 6, resource: depths.as_entire_binding() },
                    ],
                );
                // The boxes' ghost layers are read as zero where no voxel writes them.
                encoder.clear_buffer(&mean, 0, None);
                let mut pass = encoder.begin_compute_pass(&wgpu::ComputePassDescriptor::default());
                pass.set_pipeline(&self.bake.sweep);
                for (k, &(_, _, threads)) in sweep.dispatches.iter().enumerate() {
                    pass.set_bind_group(0, &sweep_group, &[(k as u64 * LAYER_STRIDE) as u32]);
                    pass.dispatch_workgroups(threads.div_ceil(64), sweep.octants.len() as u32, 1);
                }
                pass.set_pipeline(&self.bake.combine);
                pass.set_bind_group(0, &combine_group, &[]);
                pass.dispatch_workgroups(groups, groups, groups);
                drop(pass);
                last_uniform = Some(uniform);
            }
            let uniform = last_uniform.expect("validated: at least one star");
            let emit_group = group(
                &self.bake.emit_layout,
                &[
                    wgpu::BindGroupEntry { binding: 0, resource: uniform.as_entire_binding() },
                    wgpu::BindGroupEntry { binding: 3, resource: density_view.clone() },
                    wgpu::BindGroupEntry {
                        binding: 5,
                        resource: wgpu::BindingResource::TextureView(&emission.view),
                    },
                    wgpu::BindGroupEntry { binding: 6, resource: depths.as_entire_binding() },
                ],
            );
            let kept = if keep_depths {
                let kept = self.volume(n as u32, "kept depths")?;
                let keep_group = group(
                    &self.bake.keep_depths_layout,
                    &[
                        wgpu::BindGroupEntry { binding: 0, resource: uniform.as_entire_binding() },
                        wgpu::BindGroupEntry { binding: 6, resource: depths.as_entire_binding() },
                        wgpu::BindGroupEntry {
                            binding: 7,
                            resource: wgpu::BindingResource::TextureView(&kept.view),
                        },
                    ],
                );
                Some((kept, keep_group))
            } else {
                None
            };
            {
                let mut pass = encoder.begin_compute_pass(&wgpu::ComputePassDescriptor::default());
                pass.set_pipeline(&self.bake.emit);
                pass.set_bind_group(0, &emit_group, &[]);
                pass.dispatch_workgroups(groups, groups, groups);
                if let Some((_, keep_group)) = &kept {
                    pass.set_pipeline(&self.bake.keep_depths);
                    pass.set_bind_group(0, keep_group, &[]);
                    pass.dispatch_workgroups(groups, groups, groups);
                }
            }
            self.queue.submit([encoder.finish()]);
            Ok((emission, kept.map(|(kept, _)| kept)))
        })
    }
}

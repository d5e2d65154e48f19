//! Gas generation: `shaders/generate.wgsl`, mirroring `nebula::gas::generate_reference` (and its
//! warp).

use nebula::GasParams;
use nebula::gas::noise::{Fbm, octave_count};
use nebula::gas::{WARP_OCTAVES, channel_seed, warp_fields};

use crate::params::GenerateUniforms;
use crate::{Gpu, GpuVolume, Result, buffer_with, pipeline};

#[derive(Debug)]
pub(crate) struct Pipelines {
    ranges: wgpu::ComputePipeline,
    store: wgpu::ComputePipeline,
}

impl Pipelines {
    pub(crate) fn new(device: &wgpu::Device) -> Self {
        let module = device.create_shader_module(wgpu::include_wgsl!("../shaders/generate.wgsl"));
        Pipelines { ranges: pipeline(device, &module, "ranges"), store: pipeline(device, &module, "store") }
    }
}

impl Gpu {
    /// Generates the gas densities, like `nebula::generate`.
    pub fn generate(&self, params: &GasParams) -> Result<GpuVolume> {
        self.checked(|| {
            params.validate()?;
            let n = params.size as u32;
            let octaves = octave_count(params.size, params.base_frequency);
            // The four channels, then the warp's three displacement fields.
            let mut fields: Vec<Fbm> =
                (0..4).map(|c| Fbm::new(channel_seed(params.seed, c), octaves)).collect();
            fields.extend(warp_fields(params));
            let perm: Vec<u32> = fields
                .iter()
                .flat_map(|f| f.noise().permutation_doubled().iter().map(|&p| u32::from(p)))
                .collect();
            // Each field's offsets, padded to one stride.
            let stride = octaves.max(WARP_OCTAVES);
            let offsets: Vec<[f32; 4]> = fields
                .iter()
                .flat_map(|f| {
                    let mut own: Vec<[f32; 4]> =
                        f.offsets().iter().map(|o| [o[0], o[1], o[2], 0.0]).collect();
                    own.resize(stride, [0.0; 4]);
                    own
                })
                .collect();
            let uniforms = GenerateUniforms {
                size: n,
                octaves: octaves as u32,
                base_frequency: params.base_frequency,
                fade_radius: params.fade_radius,
                density_scale: params.density_scale,
                gain: params.gain,
                contrast: params.contrast,
                coupling: params.coupling,
                ridges: params.ridges,
                warp: params.warp,
                offset_stride: stride as u32,
                _pad0: 0,
                _pad1: 0,
            };
            let keys: [u32; 8] = std::array::from_fn(|i| if i % 2 == 0 { u32::MAX } else { 0 });

            let d = &self.device;
            use wgpu::BufferUsages as U;
            let uniform = buffer_with(d, "generate uniforms", bytemuck::bytes_of(&uniforms), U::UNIFORM);
            let perm = buffer_with(d, "permutations", bytemuck::cast_slice(&perm), U::STORAGE);
            let offsets = buffer_with(d, "octave offsets", bytemuck::cast_slice(&offsets), U::STORAGE);
            let keys = buffer_with(d, "channel ranges", bytemuck::cast_slice(&keys), U::STORAGE);
            let density = self.volume(n, "density")?;

            let entries = [
                wgpu::BindGroupEntry { binding: 0, resource: uniform.as_entire_binding() },
                wgpu::BindGroupEntry { binding: 1, resource: perm.as_entire_binding() },
                wgpu::BindGroupEntry { binding: 2, resource: offsets.as_entire_binding() },
                wgpu::BindGroupEntry { binding: 3, resource: keys.as_entire_binding() },
                wgpu::BindGroupEntry {
                    binding: 4,
                    resource: wgpu::BindingResource::TextureView(&density.view),
                },
            ];
            let group = |pipeline: &wgpu::ComputePipeline, count: usize| {
                d.create_bind_group(&wgpu::BindGroupDescriptor {
                    label: None,
                    layout: &pipeline.get_bind_group_layout(0),
                    entries: &entries[..count],
                })
            };
            let ranges_group = group(&self.generate.ranges, 4);
            let store_group = group(&self.generate.store, 5);
            let groups = n.div_ceil(4);
            let mut encoder =
                d.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("generate") });
            {
                let mut pass = encoder.begin_compute_pass(&wgpu::ComputePassDescriptor::default());
                pass.set_pipeline(&self.generate.ranges);
                pass.set_bind_group(0, &ranges_group, &[]);
                pass.dispatch_workgroups(groups, groups, groups);
                pass.set_pipeline(&self.generate.store);
                pass.set_bind_group(0, &store_group, &[]);
                pass.dispatch_workgroups(groups, groups, groups);
            }
            self.queue.submit([encoder.finish()]);
            Ok(density)
        })
    }
}

//! The physical model's bake: `shaders/photoionization.wgsl`, mirroring
//! `nebula::bake::photoionization` in the layer order of `nebula::bake::schedule`.

use nebula::EmissionParams;
use nebula::bake::photoionization::{ITERATION_CAP, TOLERANCE, Units, temperature_scale};
use nebula::bake::schedule::{self, LayerOctant};

use crate::bake::{
    DENSITY, LAYER_STRIDE, compute_pipeline, entry, layer_data, octant_uniforms, storage, uniform,
};
use crate::params::{Octant, PhysicalUniforms};
use crate::{Gpu, GpuError, GpuVolume, Result, buffer_with};

/// `shaders/photoionization.wgsl` after the layer order it shares with the thesis's bake.
pub(crate) const PHOTOIONIZATION_WGSL: &str =
    concat!(include_str!("../shaders/layers.wgsl"), include_str!("../shaders/photoionization.wgsl"));

#[derive(Debug)]
pub(crate) struct Pipelines {
    sweep: (wgpu::ComputePipeline, wgpu::BindGroupLayout),
    begin_step: (wgpu::ComputePipeline, wgpu::BindGroupLayout),
    other_rates: (wgpu::ComputePipeline, wgpu::BindGroupLayout),
    survival: (wgpu::ComputePipeline, wgpu::BindGroupLayout),
    emit: (wgpu::ComputePipeline, wgpu::BindGroupLayout),
}

impl Pipelines {
    pub(crate) fn new(device: &wgpu::Device) -> Self {
        let module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some("photoionization.wgsl"),
            source: wgpu::ShaderSource::Wgsl(PHOTOIONIZATION_WGSL.into()),
        });
        let make = |label: &str, entries: &[wgpu::BindGroupLayoutEntry]| {
            compute_pipeline(device, &module, label, entries)
        };
        let rw = || storage(false);
        let write = wgpu::BindingType::StorageTexture {
            access: wgpu::StorageTextureAccess::WriteOnly,
            format: wgpu::TextureFormat::Rgba16Float,
            view_dimension: wgpu::TextureViewDimension::D3,
        };
        Pipelines {
            sweep: make(
                "sweep",
                &[
                    entry(0, uniform(false)),
                    entry(1, storage(true)),
                    entry(2, rw()),
                    entry(3, DENSITY),
                    entry(4, uniform(true)),
                    entry(5, rw()),
                    entry(6, rw()),
                    entry(7, rw()),
                    entry(8, rw()),
                    entry(9, rw()),
                    entry(10, rw()),
                ],
            ),
            begin_step: make(
                "begin_step",
                &[entry(0, uniform(false)), entry(6, rw()), entry(7, rw()), entry(8, rw())],
            ),
            other_rates: make(
                "other_rates",
                &[
                    entry(0, uniform(false)),
                    entry(3, DENSITY),
                    entry(6, rw()),
                    entry(8, rw()),
                    entry(9, rw()),
                ],
            ),
            survival: make("survival", &[entry(0, uniform(false)), entry(6, rw()), entry(9, rw())]),
            emit: make(
                "emit",
                &[
                    entry(0, uniform(false)),
                    entry(3, DENSITY),
                    entry(6, rw()),
                    entry(7, rw()),
                    entry(11, write),
                ],
            ),
        }
    }
}

/// One star's sweep, laid out.
struct StarSweep {
    star: [f32; 4],
    octants: Vec<Octant>,
    dispatches: Vec<(u32, u32, u32)>,
    box_bytes: u64,
}

impl Gpu {
    /// Bakes the emission volume by the physical model, like `nebula::bake::photoionization::bake`:
    /// per time step (one at equilibrium) each star swept in turn, the others' rates held, until
    /// no voxel's mean neutral fraction moves; then the survival of the flux and the lines.
    pub(crate) fn bake_physical(&self, density: &GpuVolume, params: &EmissionParams) -> Result<GpuVolume> {
        self.checked(|| {
            params.validate()?;
            let n = density.size as usize;
            let units = Units::new(&params.physical, params.stars.len(), n)?;
            let (steps, dt) = units.steps();
            let sweeps = params
                .stars
                .iter()
                .zip(&units.strengths)
                .map(|(star, &strength)| {
                    let (grid_star, _, layer_octants) = schedule::octants(n, star.position)?;
                    Ok(StarSweep {
                        star: [grid_star.x, grid_star.y, grid_star.z, strength],
                        octants: layer_octants.iter().map(octant_uniforms).collect(),
                        dispatches: schedule::dispatches(&layer_octants),
                        box_bytes: layer_octants.iter().map(LayerOctant::box_len).sum::<u64>() * 4,
                    })
                })
                .collect::<Result<Vec<_>>>()?;
            let box_bytes = sweeps.iter().map(|s| s.box_bytes).max().unwrap_or(0);
            let voxels = (n as u64).pow(3);
            let limits = self.device.limits();
            for (what, bytes) in [("the sweep", box_bytes), ("the step's inputs", voxels * 8)] {
                if bytes > limits.max_storage_buffer_binding_size || bytes > limits.max_buffer_size {
                    return Err(GpuError::TooLarge(format!(
                        "{what} needs a {bytes}-byte buffer; this device binds at most {}",
                        limits.max_storage_buffer_binding_size
                    )));
                }
            }
            let d = &self.device;
            use wgpu::BufferUsages as U;
            let buffer = |label, size: u64| {
                d.create_buffer(&wgpu::BufferDescriptor {
                    label: Some(label),
                    size: size.max(4),
                    usage: U::STORAGE | U::COPY_DST | U::COPY_SRC,
                    mapped_at_creation: false,
                })
            };
            let mean = buffer("mean opacity", box_bytes);
            let kappa = buffer("opacity", box_bytes);
            let inputs = buffer("step inputs", voxels * 8);
            let neutral = buffer("neutral fraction", voxels * 4);
            let mean_neutral = buffer("mean neutral fraction", voxels * 4);
            let fluxes: Vec<wgpu::Buffer> = sweeps.iter().map(|_| buffer("flux", voxels * 4)).collect();
            let change = buffer("change", 4);
            let readback = d.create_buffer(&wgpu::BufferDescriptor {
                label: Some("change readback"),
                size: 4,
                usage: U::COPY_DST | U::MAP_READ,
                mapped_at_creation: false,
            });
            let emission = self.volume(n as u32, "emission")?;

            let colours = params.element_colours();
            let uniforms = |star: [f32; 4], first: bool| {
                PhysicalUniforms {
                    star,
                    size: n as u32,
                    octant_count: 0,
                    voxel_depth: units.voxel_depth,
                    dt: if dt.is_finite() { dt } else { 0.0 },
                    hydrogen: [colours[0].x, colours[0].y, colours[0].z, temperature_scale(&params.physical)],
                    oxygen: [colours[1].x, colours[1].y, colours[1].z, 0.0],
                    sulfur: [colours[2].x, colours[2].y, colours[2].z, 0.0],
                    equilibrium: u32::from(!dt.is_finite()),
                    several: u32::from(sweeps.len() > 1),
                    first: u32::from(first),
                    _pad: 0,
                }
            };
            let uniform_buffer =
                |block: &PhysicalUniforms| buffer_with(d, "physical uniforms", bytemuck::bytes_of(block), U::UNIFORM);
            let bind = |layout: &wgpu::BindGroupLayout, entries: &[(u32, wgpu::BindingResource<'_>)]| {
                let entries: Vec<wgpu::BindGroupEntry<'_>> = entries
                    .iter()
                    .map(|(binding, resource)| wgpu::BindGroupEntry { binding: *binding, resource: resource.clone() })
                    .collect();
                d.create_bind_group(&wgpu::BindGroupDescriptor { label: None, layout, entries: &entries })
            };
            let density_view = wgpu::BindingResource::TextureView(&density.view);
            // Per-voxel passes run over x = 64-thread groups, wrapped into y past the dispatch limit.
            let groups = voxels.div_ceil(64) as u32;
            let linear = (groups.min(65535), groups.div_ceil(65535));
            let run_linear = |encoder: &mut wgpu::CommandEncoder,
                              (pipeline, layout): &(wgpu::ComputePipeline, wgpu::BindGroupLayout),
                              entries: &[(u32, wgpu::BindingResource<'_>)]| {
                let group = bind(layout, entries);
                let mut pass = encoder.begin_compute_pass(&wgpu::ComputePassDescriptor::default());
                pass.set_pipeline(pipeline);
                pass.set_bind_group(0, &group, &[]);
                pass.dispatch_workgroups(linear.0, linear.1, 1);
            };

            // Per star: its uniforms for the sweep (with its octant count), its octants and layers.
            let star_data: Vec<(wgpu::Buffer, wgpu::Buffer, wgpu::Buffer)> = sweeps
                .iter()
                .map(|s| {
                    let block = PhysicalUniforms { octant_count: s.octants.len() as u32, ..uniforms(s.star, false) };
                    (
                        uniform_buffer(&block),
                        buffer_with(d, "octants", bytemuck::cast_slice(&s.octants), U::STORAGE),
                        buffer_with(d, "layers", &layer_data(&s.dispatches), U::UNIFORM),
                    )
                })
                .collect();
            let first_of = |star: [f32; 4], first: bool| uniform_buffer(&uniforms(star, first));

            for step in 0..steps {
                let mut encoder = d.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("step") });
                let begin = first_of(sweeps[0].star, step == 0);
                run_linear(
                    &mut encoder,
                    &self.photoionization.begin_step,
                    &[
                        (0, begin.as_entire_binding()),
                        (6, inputs.as_entire_binding()),
                        (7, neutral.as_entire_binding()),
                        (8, mean_neutral.as_entire_binding()),
                    ],
                );
                let mut rounds = 0;
                loop {
                    rounds += 1;
                    encoder.clear_buffer(&change, 0, None);
                    for (s, sweep) in sweeps.iter().enumerate() {
                        let mut first = true;
                        for (t, other) in sweeps.iter().enumerate().filter(|&(t, _)| t != s) {
                            let block = first_of(other.star, first);
                            first = false;
                            run_linear(
                                &mut encoder,
                                &self.photoionization.other_rates,
                                &[
                                    (0, block.as_entire_binding()),
                                    (3, density_view.clone()),
                                    (6, inputs.as_entire_binding()),
                                    (8, mean_neutral.as_entire_binding()),
                                    (9, fluxes[t].as_entire_binding()),
                                ],
                            );
                        }
                        let (block, octants, layers) = &star_data[s];
                        let group = bind(
                            &self.photoionization.sweep.1,
                            &[
                                (0, block.as_entire_binding()),
                                (1, octants.as_entire_binding()),
                                (2, mean.as_entire_binding()),
                                (3, density_view.clone()),
                                (
                                    4,
                                    wgpu::BindingResource::Buffer(wgpu::BufferBinding {
                                        buffer: layers,
                                        offset: 0,
                                        size: wgpu::BufferSize::new(std::mem::size_of::<crate::params::LayerUniforms>() as u64),
                                    }),
                                ),
                                (5, kappa.as_entire_binding()),
                                (6, inputs.as_entire_binding()),
                                (7, neutral.as_entire_binding()),
                                (8, mean_neutral.as_entire_binding()),
                                (9, fluxes[s].as_entire_binding()),
                                (10, change.as_entire_binding()),
                            ],
                        );
                        // The boxes' ghost layers are read as zero where no voxel writes them.
                        encoder.clear_buffer(&mean, 0, None);
                        encoder.clear_buffer(&kappa, 0, None);
                        let mut pass = encoder.begin_compute_pass(&wgpu::ComputePassDescriptor::default());
                        pass.set_pipeline(&self.photoionization.sweep.0);
                        for (k, &(_, _, threads)) in sweep.dispatches.iter().enumerate() {
                            pass.set_bind_group(0, &group, &[(k as u64 * LAYER_STRIDE) as u32]);
                            pass.dispatch_workgroups(threads.div_ceil(64), sweep.octants.len() as u32, 1);
                        }
                    }
                    if sweeps.len() == 1 {
                        break;
                    }
                    encoder.copy_buffer_to_buffer(&change, 0, &readback, 0, 4);
                    self.queue.submit([std::mem::replace(
                        &mut encoder,
                        d.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("round") }),
                    )
                    .finish()]);
                    let moved = self.read_buffer(&readback, |data| f32::from_bits(bytemuck::pod_read_unaligned(data)))?;
                    if moved < TOLERANCE {
                        break;
                    }
                    if rounds == ITERATION_CAP {
                        return Err(GpuError::Unsupported(format!(
                            "the stars' ionized regions did not converge within {ITERATION_CAP} rounds of sweeps"
                        )));
                    }
                }
                self.queue.submit([encoder.finish()]);
            }

            let mut encoder = d.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("lines") });
            for (s, sweep) in sweeps.iter().enumerate() {
                let block = first_of(sweep.star, s == 0);
                run_linear(
                    &mut encoder,
                    &self.photoionization.survival,
                    &[(0, block.as_entire_binding()), (6, inputs.as_entire_binding()), (9, fluxes[s].as_entire_binding())],
                );
            }
            let block = first_of(sweeps[0].star, false);
            let group = bind(
                &self.photoionization.emit.1,
                &[
                    (0, block.as_entire_binding()),
                    (3, density_view.clone()),
                    (6, inputs.as_entire_binding()),
                    (7, neutral.as_entire_binding()),
                    (11, wgpu::BindingResource::TextureView(&emission.view)),
                ],
            );
            {
                let mut pass = encoder.begin_compute_pass(&wgpu::ComputePassDescriptor::default());
                pass.set_pipeline(&self.photoionization.emit.0);
                pass.set_bind_group(0, &group, &[]);
                let g = (n as u32).div_ceil(4);
                pass.dispatch_workgroups(g, g, g);
            }
            self.queue.submit([encoder.finish()]);
            Ok(emission)
        })
    }
}

//! Ray casting: `shaders/render.wgsl`, mirroring `nebula::render::fast::cast`; and
//! `shaders/tonemap.wgsl`, mirroring `nebula::tonemap::tone_pixel`, for the viewer's display.

use nebula::params::colour::LineColours;
use nebula::params::extinction::{DISPLAY_NM, channel_extinction};
use nebula::render::Blend;
use nebula::render::camera::RayGenerator;
use nebula::render::detail::{DetailField, Modulation};
use nebula::render::fast::TERMINATION;
use nebula::render::stars::{self, Splat};
use nebula::{Camera, Image, RenderParams, ToneMap, ToneParams};

use crate::params::{RenderUniforms, StarUniforms, ToneUniforms, TransmittanceUniforms};
use crate::{Gpu, GpuError, GpuVolume, Light, Result, buffer_with, pipeline};

/// The ray caster's shader, after the geometry it shares with the stars and the band it shares
/// with the bake.
pub(crate) const RENDER_WGSL: &str = concat!(
    include_str!("../shaders/geometry.wgsl"),
    include_str!("../shaders/bands.wgsl"),
    include_str!("../shaders/render.wgsl")
);
/// The stars' shader, after the same geometry.
pub(crate) const STARS_WGSL: &str =
    concat!(include_str!("../shaders/geometry.wgsl"), include_str!("../shaders/stars.wgsl"));

#[derive(Debug)]
pub(crate) struct Pipelines {
    cast: wgpu::ComputePipeline,
    stars: wgpu::ComputePipeline,
    transmittance: wgpu::ComputePipeline,
    tone: wgpu::ComputePipeline,
    true_colour: wgpu::ComputePipeline,
    sampler: wgpu::Sampler,
    /// `nebula::render::detail::DetailField`'s texels, uploaded once.
    detail: wgpu::Buffer,
}

impl Pipelines {
    pub(crate) fn new(device: &wgpu::Device) -> Self {
        let cast = device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some("render.wgsl"),
            source: wgpu::ShaderSource::Wgsl(RENDER_WGSL.into()),
        });
        let tone = device.create_shader_module(wgpu::include_wgsl!("../shaders/tonemap.wgsl"));
        let stars = device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some("stars.wgsl"),
            source: wgpu::ShaderSource::Wgsl(STARS_WGSL.into()),
        });
        let sampler = device.create_sampler(&wgpu::SamplerDescriptor {
            label: Some("emission"),
            address_mode_u: wgpu::AddressMode::ClampToEdge,
            address_mode_v: wgpu::AddressMode::ClampToEdge,
            address_mode_w: wgpu::AddressMode::ClampToEdge,
            mag_filter: wgpu::FilterMode::Linear,
            min_filter: wgpu::FilterMode::Linear,
            ..Default::default()
        });
        let detail = buffer_with(
            device,
            "detail texels",
            bytemuck::cast_slice(DetailField::shared().texels()),
            wgpu::BufferUsages::STORAGE,
        );
        Pipelines {
            cast: pipeline(device, &cast, "main"),
            stars: pipeline(device, &stars, "main"),
            transmittance: pipeline(device, &stars, "transmittance"),
            tone: pipeline(device, &tone, "main"),
            true_colour: pipeline(device, &tone, "true_colour"),
            sampler,
            detail,
        }
    }
}

/// A window-sized image on the GPU: linear pixels and their 8-bit display copy, which the viewer
/// shows as a texture.
#[derive(Debug)]
pub struct DisplayTarget {
    pixels: wgpu::Buffer,
    texture: wgpu::Texture,
    view: wgpu::TextureView,
    width: u32,
    height: u32,
}

impl DisplayTarget {
    /// The display texture (`Rgba8Unorm`), for sampling.
    pub fn view(&self) -> &wgpu::TextureView {
        &self.view
    }

    /// Its texture.
    pub fn texture(&self) -> &wgpu::Texture {
        &self.texture
    }

    /// Its size in pixels.
    pub fn size(&self) -> (u32, u32) {
        (self.width, self.height)
    }
}

/// The stars drawn over a display frame: the background field, and the embedded stars (the
/// ionizing stars and their clusters), whose transmittance the GPU computes.
#[derive(Debug, Clone, Copy)]
pub struct StarsToDraw<'a> {
    pub field: &'a [stars::FieldStar],
    pub embedded: &'a [stars::EmbeddedStar],
    /// The diffraction spikes' lines (`stars::spike_lines`), at most four.
    pub spikes: &'a [[f32; 3]],
}

/// Pixels per side of the tiles stars are binned by (`shaders/stars.wgsl`'s `TILE`).
const STAR_TILE: u32 = 16;

/// The splats binned by tile, each tile's list in the splats' order: (offsets, one per tile and
/// one past the end; the splats' indices). A splat goes to every tile its reach touches.
fn bin_splats(splats: &[Splat], width: u32, height: u32) -> (Vec<u32>, Vec<u32>) {
    let (tiles_x, tiles_y) = (width.div_ceil(STAR_TILE) as i64, height.div_ceil(STAR_TILE) as i64);
    let mut lists = vec![Vec::new(); (tiles_x * tiles_y) as usize];
    let tile = STAR_TILE as i64;
    for (k, s) in splats.iter().enumerate() {
        let reach = s.reach;
        let (cx, cy) = (s.at.0.floor() as i64, s.at.1.floor() as i64);
        let (x0, x1) = (((cx - reach).max(0)) / tile, ((cx + reach).min(i64::from(width) - 1)) / tile);
        let (y0, y1) = (((cy - reach).max(0)) / tile, ((cy + reach).min(i64::from(height) - 1)) / tile);
        for ty in y0..=y1 {
            for tx in x0..=x1 {
                lists[(tx + tiles_x * ty) as usize].push(k as u32);
            }
        }
    }
    let mut start = Vec::with_capacity(lists.len() + 1);
    let mut flat = Vec::new();
    for list in lists {
        start.push(flat.len() as u32);
        flat.extend(list);
    }
    start.push(flat.len() as u32);
    (start, flat)
}

/// A point-spread profile as `stars.wgsl` reads it: alpha, beta, peak per unit light, 0.
fn moffat(m: stars::Moffat) -> [f32; 4] {
    [m.alpha, m.beta, m.peak(), 0.0]
}

/// `A_λ / A_V` of the three channels, and 0.
fn extinction(nm: [f32; 3]) -> [f32; 4] {
    let [r, g, b] = channel_extinction(nm);
    [r, g, b, 0.0]
}

impl Gpu {
    /// Adds the stars to `pixels` (a `width` x `height` image), as
    /// `nebula::render::stars::draw_splats` with the ionizing stars' transmittances computed here
    /// from `emission`.
    fn encode_stars(
        &self,
        encoder: &mut wgpu::CommandEncoder,
        pixels: &wgpu::Buffer,
        emission: &GpuVolume,
        (camera, step): (&Camera, f32),
        (width, height): (u32, u32),
        drawn: &StarsToDraw<'_>,
    ) -> Result<()> {
        let lines = &drawn.spikes[..drawn.spikes.len().min(4)];
        let mut splats = stars::splats(drawn.field, &[], camera, (width, height), lines)?;
        // Each embedded star's splat at full light, tagged with its index for the transmittance.
        let mut index = vec![-1.0f32; splats.len()];
        for (k, &star) in drawn.embedded.iter().enumerate() {
            for s in stars::splats(&[], &[(star, 1.0)], camera, (width, height), lines)? {
                splats.push(s);
                index.push(k as f32);
            }
        }
        if splats.is_empty() {
            return Ok(());
        }
        let d = &self.device;
        let (start, flat) = bin_splats(&splats, width, height);
        let data: Vec<[f32; 8]> = splats
            .iter()
            .zip(&index)
            .map(|(s, &k)| {
                let [r, g, b] = s.light;
                [s.at.0, s.at.1, if s.behind { 1.0 } else { 0.0 }, k, r, g, b, s.reach as f32]
            })
            .collect();
        let uniforms = StarUniforms {
            width,
            height,
            tiles_x: width.div_ceil(STAR_TILE),
            spike_count: lines.len() as u32,
            core: moffat(stars::PSF_CORE),
            halo: moffat(stars::PSF_HALO),
            extinction: extinction(DISPLAY_NM),
            spike_shape: [stars::SPIKE_WIDTH, stars::SPIKE_CORE, 0.0, 0.0],
            spikes: std::array::from_fn(|k| {
                lines.get(k).map_or([0.0; 4], |&[c, s, share]| [c, s, share, 0.0])
            }),
        };
        let positions: Vec<[f32; 4]> =
            drawn.embedded.iter().map(|s| s.position.extend(0.0).to_array()).collect();
        let step = step.max(RenderParams::MIN_STEP);
        let transmittance_uniforms = TransmittanceUniforms {
            eye: camera.eye.extend(0.0).to_array(),
            count: positions.len() as u32,
            step,
            alpha: Blend::for_step(step).alpha,
            _pad: 0.0,
        };
        use wgpu::BufferUsages as U;
        let list = |label, data: &[u8]| buffer_with(d, label, data, U::STORAGE);
        // Bindings need at least one element.
        let positions = if positions.is_empty() { vec![[0.0; 4]] } else { positions };
        let flat = if flat.is_empty() { vec![0] } else { flat };
        let uniform = buffer_with(d, "star uniforms", bytemuck::bytes_of(&uniforms), U::UNIFORM);
        let t_uniform =
            buffer_with(d, "transmittance uniforms", bytemuck::bytes_of(&transmittance_uniforms), U::UNIFORM);
        let splat_buffer = list("splats", bytemuck::cast_slice(&data));
        let start_buffer = list("tile starts", bytemuck::cast_slice(&start));
        let list_buffer = list("tile splats", bytemuck::cast_slice(&flat));
        let ionizing_buffer = list("ionizing stars", bytemuck::cast_slice(&positions));
        let transmittances = list("transmittances", bytemuck::cast_slice(&vec![1.0f32; positions.len()]));
        let t_group = d.create_bind_group(&wgpu::BindGroupDescriptor {
            label: None,
            layout: &self.render.transmittance.get_bind_group_layout(0),
            entries: &[
                wgpu::BindGroupEntry { binding: 5, resource: transmittances.as_entire_binding() },
                wgpu::BindGroupEntry { binding: 6, resource: t_uniform.as_entire_binding() },
                wgpu::BindGroupEntry {
                    binding: 7,
                    resource: wgpu::BindingResource::TextureView(&emission.view),
                },
                wgpu::BindGroupEntry {
                    binding: 8,
                    resource: wgpu::BindingResource::Sampler(&self.render.sampler),
                },
                wgpu::BindGroupEntry { binding: 9, resource: ionizing_buffer.as_entire_binding() },
            ],
        });
        let group = d.create_bind_group(&wgpu::BindGroupDescriptor {
            label: None,
            layout: &self.render.stars.get_bind_group_layout(0),
            entries: &[
                wgpu::BindGroupEntry { binding: 0, resource: uniform.as_entire_binding() },
                wgpu::BindGroupEntry { binding: 1, resource: pixels.as_entire_binding() },
                wgpu::BindGroupEntry { binding: 2, resource: splat_buffer.as_entire_binding() },
                wgpu::BindGroupEntry { binding: 3, resource: start_buffer.as_entire_binding() },
                wgpu::BindGroupEntry { binding: 4, resource: list_buffer.as_entire_binding() },
                wgpu::BindGroupEntry { binding: 5, resource: transmittances.as_entire_binding() },
            ],
        });
        let mut pass = encoder.begin_compute_pass(&wgpu::ComputePassDescriptor {
            label: Some("stars"),
            timestamp_writes: None,
        });
        if !drawn.embedded.is_empty() {
            pass.set_pipeline(&self.render.transmittance);
            pass.set_bind_group(0, &t_group, &[]);
            pass.dispatch_workgroups((drawn.embedded.len() as u32).div_ceil(8), 1, 1);
        }
        pass.set_pipeline(&self.render.stars);
        pass.set_bind_group(0, &group, &[]);
        pass.dispatch_workgroups(width.div_ceil(8), height.div_ceil(8), 1);
        Ok(())
    }

    fn uniforms(&self, light: Light<'_>, camera: &Camera, params: &RenderParams) -> Result<RenderUniforms> {
        params.validate()?;
        let rays = RayGenerator::new(camera, params.width, params.height)?;
        let (forward, right, up) = rays.basis();
        let blend = Blend::for_step(params.step);
        let c = blend.colour;
        Ok(RenderUniforms {
            eye: rays.eye().extend(0.0).to_array(),
            forward: forward.extend(0.0).to_array(),
            right: right.extend(0.0).to_array(),
            up: up.extend(0.0).to_array(),
            colour: [c, c, c, 0.0],
            width: params.width,
            height: params.height,
            step: params.step,
            alpha: blend.alpha,
            jitter: u32::from(params.jitter),
            termination: TERMINATION,
            _pad: [0; 2],
            detail: Modulation::new(params.detail)?
                .map_or([0.0; 4], |m| [m.amount, m.light_norm, m.opacity_norm, m.texels_per_unit]),
            fronts: match light {
                Light::Baked(_) => [0.0; 4],
                Light::Fronts { bands, .. } => [
                    1.0,
                    params.fronts * nebula::render::fronts::FRONT_LENGTH,
                    nebula::render::fronts::depth_cap(&bands),
                    bands.sharpness,
                ],
            },
            ramps: match light {
                Light::Baked(_) => [[0.0; 4]; 2],
                Light::Fronts { bands, .. } => {
                    let [h, o, s] = bands.ramps;
                    [[h.a, h.b, o.a, o.b], [s.a, s.b, 0.0, 0.0]]
                }
            },
            colours: match light {
                Light::Baked(_) => [[0.0; 4]; 3],
                Light::Fronts { bands, .. } => bands.colours.map(|c| c.extend(0.0).to_array()),
            },
            channel_opacity: params.channel_opacity(),
        })
    }

    fn pixel_buffer(&self, width: u32, height: u32, usage: wgpu::BufferUsages) -> Result<wgpu::Buffer> {
        let bytes = u64::from(width) * u64::from(height) * 16;
        let limit = self.device.limits().max_storage_buffer_binding_size;
        if bytes > limit {
            return Err(GpuError::TooLarge(format!(
                "a {width}x{height} image needs {bytes} bytes; one binding holds {limit}"
            )));
        }
        Ok(self.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("pixels"),
            size: bytes,
            usage: wgpu::BufferUsages::STORAGE | usage,
            mapped_at_creation: false,
        }))
    }

    fn encode_cast(
        &self,
        encoder: &mut wgpu::CommandEncoder,
        light: Light<'_>,
        uniforms: &RenderUniforms,
        pixels: &wgpu::Buffer,
    ) {
        // Without fronts the depth binding is the emission again, unread.
        let depths = match light {
            Light::Baked(emission) => emission,
            Light::Fronts { depths, .. } => depths,
        };
        let d = &self.device;
        let uniform =
            buffer_with(d, "render uniforms", bytemuck::bytes_of(uniforms), wgpu::BufferUsages::UNIFORM);
        let group = d.create_bind_group(&wgpu::BindGroupDescriptor {
            label: None,
            layout: &self.render.cast.get_bind_group_layout(0),
            entries: &[
                wgpu::BindGroupEntry { binding: 0, resource: uniform.as_entire_binding() },
                wgpu::BindGroupEntry {
                    binding: 1,
                    resource: wgpu::BindingResource::TextureView(&crate::sampled(light).view),
                },
                wgpu::BindGroupEntry {
                    binding: 2,
                    resource: wgpu::BindingResource::Sampler(&self.render.sampler),
                },
                wgpu::BindGroupEntry { binding: 3, resource: pixels.as_entire_binding() },
                wgpu::BindGroupEntry { binding: 4, resource: self.render.detail.as_entire_binding() },
                wgpu::BindGroupEntry {
                    binding: 5,
                    resource: wgpu::BindingResource::TextureView(&depths.view),
                },
            ],
        });
        let mut pass = encoder
            .begin_compute_pass(&wgpu::ComputePassDescriptor { label: Some("cast"), timestamp_writes: None });
        pass.set_pipeline(&self.render.cast);
        pass.set_bind_group(0, &group, &[]);
        pass.dispatch_workgroups(uniforms.width.div_ceil(8), uniforms.height.div_ceil(8), 1);
    }

    /// Renders the emission volume (or a density with render-time fronts), like
    /// `nebula::render::fast::cast`, and reads the image back.
    pub fn render<'a>(
        &self,
        light: impl Into<Light<'a>>,
        camera: &Camera,
        params: &RenderParams,
    ) -> Result<Image> {
        let light = light.into();
        self.checked(|| {
            let uniforms = self.uniforms(light, camera, params)?;
            let pixels = self.pixel_buffer(params.width, params.height, wgpu::BufferUsages::COPY_SRC)?;
            let readback = self.device.create_buffer(&wgpu::BufferDescriptor {
                label: Some("pixel readback"),
                size: pixels.size(),
                usage: wgpu::BufferUsages::COPY_DST | wgpu::BufferUsages::MAP_READ,
                mapped_at_creation: false,
            });
            let mut encoder =
                self.device.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("render") });
            self.encode_cast(&mut encoder, light, &uniforms, &pixels);
            encoder.copy_buffer_to_buffer(&pixels, 0, &readback, 0, pixels.size());
            self.queue.submit([encoder.finish()]);
            let count = params.width as usize * params.height as usize;
            let mut pixels = nebula::sys::alloc::filled(count, [0.0f32; 4], "the image")?;
            self.read_buffer(&readback, |data| {
                let floats: &[f32] = bytemuck::cast_slice(data);
                for (pixel, p) in pixels.iter_mut().zip(floats.chunks_exact(4)) {
                    *pixel = [p[0], p[1], p[2], p[3]];
                }
            })?;
            Ok(Image { width: params.width, height: params.height, pixels })
        })
    }

    /// A display target of the given size.
    pub fn display_target(&self, width: u32, height: u32) -> Result<DisplayTarget> {
        self.checked(|| {
            let limit = self.device.limits().max_texture_dimension_2d;
            if width > limit || height > limit {
                return Err(GpuError::TooLarge(format!(
                    "a {width}x{height} display exceeds the 2D texture limit of {limit}"
                )));
            }
            let pixels = self.pixel_buffer(width, height, wgpu::BufferUsages::empty())?;
            let texture = self.device.create_texture(&wgpu::TextureDescriptor {
                label: Some("display"),
                size: wgpu::Extent3d { width, height, depth_or_array_layers: 1 },
                mip_level_count: 1,
                sample_count: 1,
                dimension: wgpu::TextureDimension::D2,
                format: wgpu::TextureFormat::Rgba8Unorm,
                usage: wgpu::TextureUsages::STORAGE_BINDING
                    | wgpu::TextureUsages::TEXTURE_BINDING
                    | wgpu::TextureUsages::COPY_SRC,
                view_formats: &[],
            });
            let view = texture.create_view(&wgpu::TextureViewDescriptor::default());
            Ok(DisplayTarget { pixels, texture, view, width, height })
        })
    }

    /// Renders into a display target and tone maps it there, without reading anything back; the
    /// stars' splats added, and through `colours` first where the palette colours per pixel.
    #[allow(clippy::too_many_arguments)]
    pub fn render_to<'a>(
        &self,
        light: impl Into<Light<'a>>,
        camera: &Camera,
        params: &RenderParams,
        tone: &ToneParams,
        colours: Option<&LineColours>,
        stars: Option<&StarsToDraw<'_>>,
        target: &DisplayTarget,
    ) -> Result<()> {
        let light = light.into();
        self.checked(|| {
            let params = RenderParams { width: target.width, height: target.height, ..params.clone() };
            let uniforms = self.uniforms(light, camera, &params)?;
            tone.validate()?;
            let tone_uniforms = ToneUniforms {
                width: target.width,
                height: target.height,
                curve: match tone.tone_map {
                    ToneMap::Clamp => 0,
                    ToneMap::Exponential => 1,
                    ToneMap::Reinhard => 2,
                    ToneMap::Asinh => 3,
                    ToneMap::AsinhRgb => 4,
                },
                srgb: u32::from(tone.srgb),
                exposure: tone.exposure,
                _pad0: 0,
                _pad1: 0.0,
                _pad2: 0.0,
                colours: colours.map_or([[0.0; 4]; 3], |c| {
                    [c.matrix.x_axis, c.matrix.y_axis, c.matrix.z_axis].map(|v| v.extend(0.0).to_array())
                }),
            };
            let d = &self.device;
            let mut encoder = d
                .create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("render to display") });
            self.encode_cast(&mut encoder, light, &uniforms, &target.pixels);
            let uniform = buffer_with(
                d,
                "tone uniforms",
                bytemuck::bytes_of(&tone_uniforms),
                wgpu::BufferUsages::UNIFORM,
            );
            // True colour before the stars, which are white light already, as on the CPU.
            if colours.is_some() {
                let group = d.create_bind_group(&wgpu::BindGroupDescriptor {
                    label: None,
                    layout: &self.render.true_colour.get_bind_group_layout(0),
                    entries: &[
                        wgpu::BindGroupEntry { binding: 0, resource: uniform.as_entire_binding() },
                        wgpu::BindGroupEntry { binding: 3, resource: target.pixels.as_entire_binding() },
                    ],
                });
                let mut pass = encoder.begin_compute_pass(&wgpu::ComputePassDescriptor {
                    label: Some("true colour"),
                    timestamp_writes: None,
                });
                pass.set_pipeline(&self.render.true_colour);
                pass.set_bind_group(0, &group, &[]);
                pass.dispatch_workgroups(target.width.div_ceil(8), target.height.div_ceil(8), 1);
            }
            if let Some(drawn) = stars {
                let view = (camera, params.step);
                self.encode_stars(
                    &mut encoder,
                    &target.pixels,
                    crate::sampled(light),
                    view,
                    (target.width, target.height),
                    drawn,
                )?;
            }
            let group = d.create_bind_group(&wgpu::BindGroupDescriptor {
                label: None,
                layout: &self.render.tone.get_bind_group_layout(0),
                entries: &[
                    wgpu::BindGroupEntry { binding: 0, resource: uniform.as_entire_binding() },
                    wgpu::BindGroupEntry { binding: 1, resource: target.pixels.as_entire_binding() },
                    wgpu::BindGroupEntry {
                        binding: 2,
                        resource: wgpu::BindingResource::TextureView(&target.view),
                    },
                ],
            });
            {
                let mut pass = encoder.begin_compute_pass(&wgpu::ComputePassDescriptor {
                    label: Some("tone"),
                    timestamp_writes: None,
                });
                pass.set_pipeline(&self.render.tone);
                pass.set_bind_group(0, &group, &[]);
                pass.dispatch_workgroups(target.width.div_ceil(8), target.height.div_ceil(8), 1);
            }
            self.queue.submit([encoder.finish()]);
            Ok(())
        })
    }
}

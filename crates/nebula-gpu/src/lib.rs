//! The nebula pipeline on the GPU: gas generation, emission bake and ray casting as WGSL compute
//! shaders (`shaders/`), each mirroring the CPU function of the same name in `nebula`, which is its
//! reference and is what the parity tests compare against.
//!
//! Volumes live in 3D `Rgba16Float` textures (filterable, so the ray caster samples them with the
//! hardware's trilinear filter; a 256^3 `f32` volume would not fit one storage binding on some
//! devices). Images come back as linear light (C, A) like [`nebula::Image`], so that tone mapping
//! and PNG output are the CPU's.

mod bake;
mod device;
mod generate;
pub mod params;
mod photoionization;
mod render;

use std::fmt;

pub use render::{DisplayTarget, StarsToDraw};

/// What can go wrong on the GPU path.
#[derive(Debug)]
#[non_exhaustive]
pub enum GpuError {
    /// No adapter (no Vulkan, Metal, DX12 or GL device, not even a software one).
    NoAdapter(String),
    /// The adapter refused a device.
    Device(String),
    /// The job does not fit the device's limits.
    TooLarge(String),
    /// A parameter is invalid (the CPU's validation, shared).
    Invalid(nebula::Error),
    /// The device was lost, rejected the work, or a readback failed.
    Lost(String),
    /// Something the CPU path does that the GPU path does not.
    Unsupported(String),
}

impl fmt::Display for GpuError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            GpuError::NoAdapter(why) => write!(f, "no GPU adapter: {why}"),
            GpuError::Device(why) => write!(f, "the GPU refused a device: {why}"),
            GpuError::TooLarge(why) => write!(f, "too large for this GPU: {why}"),
            GpuError::Invalid(e) => write!(f, "{e}"),
            GpuError::Lost(why) => write!(f, "GPU failure: {why}"),
            GpuError::Unsupported(why) => write!(f, "{why}"),
        }
    }
}

impl std::error::Error for GpuError {}

impl From<nebula::Error> for GpuError {
    fn from(e: nebula::Error) -> Self {
        GpuError::Invalid(e)
    }
}

/// The result type of this crate.
pub type Result<T, E = GpuError> = std::result::Result<T, E>;

/// A device, its queue and the compiled pipelines.
#[derive(Debug)]
pub struct Gpu {
    device: wgpu::Device,
    queue: wgpu::Queue,
    info: wgpu::AdapterInfo,
    generate: generate::Pipelines,
    bake: bake::Pipelines,
    photoionization: photoionization::Pipelines,
    render: render::Pipelines,
}

/// An adapter from `backends`, or from `WGPU_BACKEND` where that is set.
fn headless_adapter(
    backends: wgpu::Backends,
) -> std::result::Result<wgpu::Adapter, wgpu::RequestAdapterError> {
    let descriptor = wgpu::InstanceDescriptor::new_without_display_handle_from_env();
    let backends = wgpu::Backends::from_env().unwrap_or(backends);
    let instance = wgpu::Instance::new(wgpu::InstanceDescriptor { backends, ..descriptor });
    pollster::block_on(instance.request_adapter(&wgpu::RequestAdapterOptions {
        power_preference: wgpu::PowerPreference::HighPerformance,
        ..Default::default()
    }))
}

impl Gpu {
    /// A device without a window, for stills and tests. Prefers a hardware adapter; takes a
    /// software one (lavapipe, llvmpipe) where that is all there is.
    pub fn headless() -> Result<Self> {
        let adapter = headless_adapter(wgpu::Backends::PRIMARY)
            .or_else(|_| headless_adapter(wgpu::Backends::GL))
            .map_err(|e| GpuError::NoAdapter(e.to_string()))?;
        let info = adapter.get_info();
        let (device, queue) = pollster::block_on(adapter.request_device(&wgpu::DeviceDescriptor {
            label: Some("nebula"),
            required_features: wgpu::Features::empty(),
            // Volumes and images are large: take what the adapter offers.
            required_limits: adapter.limits(),
            ..Default::default()
        }))
        .map_err(|e| GpuError::Device(e.to_string()))?;
        Ok(Self::from_device(device, queue, info))
    }

    /// Builds the pipelines on an existing device (the viewer's, shared with its window).
    pub fn from_device(device: wgpu::Device, queue: wgpu::Queue, info: wgpu::AdapterInfo) -> Self {
        let generate = generate::Pipelines::new(&device);
        let bake = bake::Pipelines::new(&device);
        let photoionization = photoionization::Pipelines::new(&device);
        let render = render::Pipelines::new(&device);
        Gpu { device, queue, info, generate, bake, photoionization, render }
    }

    /// What the adapter says it is.
    pub fn adapter(&self) -> &wgpu::AdapterInfo {
        &self.info
    }

    /// The device.
    pub fn device(&self) -> &wgpu::Device {
        &self.device
    }

    /// The queue.
    pub fn queue(&self) -> &wgpu::Queue {
        &self.queue
    }

    /// Waits for all submitted work.
    pub fn wait(&self) -> Result<()> {
        self.device
            .poll(wgpu::PollType::wait_indefinitely())
            .map(|_| ())
            .map_err(|e| GpuError::Lost(e.to_string()))
    }
}

/// A cube of voxels in a 3D `Rgba16Float` texture: a density or an emission volume.
#[derive(Debug)]
pub struct GpuVolume {
    texture: wgpu::Texture,
    view: wgpu::TextureView,
    size: u32,
}

/// What the ray caster renders: a baked emission volume, or a density with its depths for
/// render-time fronts (made by [`Gpu::bake_keeping_depths`]): the library's one `Light`, on the GPU.
pub type Light<'a> = nebula::render::Light<&'a GpuVolume, &'a GpuVolume, &'a GpuVolume>;

impl<'a> From<&'a GpuVolume> for Light<'a> {
    fn from(emission: &'a GpuVolume) -> Self {
        Light::Baked(emission)
    }
}

/// The volume a light's rays sample for light or density; its alpha is the neutral gas either way.
pub(crate) fn sampled(light: Light<'_>) -> &GpuVolume {
    match light {
        Light::Baked(emission) => emission,
        Light::Fronts { density, .. } => density,
    }
}

impl GpuVolume {
    /// Voxels per side.
    pub fn size(&self) -> u32 {
        self.size
    }

    /// A view for sampling or loading.
    pub fn view(&self) -> &wgpu::TextureView {
        &self.view
    }
}

impl Gpu {
    /// An empty volume that shaders can write and sample.
    fn volume(&self, size: u32, label: &str) -> Result<GpuVolume> {
        let limit = self.device.limits().max_texture_dimension_3d;
        if size > limit {
            return Err(GpuError::TooLarge(format!(
                "a {size}^3 volume exceeds the 3D texture limit of {limit}"
            )));
        }
        let texture = self.device.create_texture(&wgpu::TextureDescriptor {
            label: Some(label),
            size: wgpu::Extent3d { width: size, height: size, depth_or_array_layers: size },
            mip_level_count: 1,
            sample_count: 1,
            dimension: wgpu::TextureDimension::D3,
            format: wgpu::TextureFormat::Rgba16Float,
            usage: wgpu::TextureUsages::STORAGE_BINDING
                | wgpu::TextureUsages::TEXTURE_BINDING
                | wgpu::TextureUsages::COPY_SRC
                | wgpu::TextureUsages::COPY_DST,
            view_formats: &[],
        });
        let view = texture.create_view(&wgpu::TextureViewDescriptor::default());
        Ok(GpuVolume { texture, view, size })
    }

    /// Uploads a CPU volume (density or emission), rounding each channel to half precision.
    pub fn upload(&self, volume: &nebula::Volume) -> Result<GpuVolume> {
        self.checked(|| {
            let n = volume.size() as u32;
            let gpu = self.volume(n, "uploaded volume")?;
            let row = 8 * n;
            // One slice at a time: no second copy of the volume in memory.
            let slice_len = (n * n * 4) as usize;
            let mut halves: Vec<u16> = Vec::new();
            halves.try_reserve_exact(slice_len).map_err(|_| nebula::Error::OutOfMemory {
                what: "the upload buffer",
                bytes: slice_len as u64 * 2,
            })?;
            for (z, voxels) in (0..n).zip(volume.voxels().chunks_exact(slice_len / 4)) {
                halves.clear();
                halves.extend(voxels.iter().flatten().map(|&v| half::f16::from_f32(v).to_bits()));
                self.queue.write_texture(
                    wgpu::TexelCopyTextureInfo {
                        texture: &gpu.texture,
                        mip_level: 0,
                        origin: wgpu::Origin3d { x: 0, y: 0, z },
                        aspect: wgpu::TextureAspect::All,
                    },
                    bytemuck::cast_slice(&halves),
                    wgpu::TexelCopyBufferLayout {
                        offset: 0,
                        bytes_per_row: Some(row),
                        rows_per_image: Some(n),
                    },
                    wgpu::Extent3d { width: n, height: n, depth_or_array_layers: 1 },
                );
            }
            Ok(gpu)
        })
    }

    /// Reads a volume back to the CPU, widening half precision to `f32`.
    pub fn download(&self, volume: &GpuVolume) -> Result<nebula::Volume> {
        self.checked(|| {
            let n = volume.size;
            // Rows of a copy must be 256-byte aligned.
            let row = (8 * n).next_multiple_of(wgpu::COPY_BYTES_PER_ROW_ALIGNMENT);
            let bytes = u64::from(row) * u64::from(n) * u64::from(n);
            let limit = self.device.limits().max_buffer_size;
            if bytes > limit {
                return Err(GpuError::TooLarge(format!(
                    "reading a {n}^3 volume back needs a {bytes}-byte buffer; the device allows {limit}"
                )));
            }
            let buffer = self.device.create_buffer(&wgpu::BufferDescriptor {
                label: Some("volume readback"),
                size: bytes,
                usage: wgpu::BufferUsages::COPY_DST | wgpu::BufferUsages::MAP_READ,
                mapped_at_creation: false,
            });
            let mut encoder = self.device.create_command_encoder(&wgpu::CommandEncoderDescriptor::default());
            encoder.copy_texture_to_buffer(
                wgpu::TexelCopyTextureInfo {
                    texture: &volume.texture,
                    mip_level: 0,
                    origin: wgpu::Origin3d::ZERO,
                    aspect: wgpu::TextureAspect::All,
                },
                wgpu::TexelCopyBufferInfo {
                    buffer: &buffer,
                    layout: wgpu::TexelCopyBufferLayout {
                        offset: 0,
                        bytes_per_row: Some(row),
                        rows_per_image: Some(n),
                    },
                },
                wgpu::Extent3d { width: n, height: n, depth_or_array_layers: n },
            );
            self.queue.submit([encoder.finish()]);
            let n = n as usize;
            let mut voxels = nebula::sys::alloc::filled(n * n * n, [0.0f32; 4], "the downloaded volume")?;
            self.read_buffer(&buffer, |data| {
                for (line, out) in data.chunks_exact(row as usize).zip(voxels.chunks_exact_mut(n)) {
                    let halves: &[u16] = bytemuck::cast_slice(&line[..8 * n]);
                    for (voxel, v) in out.iter_mut().zip(halves.chunks_exact(4)) {
                        *voxel = std::array::from_fn(|c| half::f16::from_bits(v[c]).to_f32());
                    }
                }
            })?;
            Ok(nebula::Volume::from_voxels(n, voxels)?)
        })
    }

    /// Runs `work` with the device errors it causes (out of memory, validation, internal)
    /// returned as errors, instead of reaching wgpu's default handler, which panics.
    fn checked<T>(&self, work: impl FnOnce() -> Result<T>) -> Result<T> {
        let scopes =
            [wgpu::ErrorFilter::OutOfMemory, wgpu::ErrorFilter::Validation, wgpu::ErrorFilter::Internal]
                .map(|filter| self.device.push_error_scope(filter));
        let result = work();
        // Scopes pop in the reverse order of pushing; the first error found wins.
        let mut first = None;
        for scope in scopes.into_iter().rev() {
            if let Some(error) = pollster::block_on(scope.pop()) {
                first.get_or_insert(error);
            }
        }
        match first {
            None => result,
            Some(error @ wgpu::Error::OutOfMemory { .. }) => Err(GpuError::TooLarge(one_line(&error))),
            Some(error) => Err(GpuError::Lost(one_line(&error))),
        }
    }

    /// Maps a buffer and hands its content to `read`, without copying it.
    fn read_buffer<T>(&self, buffer: &wgpu::Buffer, read: impl FnOnce(&[u8]) -> T) -> Result<T> {
        let (sender, receiver) = std::sync::mpsc::channel();
        buffer.map_async(wgpu::MapMode::Read, .., move |result| {
            let _ = sender.send(result);
        });
        self.wait()?;
        receiver
            .recv()
            .map_err(|e| GpuError::Lost(e.to_string()))?
            .map_err(|e| GpuError::Lost(e.to_string()))?;
        let out = read(&buffer.get_mapped_range(..).map_err(|e| GpuError::Lost(e.to_string()))?);
        buffer.unmap();
        Ok(out)
    }
}

/// wgpu's error text, which spans several lines, as one.
fn one_line(error: &wgpu::Error) -> String {
    error.to_string().split_whitespace().collect::<Vec<_>>().join(" ")
}

/// Creates a compute pipeline with the layout derived from the shader.
fn pipeline(device: &wgpu::Device, module: &wgpu::ShaderModule, entry: &str) -> wgpu::ComputePipeline {
    device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
        label: Some(entry),
        layout: None,
        module,
        entry_point: Some(entry),
        compilation_options: Default::default(),
        cache: None,
    })
}

/// A uniform or storage buffer holding `data`. Not wgpu's `create_buffer_init`, which panics on
/// a lost device: here the buffer is then merely invalid, and the error scope around the
/// operation reports it.
fn buffer_with(device: &wgpu::Device, label: &str, data: &[u8], usage: wgpu::BufferUsages) -> wgpu::Buffer {
    let align = wgpu::COPY_BUFFER_ALIGNMENT;
    let size = (data.len() as u64).div_ceil(align).max(1) * align;
    let buffer = device.create_buffer(&wgpu::BufferDescriptor {
        label: Some(label),
        size,
        usage,
        mapped_at_creation: true,
    });
    if let Ok(mut range) = buffer.get_mapped_range_mut(..) {
        range.slice(..data.len()).copy_from_slice(data);
    }
    buffer.unmap();
    buffer
}

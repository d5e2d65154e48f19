//! The two back ends that draw the nebula: the GPU pipeline on the window's own device, and the
//! fast CPU caster on worker threads.

use std::sync::Arc;
use std::time::{Duration, Instant};

use eframe::egui_wgpu;
use eframe::wgpu;
use nebula::params::colour::LineColours;
use nebula::pipeline::Nebula;
use nebula::{Camera, RenderParams, ToneParams};
use nebula_gpu::{DisplayTarget, Gpu, GpuVolume};

use crate::engine::{FrameJob, FrameWorker, StarRequest};

/// What draws the nebula.
pub(super) enum Engine {
    Gpu(Box<GpuEngine>),
    Cpu(CpuEngine),
}

pub(super) struct GpuEngine {
    pub(super) gpu: Gpu,
    pub(super) render_state: egui_wgpu::RenderState,
    /// Generate on the GPU (a hardware adapter), or on the CPU and upload (a software one).
    pub(super) generate_on_gpu: bool,
    pub(super) density: Option<GpuVolume>,
    pub(super) emission: Option<GpuVolume>,
    /// The depths for render-time fronts, baked with the emission, and the bands they were
    /// baked for.
    fronts: Option<(GpuVolume, nebula::bake::Bands)>,
    target: Option<(DisplayTarget, egui::TextureId)>,
}

pub(super) struct CpuEngine {
    frames: FrameWorker,
    /// The nebula the frames are cast from.
    pub(super) nebula: Option<Arc<Nebula>>,
    texture: Option<egui::TextureHandle>,
    /// A frame has been asked for and not yet come back.
    pub(super) pending: bool,
}

/// One frame's settings.
pub(super) struct FrameRequest {
    pub(super) camera: Camera,
    pub(super) params: RenderParams,
    pub(super) tone: ToneParams,
    /// Where the palette colours per pixel: how.
    pub(super) colours: Option<LineColours>,
    /// The stars to draw over it.
    pub(super) stars: Option<StarRequest>,
    /// Whether a new frame is wanted now (otherwise the last one is shown).
    pub(super) wanted: bool,
}

/// What a pass of the back end produced.
#[derive(Default)]
pub(super) struct FrameOutcome {
    /// The texture to paint, if any picture exists yet.
    pub(super) texture: Option<egui::TextureId>,
    /// A frame finished and took this long.
    pub(super) took: Option<Duration>,
    /// That frame was cast at the size asked for.
    pub(super) full_size: bool,
    /// A new frame was started or drawn: the request is served.
    pub(super) served: bool,
    pub(super) error: Option<String>,
}

impl Engine {
    /// The GPU engine on the window's device where the window paints with wgpu, else the CPU one.
    pub(super) fn new(state: Option<&egui_wgpu::RenderState>, wake: impl Fn() + Send + 'static) -> Engine {
        match state {
            Some(state) => {
                let info = state.adapter.get_info();
                let gpu = Gpu::from_device(state.device.clone(), state.queue.clone(), info.clone());
                let generate_on_gpu = info.device_type != wgpu::DeviceType::Cpu;
                Engine::Gpu(Box::new(GpuEngine {
                    gpu,
                    render_state: state.clone(),
                    generate_on_gpu,
                    density: None,
                    emission: None,
                    fronts: None,
                    target: None,
                }))
            }
            None => Engine::Cpu(CpuEngine {
                frames: FrameWorker::spawn(wake),
                nebula: None,
                texture: None,
                pending: false,
            }),
        }
    }

    /// Which back end casts the frames, for reports.
    pub(super) fn name(&self) -> &'static str {
        match self {
            Engine::Gpu(_) => "GPU",
            Engine::Cpu(_) => "CPU",
        }
    }

    /// The status line's description of the back end.
    pub(super) fn describe(&self) -> String {
        match self {
            Engine::Gpu(g) => format!("GPU: {} ({:?})", g.gpu.adapter().name, g.gpu.adapter().backend),
            Engine::Cpu(_) => {
                let threads = std::thread::available_parallelism().map_or(1, |n| n.get());
                format!("CPU caster, {threads} threads, {:?}", nebula::sys::simd::active())
            }
        }
    }

    /// Draws (or asks for) a frame and returns what there is to paint.
    pub(super) fn frame(&mut self, ctx: &egui::Context, request: FrameRequest) -> FrameOutcome {
        match self {
            Engine::Gpu(g) => g.frame(request),
            Engine::Cpu(c) => c.frame(ctx, request),
        }
    }
}

impl GpuEngine {
    /// Holds `density` and bakes it: the emission and, for render-time fronts, the depths (kept
    /// always, so that the fronts amount can go to 0 and back without a bake). On failure the
    /// density is still held and the old light stays.
    pub(super) fn bake(
        &mut self,
        density: GpuVolume,
        params: &nebula::EmissionParams,
    ) -> nebula_gpu::Result<()> {
        let baked = if params.model == nebula::Model::Physical {
            self.gpu.bake(&density, params).map(|emission| (emission, None))
        } else {
            let bands = nebula::bake::Bands::of(params);
            self.gpu
                .bake_keeping_depths(&density, params)
                .map(|(emission, depths)| (emission, Some((depths, bands))))
        };
        self.density = Some(density);
        (self.emission, self.fronts) = baked.map(|(emission, fronts)| (Some(emission), fronts))?;
        Ok(())
    }

    /// Renders synchronously into a display texture of the asked size.
    fn frame(&mut self, request: FrameRequest) -> FrameOutcome {
        let mut out = FrameOutcome::default();
        let (width, height) = (request.params.width, request.params.height);
        if request.wanted
            && let Some(emission) = &self.emission
        {
            let stale = self.target.as_ref().is_none_or(|(t, _)| t.size() != (width, height));
            if stale {
                match self.gpu.display_target(width, height) {
                    Ok(target) => {
                        let mut renderer = self.render_state.renderer.write();
                        if let Some((_, id)) = self.target.take() {
                            renderer.free_texture(&id);
                        }
                        let id = renderer.register_native_texture(
                            &self.render_state.device,
                            target.view(),
                            wgpu::FilterMode::Linear,
                        );
                        self.target = Some((target, id));
                    }
                    Err(e) => out.error = Some(e.to_string()),
                }
            }
            if let Some((target, _)) = &self.target {
                let start = Instant::now();
                let result = self
                    .gpu
                    .render_to(
                        match (&self.density, &self.fronts) {
                            (Some(density), Some((depths, bands))) if request.params.fronts > 0.0 => {
                                nebula_gpu::Light::Fronts { density, depths, bands: *bands }
                            }
                            _ => nebula_gpu::Light::Baked(emission),
                        },
                        &request.camera,
                        &request.params,
                        &request.tone,
                        request.colours.as_ref(),
                        request
                            .stars
                            .as_ref()
                            .map(|s| nebula_gpu::StarsToDraw {
                                field: &s.field,
                                embedded: &s.embedded,
                                spikes: &s.lines,
                            })
                            .as_ref(),
                        target,
                    )
                    .and_then(|()| self.gpu.wait());
                match result {
                    Ok(()) => {
                        out.took = Some(start.elapsed());
                        out.full_size = true;
                        out.served = true;
                    }
                    Err(e) => out.error = Some(e.to_string()),
                }
            }
        }
        out.texture = self.target.as_ref().map(|(_, id)| *id);
        out
    }
}

impl CpuEngine {
    /// Shows the newest finished frame and asks the worker for the next one.
    fn frame(&mut self, ctx: &egui::Context, request: FrameRequest) -> FrameOutcome {
        let mut out = FrameOutcome::default();
        let size = [request.params.width as usize, request.params.height as usize];
        if let Some(result) = self.frames.poll() {
            self.pending = false;
            match result {
                Ok(frame) => {
                    let image = egui::ColorImage::from_rgba_unmultiplied(frame.size, &frame.rgba);
                    match &mut self.texture {
                        Some(t) => t.set(image, egui::TextureOptions::LINEAR),
                        None => {
                            self.texture =
                                Some(ctx.load_texture("nebula", image, egui::TextureOptions::LINEAR))
                        }
                    }
                    out.took = Some(frame.took);
                    out.full_size = frame.size == size;
                }
                Err(e) => out.error = Some(e),
            }
        }
        if request.wanted
            && !self.pending
            && let Some(nebula) = &self.nebula
        {
            // The nebula colours its channels and draws its stars itself.
            let FrameRequest { camera, params, tone, stars, .. } = request;
            let stars = stars.map(|s| s.spikes);
            self.frames.request(FrameJob { nebula: Arc::clone(nebula), camera, params, tone, stars });
            self.pending = true;
            out.served = true;
        }
        out.texture = self.texture.as_ref().map(|t| t.id());
        out
    }
}

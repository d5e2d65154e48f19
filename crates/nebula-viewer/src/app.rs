//! The window: the nebula in the middle, a panel of controls on the left.

use std::path::PathBuf;
use std::sync::Arc;
use std::time::{Duration, Instant};

use eframe::egui_wgpu;
use eframe::wgpu;
use egui::{Color32, Key, Pos2, Rect, Sense, SliderClamping, Vec2};
use nebula::raycast::RenderVolume;
use nebula::{Palette, ToneMap, Vec3};
use nebula_gpu::{DisplayTarget, Gpu, GpuVolume};

use crate::engine::{FrameJob, FrameWorker, SceneDone, SceneJob, SceneWorker};
use crate::rig;
use crate::scene::Scene;
use crate::{Backend, ViewerOptions};

/// While the view moves, frames aim at this time; idle, the picture is refined to full size.
const MOVING_FRAME: Duration = Duration::from_millis(40);
/// How long the view must be still before a full-size frame.
const SETTLE: Duration = Duration::from_millis(250);

/// What draws the nebula.
enum Engine {
    Gpu(Box<GpuEngine>),
    Cpu(CpuEngine),
}

struct GpuEngine {
    gpu: Gpu,
    render_state: egui_wgpu::RenderState,
    /// Generate on the GPU (a hardware adapter), or on the CPU and upload (a software one).
    generate_on_gpu: bool,
    density: Option<GpuVolume>,
    emission: Option<GpuVolume>,
    target: Option<(DisplayTarget, egui::TextureId)>,
}

struct CpuEngine {
    frames: FrameWorker,
    volume: Option<Arc<RenderVolume>>,
    texture: Option<egui::TextureHandle>,
    /// A frame has been asked for and not yet come back.
    pending: bool,
}

/// What needs redoing before the next picture.
#[derive(Debug, Default, Clone, Copy)]
struct Dirty {
    gas: bool,
    bake: bool,
    frame: bool,
}

pub struct ViewerApp {
    scene: Scene,
    applied: Scene,
    initial_view: crate::scene::View,
    engine: Engine,
    scenes: SceneWorker,
    dirty: Dirty,
    error: Option<String>,
    scene_path: String,
    status: String,
    /// Fraction of the window's pixels that frames are cast at.
    scale: f32,
    last_move: Instant,
    full_size_shown: bool,
    frame_times: Vec<Duration>,
    last_render: Duration,
    last_ui: Instant,
    ui_dt: Duration,
    dragging_star: bool,
    ready: bool,
    frames: Option<u32>,
    screenshot: Option<PathBuf>,
    screenshot_requested: bool,
    screenshot_count: u32,
    screenshot_done: std::sync::mpsc::Receiver<Result<PathBuf, String>>,
    screenshot_send: std::sync::mpsc::Sender<Result<PathBuf, String>>,
    /// The size the last frame was cast at: a resize needs a new frame even when still.
    last_cast: (u32, u32),
    /// With --frames: the first error, which ends the run (read by [`crate::run`]).
    failure: Arc<std::sync::Mutex<Option<String>>>,
}

impl ViewerApp {
    pub fn new(
        cc: &eframe::CreationContext<'_>,
        options: ViewerOptions,
        failure: Arc<std::sync::Mutex<Option<String>>>,
    ) -> Result<Self, String> {
        let ctx = cc.egui_ctx.clone();
        let wake = move || ctx.request_repaint();
        let scenes = SceneWorker::spawn(wake.clone());
        let engine = match (&cc.wgpu_render_state, options.backend) {
            (Some(state), Backend::Auto) => {
                let info = state.adapter.get_info();
                let gpu = Gpu::from_device(state.device.clone(), state.queue.clone(), info.clone());
                let generate_on_gpu = info.device_type != wgpu::DeviceType::Cpu;
                Engine::Gpu(Box::new(GpuEngine {
                    gpu,
                    render_state: state.clone(),
                    generate_on_gpu,
                    density: None,
                    emission: None,
                    target: None,
                }))
            }
            _ => Engine::Cpu(CpuEngine {
                frames: FrameWorker::spawn(wake),
                volume: None,
                texture: None,
                pending: false,
            }),
        };
        let status = match &engine {
            Engine::Gpu(g) => format!("GPU: {} ({:?})", g.gpu.adapter().name, g.gpu.adapter().backend),
            Engine::Cpu(_) => {
                format!("CPU ray caster, {} threads, {:?}", rayon_threads(), nebula::simd::active())
            }
        };
        let mut app = ViewerApp {
            initial_view: options.scene.camera.clone(),
            applied: options.scene.clone(),
            scene: options.scene,
            engine,
            scenes,
            dirty: Dirty { gas: true, bake: true, frame: true },
            error: None,
            scene_path: options.scene_path.display().to_string(),
            status,
            scale: 0.5,
            last_move: Instant::now(),
            full_size_shown: false,
            frame_times: Vec::new(),
            last_render: Duration::ZERO,
            last_ui: Instant::now(),
            ui_dt: Duration::ZERO,
            dragging_star: false,
            ready: false,
            frames: options.frames,
            screenshot: options.screenshot,
            screenshot_requested: false,
            screenshot_count: 0,
            screenshot_done: std::sync::mpsc::channel().1,
            screenshot_send: std::sync::mpsc::channel().0,
            last_cast: (0, 0),
            failure,
        };
        let (send, receive) = std::sync::mpsc::channel();
        app.screenshot_send = send;
        app.screenshot_done = receive;
        Ok(app)
    }

    /// Starts whatever the scene's changes need: new gas, a new bake, a new frame.
    fn apply_changes(&mut self) {
        let (old, new) = (&self.applied, &self.scene);
        if old.gas != new.gas {
            self.dirty.gas = true;
        }
        if old.emission != new.emission {
            self.dirty.bake = true;
        }
        if old.camera != new.camera || old.render != new.render || old.tone != new.tone {
            self.dirty.frame = true;
            self.moved();
        }
        self.applied = self.scene.clone();
        if let Err(e) = self.scene.validate() {
            self.error = Some(e.to_string());
            return;
        }
        let gas = self.scene.gas_params().expect("validated");
        let emission = self.scene.emission_params().expect("validated");
        if self.dirty.gas {
            self.dirty.gas = false;
            self.dirty.bake = false;
            match &mut self.engine {
                Engine::Gpu(g) if g.generate_on_gpu => {
                    let result = g.gpu.generate(&gas).and_then(|d| g.gpu.bake(&d, &emission).map(|e| (d, e)));
                    match result {
                        Ok((d, e)) => {
                            g.density = Some(d);
                            g.emission = Some(e);
                            self.dirty.frame = true;
                            self.ready = true;
                            self.error = None;
                        }
                        Err(e) => self.error = Some(e.to_string()),
                    }
                }
                Engine::Gpu(_) => self.scenes.request(SceneJob::Generate { gas, emission, bake: false }),
                Engine::Cpu(_) => self.scenes.request(SceneJob::Generate { gas, emission, bake: true }),
            }
        } else if self.dirty.bake {
            self.dirty.bake = false;
            match &mut self.engine {
                Engine::Gpu(g) => {
                    if let Some(density) = &g.density {
                        match g.gpu.bake(density, &emission) {
                            Ok(e) => {
                                g.emission = Some(e);
                                self.dirty.frame = true;
                                self.error = None;
                            }
                            Err(e) => self.error = Some(e.to_string()),
                        }
                    }
                }
                Engine::Cpu(_) => self.scenes.request(SceneJob::Rebake { emission }),
            }
        }
    }

    /// Takes the background workers' results.
    fn collect(&mut self) {
        while let Some(done) = self.scenes.poll() {
            match done {
                SceneDone::Gas { density, volume, took } => {
                    match &mut self.engine {
                        Engine::Gpu(g) => {
                            let emission = self.scene.emission_params();
                            let result = g.gpu.upload(&density.0).and_then(|d| {
                                let e = g.gpu.bake(&d, &emission.map_err(nebula_gpu::GpuError::from)?)?;
                                Ok((d, e))
                            });
                            match result {
                                Ok((d, e)) => {
                                    g.density = Some(d);
                                    g.emission = Some(e);
                                    self.error = None;
                                }
                                Err(e) => self.error = Some(e.to_string()),
                            }
                        }
                        Engine::Cpu(c) => {
                            c.volume = volume;
                            self.error = None;
                        }
                    }
                    self.status_line(format!("new gas in {:.2} s", took.as_secs_f64()));
                    self.ready = true;
                    self.dirty.frame = true;
                }
                SceneDone::Baked { volume, took } => {
                    if let Engine::Cpu(c) = &mut self.engine {
                        c.volume = Some(volume);
                    }
                    self.error = None;
                    self.status_line(format!("baked in {:.0} ms", took.as_secs_f64() * 1e3));
                    self.dirty.frame = true;
                }
                SceneDone::Failed(e) => self.error = Some(e),
            }
        }
    }

    /// Which back end casts the frames, for reports.
    fn backend_name(&self) -> &'static str {
        match self.engine {
            Engine::Gpu(_) => "GPU",
            Engine::Cpu(_) => "CPU",
        }
    }

    fn status_line(&mut self, text: String) {
        let backend = self.status.split(" | ").next().unwrap_or("").to_string();
        self.status = format!("{backend} | {text}");
    }

    fn moved(&mut self) {
        self.last_move = Instant::now();
        self.full_size_shown = false;
    }

    /// The size frames are cast at: the view's, scaled down while it moves.
    fn cast_size(&self, view: Vec2, pixels_per_point: f32) -> (u32, u32) {
        let full = (view * pixels_per_point).max(Vec2::splat(1.0));
        let scale = if self.settled() || self.frames.is_some() { 1.0 } else { self.scale };
        ((full.x * scale).round().max(1.0) as u32, (full.y * scale).round().max(1.0) as u32)
    }

    fn settled(&self) -> bool {
        self.last_move.elapsed() >= SETTLE && !self.dragging_star
    }

    /// Adapts the moving scale so that frames take about [`MOVING_FRAME`].
    fn adapt_scale(&mut self, took: Duration) {
        if took.is_zero() || self.settled() {
            return;
        }
        let ratio = (MOVING_FRAME.as_secs_f32() / took.as_secs_f32()).sqrt();
        self.scale = (self.scale * ratio.clamp(0.5, 2.0)).clamp(0.1, 1.0);
    }

    /// Renders the nebula into the rectangle `rect` of the central panel.
    fn draw(&mut self, ui: &mut egui::Ui, rect: Rect) {
        let ppp = ui.ctx().pixels_per_point();
        let (width, height) = self.cast_size(rect.size(), ppp);
        if rect.width() < 1.0 || rect.height() < 1.0 {
            return; // minimised
        }
        if (width, height) != self.last_cast {
            self.last_cast = (width, height);
            self.dirty.frame = true;
        }
        let settled = self.settled();
        let want_frame = self.dirty.frame || (settled && !self.full_size_shown) || self.frames.is_some();
        let (Ok(camera), Ok(params), Ok(tone)) =
            (self.scene.camera(), self.scene.render_params(width, height), self.scene.tone_params())
        else {
            return;
        };
        let mut took = None;
        let texture = match &mut self.engine {
            Engine::Gpu(g) => {
                if want_frame && let Some(emission) = &g.emission {
                    let stale = g.target.as_ref().is_none_or(|(t, _)| t.size() != (width, height));
                    if stale {
                        match g.gpu.display_target(width, height) {
                            Ok(target) => {
                                let mut renderer = g.render_state.renderer.write();
                                if let Some((_, id)) = g.target.take() {
                                    renderer.free_texture(&id);
                                }
                                let id = renderer.register_native_texture(
                                    &g.render_state.device,
                                    target.view(),
                                    wgpu::FilterMode::Linear,
                                );
                                g.target = Some((target, id));
                            }
                            Err(e) => self.error = Some(e.to_string()),
                        }
                    }
                    if let Some((target, _)) = &g.target {
                        let start = Instant::now();
                        let result = g
                            .gpu
                            .render_to(emission, &camera, &params, &tone, target)
                            .and_then(|()| g.gpu.wait());
                        match result {
                            Ok(()) => {
                                took = Some(start.elapsed());
                                self.dirty.frame = false;
                                self.full_size_shown = settled;
                            }
                            Err(e) => self.error = Some(e.to_string()),
                        }
                    }
                }
                g.target.as_ref().map(|(_, id)| *id)
            }
            Engine::Cpu(c) => {
                if let Some(result) = c.frames.poll() {
                    c.pending = false;
                    match result {
                        Ok(frame) => {
                            let image = egui::ColorImage::from_rgba_unmultiplied(frame.size, &frame.rgba);
                            match &mut c.texture {
                                Some(t) => t.set(image, egui::TextureOptions::LINEAR),
                                None => {
                                    c.texture = Some(ui.ctx().load_texture(
                                        "nebula",
                                        image,
                                        egui::TextureOptions::LINEAR,
                                    ))
                                }
                            }
                            took = Some(frame.took);
                            self.full_size_shown = frame.size == [width as usize, height as usize] && settled;
                        }
                        Err(e) => self.error = Some(e),
                    }
                }
                if want_frame
                    && !c.pending
                    && let Some(volume) = &c.volume
                {
                    c.frames.request(FrameJob { volume: Arc::clone(volume), camera, params, tone });
                    c.pending = true;
                    self.dirty.frame = false;
                }
                c.texture.as_ref().map(|t| t.id())
            }
        };
        if let Some(took) = took {
            self.last_render = took;
            // Only --frames runs are timed, and only the frames asked for: later ones overlap the screenshot.
            if self.frames.is_some_and(|n| self.frame_times.len() < n as usize) {
                self.frame_times.push(took);
            }
            self.adapt_scale(took);
        }
        let painter = ui.painter_at(rect);
        painter.rect_filled(rect, 0.0, Color32::BLACK);
        if let Some(id) = texture {
            painter.image(id, rect, Rect::from_min_max(Pos2::ZERO, Pos2::new(1.0, 1.0)), Color32::WHITE);
        }
        // The star's marker.
        let star = Vec3::from_array(self.scene.emission.star);
        if let Some((x, y)) = rig::project(&self.scene.camera, star, (rect.width(), rect.height())) {
            let at = rect.min + Vec2::new(x, y);
            if rect.contains(at) {
                painter.circle_stroke(at, 6.0, (1.5, Color32::from_rgba_unmultiplied(255, 230, 120, 200)));
            }
        }
    }

    /// Mouse and keyboard on the view: orbit, look, zoom, fly, drag the star.
    fn controls(&mut self, ui: &mut egui::Ui, response: &egui::Response, rect: Rect) {
        let mut changed = false;
        let size = (rect.width(), rect.height());
        if response.drag_started_by(egui::PointerButton::Primary)
            && let Some(at) = response.interact_pointer_pos()
        {
            let star = Vec3::from_array(self.scene.emission.star);
            self.dragging_star = rig::project(&self.scene.camera, star, size)
                .is_some_and(|(x, y)| (rect.min + Vec2::new(x, y)).distance(at) < 12.0);
        }
        if response.dragged_by(egui::PointerButton::Secondary) {
            let delta = response.drag_delta();
            rig::look(&mut self.scene.camera, delta.x * 0.004, -delta.y * 0.004);
            changed = true;
        } else if response.dragged() {
            let delta = response.drag_delta();
            if self.dragging_star {
                let star = Vec3::from_array(self.scene.emission.star);
                let moved = rig::drag_point(&self.scene.camera, star, (delta.x, delta.y), size);
                // Within the sliders' range, or wherever the star was put beyond it.
                let reach = star.abs().max(Vec3::splat(1.5));
                self.scene.emission.star = moved.clamp(-reach, reach).to_array();
            } else {
                rig::orbit(&mut self.scene.camera, -delta.x * 0.008, delta.y * 0.008);
            }
            changed = true;
        }
        if response.drag_stopped() {
            self.dragging_star = false;
        }
        let (scroll, dt, keys) = ui.input(|i| {
            let keys = [Key::W, Key::S, Key::A, Key::D, Key::Q, Key::E].map(|k| i.key_down(k));
            (i.smooth_scroll_delta.y, i.stable_dt.min(0.1), keys)
        });
        if response.hovered() && scroll != 0.0 {
            rig::zoom(&mut self.scene.camera, (-scroll * 0.002).exp());
            changed = true;
        }
        // Fly only while no text field has the keyboard.
        if !ui.ctx().egui_wants_keyboard_input() {
            let speed = 0.8 * dt;
            let axis = |plus: bool, minus: bool| f32::from(u8::from(plus)) - f32::from(u8::from(minus));
            let [w, s, a, d, q, e] = keys;
            let (forward, right, up) = (axis(w, s), axis(d, a), axis(e, q));
            if forward != 0.0 || right != 0.0 || up != 0.0 {
                rig::fly(&mut self.scene.camera, forward * speed, right * speed, up * speed);
                changed = true;
            }
            if ui.input(|i| i.key_pressed(Key::R)) {
                self.scene.camera = self.initial_view.clone();
                changed = true;
            }
            if ui.input(|i| i.key_pressed(Key::F12) || i.key_pressed(Key::P)) {
                self.request_screenshot(ui.ctx(), None);
            }
        }
        if changed {
            self.moved();
            ui.ctx().request_repaint();
        }
    }

    fn request_screenshot(&mut self, ctx: &egui::Context, path: Option<PathBuf>) {
        let path = path.unwrap_or_else(|| {
            // The first free number: screenshots of earlier sessions are kept.
            loop {
                self.screenshot_count += 1;
                let path = PathBuf::from(format!("nebula-screenshot-{}.png", self.screenshot_count));
                if !path.exists() {
                    break path;
                }
            }
        });
        let send = self.screenshot_send.clone();
        let wake = ctx.clone();
        ctx.request_screenshot(move |image| {
            let rgb: Vec<u8> = image.pixels.iter().flat_map(|p| [p.r(), p.g(), p.b()]).collect();
            let [w, h] = image.size;
            let result = nebula::io::png::save_rgb8(&path, w as u32, h as u32, &rgb)
                .map(|()| path.clone())
                .map_err(|e| e.to_string());
            let _ = send.send(result);
            wake.request_repaint();
        });
    }

    fn panel(&mut self, ui: &mut egui::Ui) {
        ui.heading("nebula");
        ui.label(&self.status);
        let fps = if self.ui_dt.is_zero() { 0.0 } else { 1.0 / self.ui_dt.as_secs_f64() };
        ui.label(format!(
            "frame {:.1} ms · {:.1} fps · cast at {:.0}%",
            self.last_render.as_secs_f64() * 1e3,
            fps,
            if self.settled() { 100.0 } else { self.scale * 100.0 }
        ));
        if let Some((label, fraction)) = self.scenes.progress.status() {
            ui.add(egui::ProgressBar::new(fraction).text(label));
        }
        if let Some(e) = &self.error {
            ui.colored_label(Color32::from_rgb(255, 120, 100), e);
        }
        ui.separator();

        let s = &mut self.scene;
        egui::Grid::new("scene").num_columns(2).show(ui, |ui| {
            ui.label("seed");
            ui.add(egui::DragValue::new(&mut s.gas.seed));
            ui.end_row();
            ui.label("size");
            egui::ComboBox::from_id_salt("size").selected_text(format!("{}³", s.gas.size)).show_ui(
                ui,
                |ui| {
                    for size in [64, 128, 192, 256, 384, 512] {
                        ui.selectable_value(&mut s.gas.size, size, format!("{size}³"));
                    }
                },
            );
            ui.end_row();
            ui.label("frequency");
            ui.add(egui::Slider::new(&mut s.gas.frequency, 0.5..=12.0).clamping(SliderClamping::Edits));
            ui.end_row();
            for (axis, name) in ["star x", "star y", "star z"].iter().enumerate() {
                ui.label(*name);
                ui.add(
                    egui::Slider::new(&mut s.emission.star[axis], -1.5..=1.5).clamping(SliderClamping::Edits),
                );
                ui.end_row();
            }
            ui.label("palette");
            egui::ComboBox::from_id_salt("palette").selected_text(s.emission.palette.clone()).show_ui(
                ui,
                |ui| {
                    for p in Palette::ALL {
                        ui.selectable_value(&mut s.emission.palette, p.name().to_string(), p.name());
                    }
                },
            );
            ui.end_row();
            ui.label("exposure");
            ui.add(
                egui::Slider::new(&mut s.tone.exposure, 0.1..=10.0)
                    .logarithmic(true)
                    .clamping(SliderClamping::Edits),
            );
            ui.end_row();
            ui.label("tone map");
            egui::ComboBox::from_id_salt("tone").selected_text(s.tone.tone_map.clone()).show_ui(ui, |ui| {
                for t in ToneMap::ALL {
                    ui.selectable_value(&mut s.tone.tone_map, t.name().to_string(), t.name());
                }
            });
            ui.end_row();
            ui.label("sRGB");
            ui.checkbox(&mut s.tone.srgb, "");
            ui.end_row();
            ui.label("samples per side");
            let mut per_side = (2.0 / s.render.step).round();
            if ui
                .add(
                    egui::Slider::new(&mut per_side, 50.0..=1000.0)
                        .logarithmic(true)
                        .clamping(SliderClamping::Edits),
                )
                .changed()
            {
                s.render.step = 2.0 / per_side;
            }
            ui.end_row();
            ui.label("jitter");
            ui.checkbox(&mut s.render.jitter, "");
            ui.end_row();
            ui.label("field of view");
            ui.add(
                egui::Slider::new(&mut s.camera.fov, 10.0..=120.0)
                    .suffix("°")
                    .clamping(SliderClamping::Edits),
            );
            ui.end_row();
        });
        ui.separator();
        if ui.button("Reset view (R)").clicked() {
            self.scene.camera = self.initial_view.clone();
        }
        if ui.button("Screenshot (F12)").clicked() {
            self.request_screenshot(ui.ctx(), None);
        }
        ui.horizontal(|ui| {
            ui.label("scene");
            ui.text_edit_singleline(&mut self.scene_path);
        });
        ui.horizontal(|ui| {
            if ui.button("Save").clicked() {
                let path = PathBuf::from(&self.scene_path);
                match self.scene.save(&path) {
                    Ok(()) => self.status_line(format!("saved {}", path.display())),
                    Err(e) => self.error = Some(e),
                }
            }
            if ui.button("Load").clicked() {
                match Scene::load(&PathBuf::from(&self.scene_path)) {
                    Ok(scene) => {
                        // R now returns to the loaded scene's view.
                        self.initial_view = scene.camera.clone();
                        self.scene = scene;
                        self.error = None;
                    }
                    Err(e) => self.error = Some(e),
                }
            }
        });
        ui.separator();
        ui.small("drag: orbit · right-drag: look · wheel: zoom · WASD/QE: fly · drag the ring: move the star · R: reset · F12: screenshot");
    }
}

fn rayon_threads() -> usize {
    std::thread::available_parallelism().map_or(1, |n| n.get())
}

impl eframe::App for ViewerApp {
    fn ui(&mut self, ui: &mut egui::Ui, _frame: &mut eframe::Frame) {
        let now = Instant::now();
        self.ui_dt = now - self.last_ui;
        self.last_ui = now;
        self.collect();
        while let Ok(saved) = self.screenshot_done.try_recv() {
            match saved {
                Ok(path) => {
                    self.status_line(format!("saved {}", path.display()));
                    if self.screenshot.as_ref() == Some(&path) {
                        report_frames(&self.frame_times, self.backend_name());
                        ui.ctx().send_viewport_cmd(egui::ViewportCommand::Close);
                    }
                }
                Err(e) => self.error = Some(e),
            }
        }
        egui::Panel::left("controls").resizable(true).default_size(260.0).show(ui, |ui| {
            egui::ScrollArea::vertical().show(ui, |ui| self.panel(ui));
        });
        egui::CentralPanel::no_frame().show(ui, |ui| {
            let rect = ui.max_rect();
            let response = ui.interact(rect, ui.scope_id().with("view"), Sense::click_and_drag());
            self.controls(ui, &response, rect);
            self.apply_changes();
            self.draw(ui, rect);
        });
        // A --frames run is unattended: its first error ends it, and `run` reports it.
        if self.frames.is_some()
            && let Some(error) = &self.error
        {
            self.failure.lock().unwrap_or_else(|p| p.into_inner()).get_or_insert_with(|| error.clone());
            ui.ctx().send_viewport_cmd(egui::ViewportCommand::Close);
            return;
        }
        // --frames counts finished pictures of the nebula, not passes of the UI.
        if let (Some(frames), false) = (self.frames, self.screenshot_requested)
            && self.ready
            && self.frame_times.len() >= frames as usize
        {
            self.screenshot_requested = true;
            match self.screenshot.clone() {
                Some(path) => self.request_screenshot(ui.ctx(), Some(path)),
                None => {
                    report_frames(&self.frame_times, self.backend_name());
                    ui.ctx().send_viewport_cmd(egui::ViewportCommand::Close);
                }
            }
        }
        // Keep frames coming while anything is in flight or the picture is not final.
        let busy = self.scenes.progress.status().is_some()
            || !self.full_size_shown
            || self.frames.is_some()
            || matches!(&self.engine, Engine::Cpu(c) if c.pending);
        if busy {
            ui.ctx().request_repaint();
        } else {
            ui.ctx().request_repaint_after(Duration::from_millis(200));
        }
    }
}

/// With --frames: what the frames cost, on stderr, for benchmarks.
fn report_frames(times: &[Duration], backend: &str) {
    if times.is_empty() {
        return;
    }
    let mut sorted = times.to_vec();
    sorted.sort();
    let median = sorted[sorted.len() / 2];
    eprintln!(
        "frames: {} on the {backend}, median frame {:.2} ms ({:.1} fps), fastest {:.2} ms",
        times.len(),
        median.as_secs_f64() * 1e3,
        1.0 / median.as_secs_f64().max(1e-9),
        sorted[0].as_secs_f64() * 1e3
    );
}

//! The window: the nebula in the middle, a panel of controls on the left.
//!
//! `backends` draws frames (GPU or CPU), `input` turns mouse and keys into camera and star moves,
//! `panel` is the controls, `frames` the screenshots and the unattended `--frames` harness. This
//! module holds the state and the loop: what changed, what must be redone, and at what size
//! frames are cast while the view moves.

mod backends;
mod frames;
mod input;
mod panel;

use std::path::PathBuf;
use std::sync::Arc;
use std::time::{Duration, Instant};

use egui::{Color32, Pos2, Rect, Sense, Vec2};
use nebula::{Camera, Scene};

use crate::engine::{SceneDone, SceneJob, SceneWorker, StarRequest};
use crate::rig;
use crate::{Backend, ViewerOptions};
use backends::{Engine, FrameRequest};

/// While the view moves, frames aim at this time; idle, the picture is refined to full size.
const MOVING_FRAME: Duration = Duration::from_millis(40);
/// How long the view must be still before a full-size frame.
const SETTLE: Duration = Duration::from_millis(250);

/// What needs redoing before the next picture.
#[derive(Debug, Default, Clone, Copy, PartialEq, Eq)]
struct Dirty {
    gas: bool,
    bake: bool,
    frame: bool,
}

impl Dirty {
    /// What a change of scene from `old` to `new` makes stale.
    fn between(old: &Scene, new: &Scene) -> Dirty {
        Dirty {
            gas: old.gas != new.gas,
            // Render-time fronts need a render volume of their own kind on the CPU.
            bake: old.emission != new.emission
                || crate::scene::fronts_at_render_time(old) != crate::scene::fronts_at_render_time(new),
            frame: old.camera != new.camera
                || old.render != new.render
                || old.tone != new.tone
                || old.spikes != new.spikes,
        }
    }
}

pub struct ViewerApp {
    scene: Scene,
    applied: Scene,
    initial_view: Camera,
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
    /// When the latest frames finished casting, within [`CAST_RATE_WINDOW`] of the newest (the
    /// last two at least): the panel's fps is their rate, not the window's repaint rate.
    cast_times: std::collections::VecDeque<Instant>,
    /// The star being dragged, by index.
    dragging_star: Option<usize>,
    /// Whether stars are drawn, and the background field of the seed it was made for.
    draw_stars: bool,
    star_field: Option<(u64, Arc<Vec<nebula::render::stars::FieldStar>>)>,
    ready: bool,
    frames: Option<u32>,
    /// With --frames: degrees the camera orbits after each frame.
    orbit_degrees: Option<f32>,
    /// With --orbit: the frames are cast as while moving ([`ViewerOptions::moving`]); each one's
    /// share of the view's side, when the orbit stopped, and how long the full size took then.
    moving: bool,
    moving_scales: Vec<f32>,
    stopped: Option<Instant>,
    refined_after: Option<Duration>,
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
        let state = match options.backend {
            // `crate::run` has resolved `Auto` by now; the window paints with wgpu for the GPU.
            Backend::Auto | Backend::Gpu => cc.wgpu_render_state.as_ref(),
            Backend::Cpu => None,
        };
        let engine = Engine::new(state, wake);
        let status = engine.describe();
        let (screenshot_send, screenshot_done) = std::sync::mpsc::channel();
        Ok(ViewerApp {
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
            cast_times: std::collections::VecDeque::new(),
            dragging_star: None,
            draw_stars: options.stars,
            star_field: None,
            ready: false,
            frames: options.frames,
            orbit_degrees: options.orbit_degrees,
            moving: options.moving && options.orbit_degrees.is_some(),
            moving_scales: Vec::new(),
            stopped: None,
            refined_after: None,
            screenshot: options.screenshot,
            screenshot_requested: false,
            screenshot_count: 0,
            screenshot_done,
            screenshot_send,
            last_cast: (0, 0),
            failure,
        })
    }

    /// Starts whatever the scene's changes need: new gas, a new bake, a new frame.
    fn apply_changes(&mut self) {
        let changes = Dirty::between(&self.applied, &self.scene);
        self.dirty.gas |= changes.gas;
        self.dirty.bake |= changes.bake;
        if changes.frame {
            self.dirty.frame = true;
            self.moved();
        }
        self.applied = self.scene.clone();
        if let Err(e) = crate::scene::check_viewable(&self.scene) {
            self.error = Some(e);
            return;
        }
        let (gas, emission) = (self.scene.gas.clone(), self.scene.emission.clone());
        let fronts = crate::scene::fronts_at_render_time(&self.scene);
        if self.dirty.gas {
            self.dirty.gas = false;
            self.dirty.bake = false;
            match &mut self.engine {
                Engine::Gpu(g) if g.generate_on_gpu => {
                    let result = g.gpu.generate(&gas).and_then(|d| g.bake(d, &emission));
                    match result {
                        Ok(()) => {
                            self.dirty.frame = true;
                            self.ready = true;
                            self.error = None;
                        }
                        Err(e) => self.error = Some(e.to_string()),
                    }
                }
                Engine::Gpu(_) => {
                    self.scenes.request(SceneJob::Generate { gas, emission, bake: false, fronts })
                }
                Engine::Cpu(_) => {
                    self.scenes.request(SceneJob::Generate { gas, emission, bake: true, fronts })
                }
            }
        } else if self.dirty.bake {
            self.dirty.bake = false;
            match &mut self.engine {
                Engine::Gpu(g) => {
                    if let Some(density) = g.density.take() {
                        match g.bake(density, &emission) {
                            Ok(()) => {
                                self.dirty.frame = true;
                                self.error = None;
                            }
                            Err(e) => self.error = Some(e.to_string()),
                        }
                    }
                }
                Engine::Cpu(_) => self.scenes.request(SceneJob::Rebake { emission, fronts }),
            }
        }
    }

    /// Takes the background workers' results.
    fn collect(&mut self) {
        while let Some(done) = self.scenes.poll() {
            match done {
                SceneDone::Gas { density, nebula, took } => {
                    match &mut self.engine {
                        Engine::Gpu(g) => {
                            let result =
                                g.gpu.upload(&density.0).and_then(|d| g.bake(d, &self.scene.emission));
                            match result {
                                Ok(()) => {
                                    self.error = None;
                                }
                                Err(e) => self.error = Some(e.to_string()),
                            }
                        }
                        Engine::Cpu(c) => {
                            c.nebula = nebula;
                            self.error = None;
                        }
                    }
                    self.status_line(format!("new gas in {:.2} s", took.as_secs_f64()));
                    self.ready = true;
                    self.dirty.frame = true;
                }
                SceneDone::Baked { nebula, took } => {
                    if let Engine::Cpu(c) = &mut self.engine {
                        c.nebula = Some(nebula);
                    }
                    self.error = None;
                    self.status_line(format!("baked in {:.0} ms", took.as_secs_f64() * 1e3));
                    self.dirty.frame = true;
                }
                SceneDone::Failed(e) => self.error = Some(e),
            }
        }
    }

    /// The stars over the next frame, the field made once per seed.
    fn stars_to_draw(&mut self) -> Option<StarRequest> {
        if !self.draw_stars {
            return None;
        }
        let seed = self.scene.gas.seed;
        if self.star_field.as_ref().is_none_or(|(s, _)| *s != seed) {
            self.star_field = Some((seed, Arc::new(nebula::render::stars::star_field(seed))));
        }
        let field = Arc::clone(&self.star_field.as_ref().expect("just made").1);
        let spikes = self.applied.spikes;
        Some(StarRequest {
            field,
            spikes,
            lines: nebula::render::stars::spike_lines(spikes),
            embedded: nebula::render::stars::embedded_stars(
                seed,
                &self.applied.emission.stars.iter().map(|s| s.position).collect::<Vec<_>>(),
            ),
        })
    }

    fn status_line(&mut self, text: String) {
        let backend = self.status.split(" | ").next().unwrap_or("").to_string();
        self.status = format!("{backend} | {text}");
    }

    fn moved(&mut self) {
        self.last_move = Instant::now();
        self.full_size_shown = false;
    }

    fn settled(&self) -> bool {
        self.last_move.elapsed() >= SETTLE && self.dragging_star.is_none()
    }

    /// Renders the nebula into the rectangle `rect` of the central panel.
    fn draw(&mut self, ui: &mut egui::Ui, rect: Rect) {
        // Moving, the orbit is a drag until its frames are done: every pass is a move, as a
        // drag's pointer events are (else frames slower than SETTLE would find it settled).
        if self.moving && self.stopped.is_none() {
            self.moved();
        }
        let timed_at_full_size = self.frames.is_some() && !self.moving;
        let scale = if self.settled() || timed_at_full_size { 1.0 } else { self.scale };
        let (width, height) = cast_size(rect.size(), ui.ctx().pixels_per_point(), scale);
        if rect.width() < 1.0 || rect.height() < 1.0 {
            return; // minimised
        }
        if (width, height) != self.last_cast {
            self.last_cast = (width, height);
            self.dirty.frame = true;
        }
        let settled = self.settled();
        let wanted = self.dirty.frame || (settled && !self.full_size_shown) || self.frames.is_some();
        // The channels hold the lines of the palette last baked, for the dust to redden them.
        let channel_nm = self.applied.emission.channel_nm();
        // A moving frame is coarser along the rays too: its step grows as its pixels do, so that
        // the slices' planes (and the rays' samples) thin out with them, where the pixels alone
        // left most of a frame's cost (the slices' intermediate image is no finer than a voxel).
        let step =
            if scale < 1.0 { (self.scene.render.step / scale).min(0.5) } else { self.scene.render.step };
        let params = nebula::RenderParams { width, height, channel_nm, step, ..self.scene.render.clone() };
        if params.validate().is_err() {
            return;
        }
        let request = FrameRequest {
            camera: self.scene.camera.clone(),
            params,
            tone: self.scene.tone.clone(),
            // The baked volume's palette: the one last applied.
            colours: self.applied.emission.line_colours(),
            stars: self.stars_to_draw(),
            wanted,
        };
        let outcome = self.engine.frame(ui.ctx(), request);
        if let Some(e) = outcome.error {
            self.error = Some(e);
        }
        if outcome.served {
            self.dirty.frame = false;
        }
        if let Some(took) = outcome.took {
            let now = Instant::now();
            self.cast_times.push_back(now);
            while self.cast_times.len() > 2
                && self.cast_times.front().is_some_and(|&t| now - t > CAST_RATE_WINDOW)
            {
                self.cast_times.pop_front();
            }
            self.full_size_shown = outcome.full_size && settled;
            self.last_render = took;
            // Only --frames runs are timed, and only the frames asked for: later ones overlap the screenshot.
            if self.frames.is_some_and(|n| self.frame_times.len() < n as usize) {
                self.frame_times.push(took);
                self.moving_scales.push(if outcome.full_size && settled { 1.0 } else { scale });
                // Orbiting, the next frame is a new view; moving, as a drag would turn it.
                if let Some(degrees) = self.orbit_degrees {
                    rig::orbit(&mut self.scene.camera, degrees.to_radians(), 0.0);
                    self.dirty.frame = true;
                    if self.moving && self.frames.is_some_and(|n| self.frame_times.len() >= n as usize) {
                        self.stopped = Some(self.last_move);
                    }
                }
            } else if let Some(stopped) = self.stopped
                && self.refined_after.is_none()
                && outcome.full_size
                && settled
            {
                self.refined_after = Some(now - stopped);
            }
            if !self.settled() {
                self.scale = adapted_scale(self.scale, took);
            }
        }
        let painter = ui.painter_at(rect);
        // The picture covers the whole rectangle: black beneath it would be painted for nothing.
        match outcome.texture {
            Some(id) => {
                painter.image(id, rect, Rect::from_min_max(Pos2::ZERO, Pos2::new(1.0, 1.0)), Color32::WHITE);
            }
            None => {
                painter.rect_filled(rect, 0.0, Color32::BLACK);
            }
        }
        // A marker per star, the one being dragged brighter.
        for (k, star) in self.scene.emission.stars.iter().enumerate() {
            if let Some((x, y)) =
                rig::project(&self.scene.camera, star.position, (rect.width(), rect.height()))
            {
                let at = rect.min + Vec2::new(x, y);
                let alpha = if self.dragging_star == Some(k) { 255 } else { 200 };
                if rect.contains(at) {
                    painter.circle_stroke(
                        at,
                        6.0,
                        (1.5, Color32::from_rgba_unmultiplied(255, 230, 120, alpha)),
                    );
                }
            }
        }
    }
}

/// The size frames are cast at: the view's in pixels, times `scale`, at least 1x1.
fn cast_size(view: Vec2, pixels_per_point: f32, scale: f32) -> (u32, u32) {
    let full = (view * pixels_per_point).max(Vec2::splat(1.0));
    ((full.x * scale).round().max(1.0) as u32, (full.y * scale).round().max(1.0) as u32)
}

/// The moving scale after a frame that took `took`, so that frames take about [`MOVING_FRAME`]:
/// pixels scale with the square of the side, and one step changes it at most twofold.
fn adapted_scale(scale: f32, took: Duration) -> f32 {
    if took.is_zero() {
        return scale;
    }
    let ratio = (MOVING_FRAME.as_secs_f32() / took.as_secs_f32()).sqrt();
    (scale * ratio.clamp(0.5, 2.0)).clamp(0.1, 1.0)
}

/// How far back the panel's fps counts the frames cast.
const CAST_RATE_WINDOW: Duration = Duration::from_secs(2);

/// Frames cast per second: the intervals between the frames in `times` (those cast within
/// [`CAST_RATE_WINDOW`] of the newest, the last two at least); 0 once none has been cast for
/// longer than the window and the last interval (the view is still).
fn cast_rate(times: &std::collections::VecDeque<Instant>, now: Instant) -> f64 {
    let (Some(&first), Some(&last)) = (times.front(), times.back()) else { return 0.0 };
    let span = last - first;
    if times.len() < 2 || span.is_zero() || now - last > CAST_RATE_WINDOW.max(span / (times.len() as u32 - 1))
    {
        return 0.0;
    }
    (times.len() - 1) as f64 / span.as_secs_f64()
}

impl eframe::App for ViewerApp {
    fn ui(&mut self, ui: &mut egui::Ui, _frame: &mut eframe::Frame) {
        self.collect();
        self.collect_screenshots(ui.ctx());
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
        if self.drive_unattended(ui.ctx()) {
            return;
        }
        // Paint only when there is something new: a pass under a software rasteriser costs
        // about 170 ms of CPU for a 1294x768 window (llvmpipe, `perf`), taken from the cast.
        let cpu_casting = matches!(&self.engine, Engine::Cpu(c) if c.pending);
        if self.scenes.progress.status().is_some() {
            // The progress bar, ten times a second; the scene worker wakes the window when done.
            ui.ctx().request_repaint_after(Duration::from_millis(100));
        } else if cpu_casting {
            // The frame worker wakes the window when its frame is done.
            ui.ctx().request_repaint_after(Duration::from_secs(1));
        } else if (!self.full_size_shown && self.error.is_none()) || self.frames.is_some() {
            // A frame to ask for (or, on the GPU, to draw) before the picture is final.
            ui.ctx().request_repaint();
        } else if !self.full_size_shown {
            // After an error a frame may fail again and again: ask at the settling pace, not
            // without pause (errors stay shown until a scene job succeeds).
            ui.ctx().request_repaint_after(SETTLE);
        } else {
            // Input repaints by itself; this only keeps the panel's figures fresh.
            ui.ctx().request_repaint_after(Duration::from_secs(1));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn each_change_redoes_only_what_depends_on_it() {
        let old = Scene::default();
        let mut new = old.clone();
        assert_eq!(Dirty::between(&old, &new), Dirty::default());
        new.camera.eye.x += 0.1;
        assert_eq!(Dirty::between(&old, &new), Dirty { frame: true, ..Dirty::default() });
        let mut new = old.clone();
        new.emission.stars[0].position.y = 0.3;
        assert_eq!(Dirty::between(&old, &new), Dirty { bake: true, ..Dirty::default() });
        // Spikes are drawn over the frame: nothing to bake.
        let mut new = old.clone();
        new.spikes = nebula::params::Spikes::Jwst;
        assert_eq!(Dirty::between(&old, &new), Dirty { frame: true, ..Dirty::default() });
        let mut new = old.clone();
        new.gas.seed += 1;
        new.tone.exposure = 3.0;
        assert_eq!(Dirty::between(&old, &new), Dirty { gas: true, frame: true, ..Dirty::default() });
    }

    #[test]
    fn frames_are_cast_at_the_scaled_pixel_size_and_never_empty() {
        assert_eq!(cast_size(Vec2::new(400.0, 300.0), 2.0, 1.0), (800, 600));
        assert_eq!(cast_size(Vec2::new(400.0, 300.0), 1.0, 0.5), (200, 150));
        assert_eq!(cast_size(Vec2::new(0.0, 0.0), 1.0, 0.1), (1, 1));
    }

    #[test]
    fn the_fps_is_the_rate_of_frames_cast() {
        let start = Instant::now();
        let at = |ms: u64| start + Duration::from_millis(ms);
        // Five frames 100 ms apart: 10 fps, whatever the window repaints at.
        let times: std::collections::VecDeque<Instant> = (0..5).map(|k| at(100 * k)).collect();
        assert!((cast_rate(&times, at(450)) - 10.0).abs() < 1e-9);
        // Still for longer than the window: none cast lately, 0 fps; one frame alone is no rate.
        assert_eq!(cast_rate(&times, at(400) + CAST_RATE_WINDOW * 2), 0.0);
        assert_eq!(cast_rate(&std::collections::VecDeque::from([at(0)]), at(10)), 0.0);
        // Frames of 6.5 s (issue 28's CPU view): 0.15 fps, not the window's repaint rate, until
        // no frame has come for longer than that.
        let slow = std::collections::VecDeque::from([at(0), at(6500)]);
        assert!((cast_rate(&slow, at(9000)) - 1.0 / 6.5).abs() < 1e-9);
        assert_eq!(cast_rate(&slow, at(6500 + 7000)), 0.0);
    }

    #[test]
    fn the_moving_scale_aims_at_the_frame_budget() {
        // Four times too slow: half the side, a quarter of the pixels.
        assert!((adapted_scale(0.8, MOVING_FRAME * 4) - 0.4).abs() < 1e-6);
        // Far too fast: at most twice the side, and never above full size.
        assert_eq!(adapted_scale(0.3, MOVING_FRAME / 100), 0.6);
        assert_eq!(adapted_scale(0.9, MOVING_FRAME / 100), 1.0);
        assert_eq!(adapted_scale(0.12, MOVING_FRAME * 1000), 0.1);
        assert_eq!(adapted_scale(0.5, Duration::ZERO), 0.5);
    }
}

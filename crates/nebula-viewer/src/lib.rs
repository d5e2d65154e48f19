//! `nebula view`: explore a nebula live, from any viewpoint, outside and inside the gas.
//!
//! A winit window (through eframe) with an egui panel. Where wgpu finds an adapter, the nebula is
//! generated, baked and ray cast on the GPU with `nebula-gpu` on the window's own device;
//! otherwise (or with `--cpu`) the fast CPU pipeline renders it on worker threads, at reduced
//! resolution while the view moves and at full size once it is still, and egui paints with
//! OpenGL.

mod app;
mod engine;
mod rig;
pub mod scene;

use std::path::PathBuf;
use std::sync::Arc;

pub use nebula::Scene;

/// Which back end draws the nebula.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Backend {
    /// The GPU where there is an adapter, else the CPU.
    #[default]
    Auto,
    /// The CPU ray caster even where there is a GPU.
    Cpu,
}

/// How to open the viewer.
#[derive(Debug, Clone)]
pub struct ViewerOptions {
    /// The scene to start from.
    pub scene: Scene,
    /// Where Save and Load read and write scenes.
    pub scene_path: PathBuf,
    pub backend: Backend,
    /// The window's inner size in points.
    pub window: (u32, u32),
    /// Render this many frames after the scene is ready, then exit (for tests and benchmarks).
    pub frames: Option<u32>,
    /// With `frames`: save the window's image here before exiting.
    pub screenshot: Option<PathBuf>,
    /// Draw the background star field and the ionizing stars.
    pub stars: bool,
}

/// Whether wgpu can find any adapter at all (decides between wgpu and OpenGL painting).
fn wgpu_adapter_exists() -> bool {
    let instance =
        eframe::wgpu::Instance::new(eframe::wgpu::InstanceDescriptor::new_without_display_handle_from_env());
    pollster::block_on(instance.request_adapter(&eframe::wgpu::RequestAdapterOptions::default())).is_ok()
}

/// Opens the window and runs until it is closed.
pub fn run(options: ViewerOptions) -> Result<(), String> {
    scene::check_viewable(&options.scene)?;
    let use_wgpu = wgpu_adapter_exists();
    let mut native = eframe::NativeOptions {
        viewport: egui::ViewportBuilder::default()
            .with_inner_size([options.window.0 as f32, options.window.1 as f32])
            .with_title("nebula"),
        renderer: if use_wgpu { eframe::Renderer::Wgpu } else { eframe::Renderer::Glow },
        ..Default::default()
    };
    // The nebula's volumes and buffers are large: ask for what the adapter can do.
    if let eframe::egui_wgpu::WgpuSetup::CreateNew(create) = &mut native.wgpu_options.wgpu_setup {
        create.device_descriptor = Arc::new(|adapter| eframe::wgpu::DeviceDescriptor {
            label: Some("nebula viewer"),
            required_limits: adapter.limits(),
            ..Default::default()
        });
    }
    let options = ViewerOptions { backend: if use_wgpu { options.backend } else { Backend::Cpu }, ..options };
    let failure = Arc::new(std::sync::Mutex::new(None));
    let failure_app = Arc::clone(&failure);
    eframe::run_native(
        "nebula",
        native,
        Box::new(move |cc| {
            Ok(Box::new(
                app::ViewerApp::new(cc, options, failure_app)
                    .map_err(|e| -> Box<dyn std::error::Error + Send + Sync> { e.into() })?,
            ))
        }),
    )
    .map_err(|e| format!("the window could not be opened: {e}"))?;
    match failure.lock().unwrap_or_else(|p| p.into_inner()).take() {
        Some(error) => Err(error),
        None => Ok(()),
    }
}

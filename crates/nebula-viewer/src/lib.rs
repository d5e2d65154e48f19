//! `nebula view`: explore a nebula live, from any viewpoint, outside and inside the gas.
//!
//! A winit window (through eframe) with an egui panel. Where wgpu finds a hardware adapter (or,
//! with `--gpu`, any adapter), the nebula is generated, baked and ray cast on the GPU with
//! `nebula-gpu` on the window's own device; otherwise (or with `--cpu`) the fast CPU pipeline
//! renders it on worker threads, at reduced resolution while the view moves and at full size once
//! it is still, and egui paints with OpenGL where there is no GPU (with wgpu where a GPU, or no
//! OpenGL library, is there).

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
    /// The GPU where there is a hardware adapter, else the CPU: a software rasteriser posing as
    /// a GPU (lavapipe, llvmpipe, SwiftShader, WARP) casts a frame of the default look in
    /// seconds, where the CPU caster is live.
    #[default]
    Auto,
    /// The CPU caster even where there is a GPU.
    Cpu,
    /// The GPU path on whatever adapter there is, a software one included (`--gpu`).
    Gpu,
}

/// What [`Backend::Auto`] and the others come to on this machine: the back end to draw with,
/// and why the GPU was passed over, if it was.
fn resolve_backend(
    asked: Backend,
    adapter: Option<&AdapterSeen>,
) -> Result<(Backend, Option<String>), String> {
    match (asked, adapter) {
        (Backend::Cpu, _) => Ok((Backend::Cpu, None)),
        (Backend::Gpu, None) => {
            Err("--gpu: wgpu found no adapter (no Vulkan, Metal, DX12 or GL device); drop --gpu to \
                 draw on the CPU"
                .into())
        }
        (Backend::Gpu, Some(_)) => Ok((Backend::Gpu, None)),
        (Backend::Auto, None) => Ok((Backend::Cpu, None)),
        (Backend::Auto, Some(seen)) if seen.software => Ok((
            Backend::Cpu,
            Some(format!(
                "the only GPU adapter, {}, is a software rasteriser: drawing on the CPU caster \
                 (--gpu uses the adapter anyway)",
                seen.name
            )),
        )),
        (Backend::Auto, Some(_)) => Ok((Backend::Gpu, None)),
    }
}

/// The adapter wgpu would give the window, as far as choosing a back end needs.
#[derive(Debug, Clone, PartialEq, Eq)]
struct AdapterSeen {
    name: String,
    /// A rasteriser on the CPU rather than a GPU.
    software: bool,
}

/// Whether an adapter is a software rasteriser: wgpu calls lavapipe, SwiftShader and WARP
/// `DeviceType::Cpu`; Mesa's llvmpipe and softpipe behind GL are named, not always typed, so
/// the name is read too.
fn is_software(device_type: eframe::wgpu::DeviceType, name: &str) -> bool {
    let name = name.to_ascii_lowercase();
    device_type == eframe::wgpu::DeviceType::Cpu
        || ["llvmpipe", "lavapipe", "softpipe", "swiftshader", "microsoft basic render"]
            .iter()
            .any(|soft| name.contains(soft))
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
    /// With `frames`: turn the camera this many degrees about its target after each frame, so
    /// that every timed frame is a new view (fps while orbiting).
    pub orbit_degrees: Option<f32>,
    /// With `orbit_degrees`: cast the timed frames as while the view moves, at the reduced
    /// resolution that holds the moving frame time, then stop and time the wait for the first
    /// full-size frame.
    pub moving: bool,
    /// Draw the background star field and the ionizing stars.
    pub stars: bool,
}

/// Checks that there is an X display to open the window on (`set` says which variables are set
/// and not empty). The window is X11's only (the build leaves winit's Wayland out, to keep it
/// lean), so a Wayland session without XWayland is told so now, in one line, rather than by
/// winit's three once the window opens.
fn display_to_open(set: impl Fn(&str) -> bool) -> Result<(), String> {
    if set("DISPLAY") {
        return Ok(());
    }
    if set("WAYLAND_DISPLAY") || set("WAYLAND_SOCKET") {
        return Err("no X display: WAYLAND_DISPLAY is set but DISPLAY is not, and this viewer opens \
                    X11 windows only (run it under XWayland, which most Wayland desktops start and \
                    name in DISPLAY, or under xvfb-run)"
            .into());
    }
    Err("no display to open a window on: DISPLAY and WAYLAND_DISPLAY are unset \
         (run it in a desktop session or under xvfb-run; `nebula render` needs no display)"
        .into())
}

/// A library's message without the source locations some put in it (`os error at
/// /root/.cargo/registry/.../mod.rs:765: reason`), which mean nothing to a user.
fn without_source_paths(message: &str) -> String {
    let mut out = String::new();
    let mut rest = message;
    while let Some(at) = rest.find(" at /") {
        let tail = &rest[at + 4..];
        // The location ends at ".rs:LINE:" (or ".rs:LINE" at the end).
        let Some(rs) = tail.find(".rs:") else { break };
        let after = &tail[rs + 4..];
        let digits = after.bytes().take_while(u8::is_ascii_digit).count();
        if digits == 0 {
            break;
        }
        out.push_str(&rest[..at]);
        rest = &after[digits..];
    }
    out.push_str(rest);
    out
}

/// The adapter wgpu finds, if any, asked as eframe asks for the window's (high performance
/// first, so a hardware GPU before a software one): decides the back end and the painting.
fn wgpu_adapter() -> Option<AdapterSeen> {
    let instance =
        eframe::wgpu::Instance::new(eframe::wgpu::InstanceDescriptor::new_without_display_handle_from_env());
    let options = eframe::wgpu::RequestAdapterOptions {
        power_preference: eframe::wgpu::PowerPreference::HighPerformance,
        ..Default::default()
    };
    pollster::block_on(instance.request_adapter(&options)).ok().map(|adapter| {
        let info = adapter.get_info();
        AdapterSeen { software: is_software(info.device_type, &info.name), name: info.name }
    })
}

/// Whether an OpenGL library is there to load (EGL or GLX, as eframe's OpenGL painting asks):
/// asked before the window opens, since a process opens its window once and cannot try again.
fn opengl_installed() -> bool {
    #[cfg(unix)]
    {
        ["libEGL.so.1", "libGL.so.1"].iter().any(|name| {
            let name = std::ffi::CString::new(*name).expect("no NUL in a library name");
            // SAFETY: the name is a NUL-terminated string, and a library opened is closed again.
            unsafe {
                let handle = libc::dlopen(name.as_ptr(), libc::RTLD_LAZY | libc::RTLD_LOCAL);
                if !handle.is_null() {
                    libc::dlclose(handle);
                }
                !handle.is_null()
            }
        })
    }
    #[cfg(not(unix))]
    false
}

/// Opens the window and runs until it is closed.
pub fn run(options: ViewerOptions) -> Result<(), String> {
    scene::check_viewable(&options.scene)?;
    display_to_open(|name| std::env::var_os(name).is_some_and(|v| !v.is_empty()))?;
    let adapter = wgpu_adapter();
    let (backend, passed_over) = resolve_backend(options.backend, adapter.as_ref())?;
    if let Some(why) = passed_over {
        // Never a panic for want of a stderr.
        use std::io::Write;
        let _ = writeln!(std::io::stderr(), "nebula view: {why}");
    }
    let options = ViewerOptions { backend, ..options };
    // GPU frames need wgpu. CPU frames where the only adapter is a software one (no GPU: Mesa's
    // lavapipe) are painted with OpenGL where its library is installed, through llvmpipe, whose
    // pass costs far less: orbiting at 12.8 and 13.0 fps against 8.3 and 9.8 in one session
    // (`BENCHMARKS.md`). Beside a real GPU, wgpu paints them as before.
    let software = adapter.as_ref().is_some_and(|seen| seen.software);
    let renderer = match adapter {
        None => eframe::Renderer::Glow,
        Some(_) if backend == Backend::Cpu && software && opengl_installed() => eframe::Renderer::Glow,
        Some(_) => eframe::Renderer::Wgpu,
    };
    let failure = Arc::new(std::sync::Mutex::new(None));
    let failure_app = Arc::clone(&failure);
    eframe::run_native(
        "nebula",
        native_options(&options, renderer),
        Box::new(move |cc| {
            Ok(Box::new(
                app::ViewerApp::new(cc, options, failure_app)
                    .map_err(|e| -> Box<dyn std::error::Error + Send + Sync> { e.into() })?,
            ))
        }),
    )
    .map_err(|e| format!("the window could not be opened: {}", without_source_paths(&e.to_string())))?;
    match failure.lock().unwrap_or_else(|p| p.into_inner()).take() {
        Some(error) => Err(error),
        None => Ok(()),
    }
}

/// The window's options, painted by `renderer`.
fn native_options(options: &ViewerOptions, renderer: eframe::Renderer) -> eframe::NativeOptions {
    let mut native = eframe::NativeOptions {
        viewport: egui::ViewportBuilder::default()
            .with_inner_size([options.window.0 as f32, options.window.1 as f32])
            .with_title("nebula"),
        renderer,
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
    native
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_wayland_session_without_xwayland_is_told_so() {
        let with = |names: &'static [&'static str]| move |name: &str| names.contains(&name);
        assert_eq!(display_to_open(with(&["DISPLAY"])), Ok(()));
        assert_eq!(display_to_open(with(&["DISPLAY", "WAYLAND_DISPLAY"])), Ok(()));
        let wayland = display_to_open(with(&["WAYLAND_DISPLAY"])).unwrap_err();
        assert!(wayland.starts_with("no X display: WAYLAND_DISPLAY is set") && !wayland.contains('\n'));
        assert!(display_to_open(with(&["WAYLAND_SOCKET"])).unwrap_err().starts_with("no X display"));
        assert!(display_to_open(with(&[])).unwrap_err().starts_with("no display to open a window on"));
    }

    #[test]
    fn software_adapters_are_known_by_type_or_name() {
        use eframe::wgpu::DeviceType;
        assert!(is_software(DeviceType::Cpu, "llvmpipe (LLVM 15.0.6, 256 bits)"));
        assert!(is_software(DeviceType::Other, "llvmpipe (LLVM 15.0.6, 256 bits)"));
        assert!(is_software(DeviceType::Cpu, "Microsoft Basic Render Driver"));
        assert!(is_software(DeviceType::VirtualGpu, "SwiftShader Device (Subzero)"));
        assert!(!is_software(DeviceType::DiscreteGpu, "NVIDIA H100 80GB HBM3"));
        assert!(!is_software(DeviceType::IntegratedGpu, "AMD Radeon Graphics (RADV RENOIR)"));
    }

    #[test]
    fn the_default_passes_over_a_software_adapter_and_gpu_takes_it() {
        let soft = AdapterSeen { name: "llvmpipe (LLVM 15.0.6, 256 bits)".into(), software: true };
        let hard = AdapterSeen { name: "NVIDIA H100".into(), software: false };
        let (backend, why) = resolve_backend(Backend::Auto, Some(&soft)).unwrap();
        assert_eq!(backend, Backend::Cpu);
        assert!(why.unwrap().contains("llvmpipe"));
        assert_eq!(resolve_backend(Backend::Auto, Some(&hard)).unwrap(), (Backend::Gpu, None));
        assert_eq!(resolve_backend(Backend::Auto, None).unwrap(), (Backend::Cpu, None));
        assert_eq!(resolve_backend(Backend::Gpu, Some(&soft)).unwrap(), (Backend::Gpu, None));
        assert_eq!(resolve_backend(Backend::Cpu, Some(&hard)).unwrap(), (Backend::Cpu, None));
        assert!(resolve_backend(Backend::Gpu, None).unwrap_err().starts_with("--gpu: "));
    }

    #[test]
    fn source_locations_are_taken_out_of_library_messages() {
        let winit = "winit EventLoopError: os error at /root/.cargo/registry/src/index.crates.io-1949cf8c6b5b557f/winit-0.30.13/src/platform_impl/linux/mod.rs:765: neither WAYLAND_DISPLAY nor DISPLAY is set.";
        assert_eq!(
            without_source_paths(winit),
            "winit EventLoopError: os error: neither WAYLAND_DISPLAY nor DISPLAY is set."
        );
        assert_eq!(without_source_paths("looked at /tmp/x"), "looked at /tmp/x");
    }
}

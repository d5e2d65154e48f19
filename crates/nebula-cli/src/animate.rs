//! `nebula animate`: frames of an animation (`nebula::params::animation`), each a pure function
//! of the scene and its time, so that any range of them renders the same bytes on any machine;
//! written as images, or piped to ffmpeg as a video.

use std::io::{Read, Write};
use std::path::{Path, PathBuf};
use std::process::{Child, ChildStdin, Command, Stdio};
use std::time::Instant;

use nebula::Scene;
use nebula::io::AtomicFile;
use nebula::memory::{self, Peak};
use nebula::params::animation::Moment;
use nebula::pipeline::{Animated, Lighting, streams_unless};

use crate::args::AnimateArgs;
use crate::config::{self, Opening};
use crate::jobs::{Failure, Still, open_device, open_scene_output, prepare, save_scene};
use crate::report::Reporter;

/// `nebula animate`.
pub fn run(args: AnimateArgs, given: &[String]) -> Result<(), Failure> {
    if args.output.is_none() && args.video.is_none() {
        return Err(Failure(
            "--output: expected -o DIR/frame-%04d.png (or .exr), --video FILE.mp4, or both".into(),
        ));
    }
    // The scene, with the camera where the animation starts.
    let flags = config::SceneFlags::with_view(&args.gas, &args.bake, &args.view, given);
    let opening = config::open(args.scene.as_deref(), flags, (None, None), args.no_stars)?;
    let options = opening.options(opening.render.fronts > 0.0);
    let Opening { source, camera, render, tone, animation, framed, sky, spikes, .. } = opening;
    let gas = source.gas().cloned().expect("an animation's gas is generated");
    let Lighting { emission, auto_stars, .. } = source.lighting().expect("generated gas is lit").clone();
    let scene = Scene { sky, spikes, gas, emission, camera, render, tone, animation };
    let mut animation = scene.animation.clone().unwrap_or_default();
    animation.orbit = args.orbit.unwrap_or(animation.orbit);
    animation.duration = args.duration.unwrap_or(animation.duration);
    animation.fps = args.fps.unwrap_or(animation.fps);
    animation.validate(scene.emission.stars.len() + auto_stars)?;
    let count = animation.frame_count();
    let range = match args.frames {
        None => 0..count,
        Some(r) if u64::from(r.start) < r.end && r.end <= u64::from(count) => r.start..r.end as u32,
        Some(r) => {
            return Err(Failure(format!(
                "--frames: expected a range A..B with A < B, within the animation's {count} frames (0..{count}), got {}..{}",
                r.start, r.end
            )));
        }
    };
    let frames = args
        .output
        .as_deref()
        .map(|p| Frames::new(p, args.encoding.bit_depth, args.encoding.exr_precision))
        .transpose()?;
    if frames.is_none() && args.encoding.exr_precision.is_some() {
        return Err(Failure("--exr-precision: only for EXR frames (-o DIR/frame-%04d.exr)".into()));
    }
    let (width, height) = (scene.render.width, scene.render.height);
    let video_spec = args
        .video
        .as_deref()
        .map(|p| {
            VideoSpec::new(
                p,
                args.ffmpeg_args.as_deref(),
                (width, height),
                animation.fps,
                args.encoding.bit_depth == Some(16),
            )
        })
        .transpose()?;

    // Memory: the light and one image; with moving stars the density is kept for each frame's bake.
    let low_memory = args.memory.low_memory;
    let source = source.low_memory(low_memory)?;
    if animation.moves_stars() {
        let why =
            (true, "keys that move the stars (each frame is baked from the gas held whole)", "fixed stars");
        streams_unless(&[why], low_memory, || false)?;
        let size = scene.gas.size;
        memory::check_fits(size, &[Peak::Rebaking], Some((width, height)), || format!("--size {size}"))?;
    } else {
        source.check_job(&options, args.gpu, Some((width, height)))?;
    }
    let device = open_device(args.gpu, scene.emission.method, args.view.look.caster)?;
    let scene_output = args.save_scene.as_deref().map(open_scene_output).transpose()?;
    if let Some(frames) = &frames {
        frames.make_folder()?;
    }
    let mut video = video_spec.map(VideoSpec::start).transpose()?;

    let report = Reporter::new(args.report.quiet, args.report.timings);
    let rays = u64::from(width) * u64::from(height) * u64::from(range.end - range.start);
    report.announce_cast(rays, scene.render.step, device.is_some());
    // Prepared once, or (where keys move the stars) baked again from the gas for the frames.
    // The device opened above serves the first preparation; each later bake opens its own.
    let mut opened = device;
    let mut prepare_nebula = |source, options| {
        let device = match opened.take() {
            Some(device) => Ok(Some(device)),
            None => open_device(args.gpu, scene.emission.method, args.view.look.caster),
        };
        device
            .and_then(|device| prepare(device, source, options, &report))
            .map_err(|f| nebula::Error::refused(f.0))
    };
    let mut animated = Animated::new(source, options, animation.moves_stars(), &mut prepare_nebula, &report)?;
    let start_camera = match framed {
        true => animated.frame(&scene.camera, width as f32 / height as f32, &report),
        false => scene.camera.clone(),
    };
    let placed = animated.emission().map(|e| e.stars.iter().map(|s| s.position).collect::<Vec<_>>());
    let start = Moment {
        eye: start_camera.eye,
        target: start_camera.target,
        up: start_camera.up,
        fov: start_camera.fov_y_degrees,
        exposure: scene.tone.exposure,
        stars: placed,
    };
    let placed_bake = animated.emission().cloned();
    save_scene(scene_output, || {
        Some(Scene {
            emission: placed_bake?,
            camera: start_camera.clone(),
            animation: Some(animation.clone()),
            ..scene.clone()
        })
    })?;
    // Every frame's camera checked before any is rendered.
    let moments: Vec<Moment> = range.clone().map(|k| animation.at(animation.time_of(k), &start)).collect();
    for (k, m) in range.clone().zip(&moments) {
        m.camera().validate().map_err(|e| {
            Failure(format!("frame {k} (at {} s): {}", animation.time_of(k), Failure::from(e)))
        })?;
    }

    // Metered on the first frame (whichever frames this run renders), so shards agree and the
    // exposure's keys act on one gain.
    let gain = match scene.tone.meter {
        true => {
            let first = animation.at(animation.time_of(0), &start);
            let nebula = animated.at(&first, &mut prepare_nebula)?;
            nebula.metering_gain(&first.camera(), &scene.render, &report)?
        }
        false => 1.0,
    };
    let started = Instant::now();
    let total = range.len();
    for (done, (k, moment)) in range.clone().zip(&moments).enumerate() {
        report.label(progress_label(k, done, total, started));
        let nebula = animated.at(moment, &mut prepare_nebula)?;
        let image = report.frame(|| nebula.render(&moment.camera(), &scene.render, &report))?;
        let tone = nebula::ToneParams { exposure: moment.exposure, ..scene.tone.clone() }.with_gain(gain);
        if let Some(frames) = &frames {
            report.stage("write", || frames.write(k, &image, &tone))?;
        }
        if let Some(video) = &mut video {
            report.stage("encode", || video.push(&image, &tone))?;
        }
    }
    if let Some(video) = video {
        report.stage("video", || video.finish())?;
    }
    report.print_timings();
    Ok(())
}

/// "frame 12 (3/40, 1m20s left)" for the progress bars.
fn progress_label(frame: u32, done: usize, total: usize, started: Instant) -> String {
    let left = if done == 0 {
        String::new()
    } else {
        let seconds = started.elapsed().as_secs_f64() / done as f64 * (total - done) as f64;
        format!(", {}m{:02}s left", (seconds / 60.0) as u64, (seconds % 60.0) as u64)
    };
    format!("frame {frame} ({}/{total}{left})", done + 1)
}

/// Where the frames go: a name pattern with one `%d` or `%0Nd`.
struct Frames {
    pattern: PathBuf,
    still: Still,
}

impl Frames {
    fn new(
        pattern: &Path,
        bit_depth: Option<u8>,
        exr_precision: Option<nebula::io::exr::Precision>,
    ) -> Result<Self, Failure> {
        let still = Still::for_output(pattern, bit_depth, exr_precision)?;
        let name = pattern.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
        if number_format(&name).is_none() {
            return Err(Failure(format!(
                "--output: expected a file name with one %d or %0Nd for the frame number (frame-%04d.png), got {}",
                pattern.display()
            )));
        }
        Ok(Frames { pattern: pattern.to_path_buf(), still })
    }

    /// Makes the frames' folder if it is missing, and proves it can be written.
    fn make_folder(&self) -> Result<(), Failure> {
        let folder = match self.pattern.parent() {
            Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
            _ => PathBuf::from("."),
        };
        std::fs::create_dir_all(&folder)
            .map_err(|e| Failure(format!("--output {}: cannot make the folder: {e}", folder.display())))?;
        let probe = AtomicFile::create(self.path(0))
            .map_err(|e| Failure(format!("--output {}: cannot write there: {e}", folder.display())))?;
        drop(probe);
        Ok(())
    }

    fn path(&self, frame: u32) -> PathBuf {
        let name = self.pattern.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
        let (before, width, after) = number_format(&name).expect("checked in new");
        self.pattern.with_file_name(format!("{before}{frame:0width$}{after}"))
    }

    fn write(&self, frame: u32, image: &nebula::Image, tone: &nebula::ToneParams) -> Result<(), Failure> {
        let path = self.path(frame);
        let output = AtomicFile::create(&path).map_err(|e| Failure(format!("--output {e}")))?;
        // Frames are many and the video is the product: their PNGs are deflated fast.
        Ok(self.still.write_deflated(output, image, tone, nebula::io::png::Deflate::Fast)?)
    }
}

/// The text before a name's one `%d` or `%0Nd` (N from 1 to 9), N, and the text after.
fn number_format(name: &str) -> Option<(&str, usize, &str)> {
    let at = name.find('%')?;
    let rest = &name[at + 1..];
    let (width, after) = match rest.strip_prefix('d') {
        Some(after) => (1, after),
        None => {
            let digits = rest.strip_prefix('0')?;
            let width = digits.chars().next()?.to_digit(10).filter(|&d| d >= 1)? as usize;
            (width, digits[1..].strip_prefix('d')?)
        }
    };
    (!after.contains('%') && !name[..at].contains('%')).then_some((&name[..at], width, after))
}

/// A video to make: checked before any rendering.
struct VideoSpec {
    path: PathBuf,
    format: &'static str,
    codec_args: Vec<String>,
    size: (u32, u32),
    fps: f32,
    sixteen: bool,
}

impl VideoSpec {
    fn new(
        path: &Path,
        user_args: Option<&str>,
        size: (u32, u32),
        fps: f32,
        sixteen: bool,
    ) -> Result<Self, Failure> {
        let extension =
            path.extension().map(|e| e.to_string_lossy().to_ascii_lowercase()).unwrap_or_default();
        let (format, default_args): (&str, &[&str]) = match extension.as_str() {
            "mp4" => ("mp4", &["-c:v", "libx264", "-pix_fmt", "yuv420p"]),
            "mov" => ("mov", &["-c:v", "libx264", "-pix_fmt", "yuv420p"]),
            "mkv" => ("matroska", &["-c:v", "libx264", "-pix_fmt", "yuv420p"]),
            "webm" => ("webm", &["-c:v", "libvpx-vp9", "-pix_fmt", "yuv420p"]),
            _ => {
                return Err(crate::jobs::wrong_extension("--video", path, ".mp4, .mov, .mkv or .webm"));
            }
        };
        let codec_args: Vec<String> = match user_args {
            Some(a) => a.split_whitespace().map(str::to_string).collect(),
            None => {
                // 4:2:0 chroma halves both sides.
                if size.0 % 2 == 1 || size.1 % 2 == 1 {
                    return Err(Failure(format!(
                        "--width, --height: a yuv420p video needs an even width and height, got {}x{}",
                        size.0, size.1
                    )));
                }
                default_args.iter().map(|s| s.to_string()).collect()
            }
        };
        // ffmpeg must be there before anything is rendered.
        match Command::new("ffmpeg").arg("-version").stdout(Stdio::null()).stderr(Stdio::null()).status() {
            Ok(status) if status.success() => {}
            _ => {
                return Err(Failure(
                    "--video: ffmpeg is not on PATH; install it (Debian, Ubuntu: apt install ffmpeg) or write frames with -o"
                        .into(),
                ));
            }
        }
        Ok(VideoSpec { path: path.to_path_buf(), format, codec_args, size, fps, sixteen })
    }

    /// Opens the video's temporary file and starts ffmpeg writing into it, frames from stdin.
    fn start(self) -> Result<Video, Failure> {
        let mut output = AtomicFile::create(&self.path).map_err(|e| Failure(format!("--video {e}")))?;
        let temp = output.external_path().map_err(|e| Failure(format!("--video {e}")))?;
        let (width, height) = self.size;
        let mut child = Command::new("ffmpeg")
            .args(["-hide_banner", "-loglevel", "error", "-nostdin", "-y", "-f", "rawvideo"])
            .args(["-pix_fmt", if self.sixteen { "rgb48le" } else { "rgb24" }])
            .args(["-s", &format!("{width}x{height}"), "-framerate", &self.fps.to_string(), "-i", "-"])
            .args(&self.codec_args)
            .args(["-f", self.format])
            .arg(&temp)
            .stdin(Stdio::piped())
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .map_err(|e| Failure(format!("--video: cannot start ffmpeg: {e}")))?;
        let stdin = child.stdin.take();
        // Drained on its own thread, so that a chatty ffmpeg never blocks on a full pipe.
        let mut stderr = child.stderr.take().expect("piped");
        let errors = std::thread::spawn(move || {
            let mut text = String::new();
            let _ = stderr.read_to_string(&mut text);
            text
        });
        Ok(Video { child, stdin, output, errors, sixteen: self.sixteen })
    }
}

/// ffmpeg encoding frames into the video's temporary file.
struct Video {
    child: Child,
    stdin: Option<ChildStdin>,
    output: AtomicFile,
    errors: std::thread::JoinHandle<String>,
    sixteen: bool,
}

impl Video {
    /// Sends one frame, tone mapped as a PNG frame would be.
    fn push(&mut self, image: &nebula::Image, tone: &nebula::ToneParams) -> Result<(), Failure> {
        let bytes: Vec<u8> = if self.sixteen {
            nebula::tonemap::to_rgb16(image, tone)?.iter().flat_map(|v| v.to_le_bytes()).collect()
        } else {
            nebula::tonemap::to_rgb8(image, tone)?
        };
        let stdin = self.stdin.as_mut().expect("open until finish");
        if stdin.write_all(&bytes).is_err() {
            // ffmpeg has stopped reading: it failed, and says why.
            self.stdin = None;
            let _ = self.child.wait();
            return Err(self.failure());
        }
        Ok(())
    }

    fn failure(&mut self) -> Failure {
        let errors = std::mem::replace(&mut self.errors, std::thread::spawn(String::new));
        let text = errors.join().unwrap_or_default();
        let last =
            text.lines().rev().find(|l| !l.trim().is_empty()).unwrap_or("no message").trim().to_string();
        Failure(format!("--video: ffmpeg failed: {last}"))
    }

    /// Closes ffmpeg's input, waits for it, and moves the video into place if it succeeded.
    fn finish(mut self) -> Result<(), Failure> {
        drop(self.stdin.take());
        let status = self.child.wait().map_err(|e| Failure(format!("--video: ffmpeg: {e}")))?;
        if !status.success() {
            return Err(self.failure());
        }
        Ok(self.output.commit()?)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn frame_numbers_are_formatted_as_printf_would() {
        assert_eq!(number_format("frame-%04d.png"), Some(("frame-", 4, ".png")));
        assert_eq!(number_format("%d.exr"), Some(("", 1, ".exr")));
        for bad in ["frame.png", "f-%4d.png", "f-%00d.png", "%d-%d.png", "f-%s.png", "f%%d.png"] {
            assert_eq!(number_format(bad), None, "{bad}");
        }
        let frames =
            Frames { pattern: PathBuf::from("out/f-%03d.png"), still: Still::Png { sixteen: false } };
        assert_eq!(frames.path(7), PathBuf::from("out/f-007.png"));
        assert_eq!(frames.path(12345), PathBuf::from("out/f-12345.png"));
    }
}

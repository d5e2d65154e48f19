//! Screenshots, and the unattended `--frames` harness that tests and benchmarks drive the
//! window with: count finished pictures, save the window, report the frame times, close.

use std::path::{Path, PathBuf};
use std::time::Duration;

use super::ViewerApp;

impl ViewerApp {
    /// Saves the window's next frame as a PNG: at `path`, or at the first free numbered name.
    pub(super) fn request_screenshot(&mut self, ctx: &egui::Context, path: Option<PathBuf>) {
        let path = path.unwrap_or_else(|| next_screenshot_path(&mut self.screenshot_count, |p| p.exists()));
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

    /// Takes saved screenshots; the one `--screenshot` asked for ends an unattended run.
    pub(super) fn collect_screenshots(&mut self, ctx: &egui::Context) {
        while let Ok(saved) = self.screenshot_done.try_recv() {
            match saved {
                Ok(path) => {
                    self.status_line(format!("saved {}", path.display()));
                    if self.screenshot.as_ref() == Some(&path) {
                        self.finish_unattended(ctx);
                    }
                }
                Err(e) => self.error = Some(e),
            }
        }
    }

    /// With `--frames`: ends the run on its first error (which [`crate::run`] reports), and once
    /// enough pictures of the nebula are done, saves the screenshot or closes. Returns whether
    /// the window is closing.
    pub(super) fn drive_unattended(&mut self, ctx: &egui::Context) -> bool {
        let Some(frames) = self.frames else {
            return false;
        };
        if let Some(error) = &self.error {
            self.failure.lock().unwrap_or_else(|p| p.into_inner()).get_or_insert_with(|| error.clone());
            ctx.send_viewport_cmd(egui::ViewportCommand::Close);
            return true;
        }
        // --frames counts finished pictures of the nebula, not passes of the UI.
        // Moving, the run also waits for the full-size frame after the orbit stops.
        let refined = !self.moving || self.refined_after.is_some();
        if !self.screenshot_requested && self.ready && self.frame_times.len() >= frames as usize && refined {
            self.screenshot_requested = true;
            match self.screenshot.clone() {
                Some(path) => self.request_screenshot(ctx, Some(path)),
                None => self.finish_unattended(ctx),
            }
        }
        false
    }

    fn finish_unattended(&mut self, ctx: &egui::Context) {
        // Never a panic for want of a stderr.
        use std::io::Write;
        if let Some(line) = frame_summary(&self.frame_times, self.engine.name()) {
            let _ = writeln!(std::io::stderr(), "{line}");
        }
        if let (true, Some(refined)) = (self.moving, self.refined_after) {
            let _ = writeln!(std::io::stderr(), "{}", moving_summary(&self.moving_scales, refined));
        }
        ctx.send_viewport_cmd(egui::ViewportCommand::Close);
    }
}

/// The first `nebula-screenshot-K.png` after `count` that does not exist yet: screenshots of
/// earlier sessions are kept.
pub(super) fn next_screenshot_path(count: &mut u32, exists: impl Fn(&Path) -> bool) -> PathBuf {
    loop {
        *count += 1;
        let path = PathBuf::from(format!("nebula-screenshot-{count}.png"));
        if !exists(&path) {
            return path;
        }
    }
}

/// What the frames cost, as one line for stderr (benchmarks read it); `None` for no frames.
pub(super) fn frame_summary(times: &[Duration], backend: &str) -> Option<String> {
    if times.is_empty() {
        return None;
    }
    let mut sorted = times.to_vec();
    sorted.sort();
    let median = sorted[sorted.len() / 2];
    Some(format!(
        "frames: {} on the {backend}, median frame {:.2} ms ({:.1} fps), fastest {:.2} ms",
        times.len(),
        median.as_secs_f64() * 1e3,
        1.0 / median.as_secs_f64().max(1e-9),
        sorted[0].as_secs_f64() * 1e3
    ))
}

/// The moving frames' resolution and the wait for full size after they stop, as one line.
pub(super) fn moving_summary(scales: &[f32], refined: Duration) -> String {
    let mut sorted = scales.to_vec();
    sorted.sort_by(f32::total_cmp);
    let median = sorted.get(sorted.len() / 2).copied().unwrap_or(1.0);
    format!(
        "moving: cast at {:.0} % of the view's side (median), full size {:.0} ms after the last move",
        median * 100.0,
        refined.as_secs_f64() * 1e3
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_summary_reports_the_median_and_the_fastest() {
        assert_eq!(frame_summary(&[], "CPU"), None);
        let times = [30, 10, 20, 50, 40].map(Duration::from_millis);
        assert_eq!(
            frame_summary(&times, "CPU").unwrap(),
            "frames: 5 on the CPU, median frame 30.00 ms (33.3 fps), fastest 10.00 ms"
        );
    }

    #[test]
    fn screenshots_take_the_first_free_number() {
        let taken = [PathBuf::from("nebula-screenshot-1.png"), PathBuf::from("nebula-screenshot-2.png")];
        let mut count = 0;
        let path = next_screenshot_path(&mut count, |p| taken.iter().any(|t| t == p));
        assert_eq!(path, PathBuf::from("nebula-screenshot-3.png"));
        assert_eq!(count, 3);
        assert_eq!(next_screenshot_path(&mut count, |_| false), PathBuf::from("nebula-screenshot-4.png"));
    }
}

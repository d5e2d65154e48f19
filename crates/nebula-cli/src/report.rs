//! What the user sees while a job runs: progress bars on stderr for stages that take over a
//! second (only on a terminal, never with --quiet), and stage timings with --timings.

use std::io::IsTerminal;
use std::sync::Mutex;
use std::time::{Duration, Instant};

use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use nebula::{Progress, Stage};

/// A bar appears once its stage has run this long.
const SHOW_AFTER: Duration = Duration::from_secs(1);

/// What one core of the CPU caster takes per sample of [`most_samples`], at the default look's
/// pace (detail and fronts shaded at every sample): its 1024×768 frame at 256³ casts in 2.7 s on
/// two cores, for 2.7e8 such samples (BENCHMARKS.md, issue 12). The thesis's look is seven times
/// faster, so for it the note is generous.
const SECONDS_PER_SAMPLE: f64 = 20e-9;

/// A cast expected to take longer than this is announced with its estimate.
const ANNOUNCE_AFTER_S: f64 = 60.0;

/// The most samples `rays` rays can take through the cube at `step`: its diagonal, 2√3, each.
pub fn most_samples(rays: u64, step: f32) -> f64 {
    rays as f64 * (2.0 * 3f64.sqrt() / f64::from(step)).ceil()
}

/// The note for a CPU cast of up to `samples` samples on `cores` cores, if it may be long.
pub fn long_cast_note(samples: f64, cores: usize) -> Option<String> {
    let seconds = samples * SECONDS_PER_SAMPLE / cores.max(1) as f64;
    if seconds < ANNOUNCE_AFTER_S {
        return None;
    }
    let time = if seconds < 2.0 * 3600.0 {
        format!("{:.0} minutes", (seconds / 60.0).ceil())
    } else {
        format!("{:.1} hours", seconds / 3600.0)
    };
    let cores = if cores == 1 { "1 core".to_string() } else { format!("{cores} cores") };
    Some(format!(
        "note: up to {samples:.1e} samples to cast; this may take about {time} on {cores} (Ctrl-C stops it)"
    ))
}

#[derive(Debug)]
struct Bar {
    bar: ProgressBar,
    started: Instant,
    shown: bool,
}

/// Progress bars and stage timings for one run.
#[derive(Debug)]
pub struct Reporter {
    quiet: bool,
    bars: bool,
    timings: bool,
    current: Mutex<Option<Bar>>,
    times: Mutex<Vec<(&'static str, Duration)>>,
    frames: Mutex<Vec<Duration>>,
    /// What the job ran on (the SIMD level, the GPU adapter), printed with the timings.
    notes: Mutex<Vec<(&'static str, String)>>,
    /// What the bars of the stages that follow are about (a face, a frame), before their stage.
    label: Mutex<Option<String>>,
    started: Instant,
}

impl Reporter {
    pub fn new(quiet: bool, timings: bool) -> Self {
        Reporter {
            quiet,
            bars: !quiet && std::io::stderr().is_terminal(),
            timings,
            current: Mutex::new(None),
            times: Mutex::new(Vec::new()),
            frames: Mutex::new(Vec::new()),
            notes: Mutex::new(vec![("simd", nebula::sys::simd::active().name().to_string())]),
            label: Mutex::new(None),
            started: Instant::now(),
        }
    }

    /// Runs one stage of the job and records its wall time.
    pub fn stage<T>(&self, name: &'static str, work: impl FnOnce() -> T) -> T {
        let start = Instant::now();
        let out = work();
        self.times.lock().expect("no panics while locked").push((name, start.elapsed()));
        out
    }

    /// Renders one frame and records its wall time.
    pub fn frame<T>(&self, work: impl FnOnce() -> T) -> T {
        let start = Instant::now();
        let out = work();
        self.frames.lock().expect("no panics while locked").push(start.elapsed());
        out
    }

    /// Says, unless quiet, how long a CPU cast of `rays` rays at `step` may take where that is
    /// long: a 16384² still or a tiny step should not start in silence.
    pub fn announce_cast(&self, rays: u64, step: f32, gpu: bool) {
        if self.quiet || gpu {
            return;
        }
        if let Some(note) = long_cast_note(most_samples(rays, step), rayon::current_num_threads()) {
            crate::say!("{note}");
        }
    }

    /// Names what the bars that follow are about ("face px 1/6"), until the next label.
    pub fn label(&self, text: String) {
        *self.label.lock().expect("no panics while locked") = Some(text);
    }

    /// Records what the job runs on, for the timings.
    pub fn note(&self, name: &'static str, text: String) {
        self.notes.lock().expect("no panics while locked").push((name, text));
    }

    /// Prints the timings, if asked for.
    pub fn print_timings(&self) {
        if !self.timings {
            return;
        }
        // A stage run once per face or frame is printed once, with its total time.
        let mut times: Vec<(&'static str, Duration, usize)> = Vec::new();
        for &(name, time) in self.times.lock().expect("no panics while locked").iter() {
            match times.iter_mut().find(|(n, _, _)| *n == name) {
                Some((_, total, count)) => {
                    *total += time;
                    *count += 1;
                }
                None => times.push((name, time, 1)),
            }
        }
        let mut frames = self.frames.lock().expect("no panics while locked").clone();
        for &(name, time, count) in &times {
            let runs = if count > 1 { format!(" ({count} runs)") } else { String::new() };
            crate::say!("{name:>10} {:>9.3} s{runs}", time.as_secs_f64());
            if name == "prepare" && !frames.is_empty() {
                frames.sort();
                let median = frames[frames.len() / 2];
                let rest = if frames.len() > 1 {
                    format!(" (median of {} frames; fastest {:.3} s)", frames.len(), frames[0].as_secs_f64())
                } else {
                    String::new()
                };
                crate::say!("{:>10} {:>9.3} s{rest}", "render", median.as_secs_f64());
            }
        }
        crate::say!("{:>10} {:>9.3} s", "total", self.started.elapsed().as_secs_f64());
        for (name, text) in self.notes.lock().expect("no panics while locked").iter() {
            crate::say!("{name:>10} {text}");
        }
    }
}

impl Progress for Reporter {
    fn start(&self, stage: Stage, total: u64) {
        if !self.bars {
            return;
        }
        let bar = ProgressBar::with_draw_target(Some(total), ProgressDrawTarget::hidden());
        bar.set_style(
            ProgressStyle::with_template("{msg:>24} [{bar:40}] {percent:>3}% {elapsed_precise} (eta {eta})")
                .expect("the template is valid")
                .progress_chars("=> "),
        );
        let label = self.label.lock().expect("no panics while locked").clone();
        bar.set_message(match label {
            Some(label) => format!("{label}: {}", stage.label()),
            None => stage.label().to_string(),
        });
        *self.current.lock().expect("no panics while locked") =
            Some(Bar { bar, started: Instant::now(), shown: false });
    }

    fn advance(&self, units: u64) {
        let mut current = self.current.lock().expect("no panics while locked");
        if let Some(bar) = current.as_mut() {
            bar.bar.inc(units);
            if !bar.shown && bar.started.elapsed() >= SHOW_AFTER {
                bar.bar.set_draw_target(ProgressDrawTarget::stderr());
                bar.shown = true;
            }
        }
    }

    fn step_took(&self, name: &'static str, took: Duration) {
        self.times.lock().expect("no panics while locked").push((name, took));
    }

    fn note(&self, name: &'static str, text: String) {
        Reporter::note(self, name, text);
    }

    fn finish(&self) {
        if let Some(bar) = self.current.lock().expect("no panics while locked").take() {
            bar.bar.finish_and_clear();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn long_casts_are_announced_and_short_ones_are_not() {
        // The default 1024×768 still at step 0.01: a few seconds, no note.
        assert_eq!(long_cast_note(most_samples(1024 * 768, 0.01), 2), None);
        // 16384² at the same step: 9.3e10 samples, 341 default frames of 2.7 s: 15 minutes.
        let note = long_cast_note(most_samples(16384 * 16384, 0.01), 2).unwrap();
        assert!(note.starts_with("note: up to 9.3e10 samples"), "{note}");
        assert!(note.contains("about 16 minutes on 2 cores"), "{note}");
        let days = long_cast_note(1e15, 1).unwrap();
        assert!(days.contains("hours on 1 core"), "{days}");
    }
}

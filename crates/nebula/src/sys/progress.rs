//! Progress reporting without IO: the library says how far it is, a front end decides how to show it.

use std::time::{Duration, Instant};

/// A pipeline stage, as reported to [`Progress::start`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[non_exhaustive]
pub enum Stage {
    /// Generating the gas densities.
    Generate,
    /// Baking the emission volume.
    Bake,
    /// Making the caster's copy of the light (slice by slice, where the volumes stream).
    Prepare,
    /// Ray casting the image.
    Render,
    /// Reading a volume file.
    Read,
    /// Writing a volume file.
    Write,
}

impl Stage {
    /// A short description for a progress line.
    pub fn label(self) -> &'static str {
        match self {
            Stage::Generate => "generating gas",
            Stage::Bake => "baking emission",
            Stage::Prepare => "preparing the caster's copy",
            Stage::Render => "rendering",
            Stage::Read => "reading",
            Stage::Write => "writing",
        }
    }
}

/// Receives progress from stages that run in parallel, hence `Sync`.
pub trait Progress: Sync {
    /// A stage begins with `total` units of work.
    fn start(&self, stage: Stage, total: u64) {
        let _ = (stage, total);
    }
    /// `units` more units are done.
    fn advance(&self, units: u64) {
        let _ = units;
    }
    /// The stage is over.
    fn finish(&self) {}
    /// A named step of a job (`generate`, `bake`, `frame`, `stars`) took `took`: front ends show
    /// these as timings.
    fn step_took(&self, name: &'static str, took: Duration) {
        let _ = (name, took);
    }
    /// Something worth telling about the job: a star as placed, the camera as framed, the device.
    fn note(&self, name: &'static str, text: String) {
        let _ = (name, text);
    }
}

/// Runs `work` as the named step of a job, telling `progress` how long it took.
pub fn timed<T>(progress: &dyn Progress, name: &'static str, work: impl FnOnce() -> T) -> T {
    let start = Instant::now();
    let out = work();
    progress.step_took(name, start.elapsed());
    out
}

/// Reports nothing.
#[derive(Debug, Clone, Copy, Default)]
pub struct Silent;

impl Progress for Silent {}

//! The two back ends behind the window: the GPU pipeline (`nebula-gpu`) on the window's own
//! device, and the fast CPU pipeline (`nebula::render::fast`) on worker threads. Long jobs (a new gas,
//! a CPU bake, a CPU frame) run off the UI thread; the picture on screen stays until their result
//! is ready.

use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::mpsc::{Receiver, Sender, channel};
use std::sync::{Arc, Condvar, Mutex};
use std::thread;
use std::time::{Duration, Instant};

use nebula::pipeline::{Lighting, Nebula, Options, Source};
use nebula::{Camera, Density, EmissionParams, GasParams, Progress, RenderParams, Stage, ToneParams};

/// How far the current background job is, readable from the UI thread.
#[derive(Debug, Default)]
pub struct JobProgress {
    stage: Mutex<Option<Stage>>,
    done: AtomicU64,
    total: AtomicU64,
}

impl JobProgress {
    /// The running stage's label and fraction done, if a job runs.
    pub fn status(&self) -> Option<(&'static str, f32)> {
        let stage = (*self.stage.lock().expect("no panics while locked"))?;
        let total = self.total.load(Ordering::Relaxed).max(1);
        Some((stage.label(), self.done.load(Ordering::Relaxed) as f32 / total as f32))
    }

    fn idle(&self) {
        *self.stage.lock().expect("no panics while locked") = None;
    }
}

impl Progress for JobProgress {
    fn start(&self, stage: Stage, total: u64) {
        self.done.store(0, Ordering::Relaxed);
        self.total.store(total, Ordering::Relaxed);
        *self.stage.lock().expect("no panics while locked") = Some(stage);
    }

    fn advance(&self, units: u64) {
        self.done.fetch_add(units, Ordering::Relaxed);
    }
}

/// A slot holding the latest request: a worker takes whatever is newest, so that a burst of
/// requests (a dragged star) costs one job, not one per frame.
struct Latest<T> {
    slot: Mutex<Option<T>>,
    ready: Condvar,
}

impl<T> Latest<T> {
    fn new() -> Arc<Self> {
        Arc::new(Latest { slot: Mutex::new(None), ready: Condvar::new() })
    }

    /// Puts `value` in the slot, or what `merge` makes of it and the request still waiting.
    fn put(&self, value: T, merge: impl FnOnce(T, T) -> T) {
        let mut slot = self.slot.lock().expect("no panics while locked");
        let merged = match slot.take() {
            Some(waiting) => merge(waiting, value),
            None => value,
        };
        *slot = Some(merged);
        self.ready.notify_one();
    }

    fn take(&self) -> T {
        let mut slot = self.slot.lock().expect("no panics while locked");
        loop {
            if let Some(value) = slot.take() {
                return value;
            }
            slot = self.ready.wait(slot).expect("no panics while locked");
        }
    }
}

/// What the scene worker is asked to do.
pub enum SceneJob {
    /// New gas (and, with `bake`, its emission and render volume, for the CPU back end; with
    /// `fronts`, one for render-time fronts).
    Generate { gas: GasParams, emission: EmissionParams, bake: bool, fronts: bool },
    /// A new render volume from the gas already made (CPU back end).
    Rebake { emission: EmissionParams, fronts: bool },
}

/// What it hands back.
pub enum SceneDone {
    /// The gas, and the nebula prepared from it where it was asked to bake.
    Gas { density: Arc<Density>, nebula: Option<Arc<Nebula>>, took: Duration },
    /// The nebula baked again from the gas already made.
    Baked { nebula: Arc<Nebula>, took: Duration },
    /// The job failed; the old scene stays.
    Failed(String),
}

/// Generates and bakes on the CPU, one job at a time, newest first.
pub struct SceneWorker {
    jobs: Arc<Latest<SceneJob>>,
    results: Receiver<SceneDone>,
    pub progress: Arc<JobProgress>,
}

impl SceneWorker {
    pub fn spawn(wake: impl Fn() + Send + 'static) -> Self {
        let jobs = Latest::new();
        let (send, results) = channel();
        let progress = Arc::new(JobProgress::default());
        let (jobs_w, progress_w) = (Arc::clone(&jobs), Arc::clone(&progress));
        thread::Builder::new()
            .name("nebula scene".into())
            .spawn(move || scene_loop(&jobs_w, &send, &progress_w, wake))
            .expect("a thread can be started");
        SceneWorker { jobs, results, progress }
    }

    pub fn request(&self, job: SceneJob) {
        self.jobs.put(job, merge_scene_jobs);
    }

    pub fn poll(&self) -> Option<SceneDone> {
        self.results.try_recv().ok()
    }
}

/// The job to run of one still waiting and a newer one: the newer, except that a rebake must
/// not displace new gas (the gas is then baked with the rebake's emission).
fn merge_scene_jobs(waiting: SceneJob, newer: SceneJob) -> SceneJob {
    match (waiting, newer) {
        (SceneJob::Generate { gas, bake, .. }, SceneJob::Rebake { emission, fronts }) => {
            SceneJob::Generate { gas, emission, bake, fronts }
        }
        (_, newer) => newer,
    }
}

fn scene_loop(jobs: &Latest<SceneJob>, send: &Sender<SceneDone>, progress: &JobProgress, wake: impl Fn()) {
    // The gas last made, and its seed (the stars' field is the gas's seed's).
    let mut gas: Option<(Arc<Density>, u64)> = None;
    loop {
        let job = jobs.take();
        let start = Instant::now();
        let done = match job {
            SceneJob::Generate { gas: params, emission, bake, fronts } => {
                match nebula::generate(&params, progress) {
                    Ok(d) => {
                        let d = Arc::new(d);
                        gas = Some((Arc::clone(&d), params.seed));
                        let nebula = if bake {
                            prepare(&d, params.seed, emission, fronts, progress).map(Some)
                        } else {
                            Ok(None)
                        };
                        match nebula {
                            Ok(nebula) => SceneDone::Gas { density: d, nebula, took: start.elapsed() },
                            Err(e) => SceneDone::Failed(e),
                        }
                    }
                    Err(e) => SceneDone::Failed(e.to_string()),
                }
            }
            SceneJob::Rebake { emission, fronts } => match &gas {
                Some((d, seed)) => match prepare(d, *seed, emission, fronts, progress) {
                    Ok(nebula) => SceneDone::Baked { nebula, took: start.elapsed() },
                    Err(e) => SceneDone::Failed(e),
                },
                None => SceneDone::Failed("no gas to bake yet".into()),
            },
        };
        progress.idle();
        if send.send(done).is_err() {
            return;
        }
        wake();
    }
}

/// The nebula of `density` lit by `emission` (with `fronts`, for render-time fronts), its stars
/// the field of `seed` and the ionizing ones.
fn prepare(
    density: &Arc<Density>,
    seed: u64,
    emission: EmissionParams,
    fronts: bool,
    progress: &JobProgress,
) -> Result<Arc<Nebula>, String> {
    let lighting = Lighting { emission, auto_stars: 0, low_memory: false };
    let source = Source::Made { density: Arc::clone(density), lighting };
    // The viewer frames nothing and draws no sky (yet): its GPU back end has none.
    let options = Options { fronts, star_seed: Some(seed), ..Options::default() };
    let mut nebula = Nebula::prepare(source, options, progress).map_err(|e| e.to_string())?;
    // The viewer holds the caster's copy only, as it did before it rendered through `Nebula`.
    nebula.release_light();
    Ok(Arc::new(nebula))
}

/// A CPU frame request.
pub struct FrameJob {
    pub nebula: Arc<Nebula>,
    pub camera: Camera,
    pub params: RenderParams,
    pub tone: ToneParams,
    /// The stars drawn over the frame, with these diffraction spikes; `None` for no stars.
    pub stars: Option<nebula::params::Spikes>,
}

/// Stars to draw on the GPU: the background field and the embedded stars.
#[derive(Debug, Clone)]
pub struct StarRequest {
    pub field: Arc<Vec<nebula::render::stars::FieldStar>>,
    pub embedded: Vec<nebula::render::stars::EmbeddedStar>,
    /// The diffraction spikes, and their lines (`stars::spike_lines`).
    pub spikes: nebula::params::Spikes,
    pub lines: Vec<[f32; 3]>,
}

/// A finished CPU frame: 8-bit RGBA rows, and how long the ray casting took.
pub struct Frame {
    pub size: [usize; 2],
    pub rgba: Vec<u8>,
    pub took: Duration,
}

/// Casts CPU frames off the UI thread, newest request first.
pub struct FrameWorker {
    jobs: Arc<Latest<FrameJob>>,
    results: Receiver<Result<Frame, String>>,
}

impl FrameWorker {
    pub fn spawn(wake: impl Fn() + Send + 'static) -> Self {
        let jobs: Arc<Latest<FrameJob>> = Latest::new();
        let (send, results) = channel();
        let jobs_w = Arc::clone(&jobs);
        thread::Builder::new()
            .name("nebula frames".into())
            .spawn(move || {
                // Kept from frame to frame, so that a frame of the same size touches no fresh pages
                // and views along x read the volume's copy with rows along y.
                let mut canvas = nebula::render::fast::Canvas::for_many_frames();
                // The metering gain of the nebula last shown, taken from the first view of it, so
                // that the picture does not brighten and dim as the camera moves.
                let mut metered: Option<(Arc<Nebula>, f32)> = None;
                loop {
                    let job = jobs_w.take();
                    let start = Instant::now();
                    let (nebula, silent) = (&job.nebula, &nebula::Silent);
                    let gain = match &metered {
                        Some((shown, gain)) if Arc::ptr_eq(shown, nebula) => Ok(*gain),
                        _ if !job.tone.meter => Ok(1.0),
                        _ => nebula.metering_gain(&job.camera, &job.params, silent).inspect(|&gain| {
                            metered = Some((Arc::clone(nebula), gain));
                        }),
                    };
                    let frame = gain
                        .and_then(|gain| {
                            nebula.cast_into(&job.camera, &job.params, &mut canvas, silent).map(|()| gain)
                        })
                        .and_then(|gain| {
                            // The frame time is the cast's.
                            let took = start.elapsed();
                            let image = &mut canvas.image;
                            nebula.finish_with(image, &job.camera, job.params.step, job.stars, silent)?;
                            let tone =
                                if job.tone.meter { job.tone.with_gain(gain) } else { job.tone.clone() };
                            let rgb = nebula::tonemap::to_rgb8(image, &tone)?;
                            let mut rgba = Vec::with_capacity(rgb.len() / 3 * 4);
                            for p in rgb.chunks_exact(3) {
                                rgba.extend_from_slice(&[p[0], p[1], p[2], 255]);
                            }
                            Ok(Frame { size: [image.width as usize, image.height as usize], rgba, took })
                        })
                        .map_err(|e| e.to_string());
                    if send.send(frame).is_err() {
                        return;
                    }
                    wake();
                }
            })
            .expect("a thread can be started");
        FrameWorker { jobs, results }
    }

    pub fn request(&self, job: FrameJob) {
        self.jobs.put(job, |_, newest| newest);
    }

    pub fn poll(&self) -> Option<Result<Frame, String>> {
        let mut newest = None;
        while let Ok(frame) = self.results.try_recv() {
            newest = Some(frame);
        }
        newest
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_rebake_does_not_displace_new_gas() {
        let gas = GasParams { seed: 9, ..GasParams::default() };
        let moved = EmissionParams::default().with_star(nebula::Vec3::new(0.5, 0.0, 0.0));
        let waiting = SceneJob::Generate {
            gas: gas.clone(),
            emission: EmissionParams::default(),
            bake: true,
            fronts: true,
        };
        match merge_scene_jobs(waiting, SceneJob::Rebake { emission: moved.clone(), fronts: false }) {
            SceneJob::Generate { gas: g, emission, bake, fronts } => {
                assert!(!fronts, "the rebake's kind of volume wins");
                assert_eq!((g.seed, &emission.stars, bake), (9, &moved.stars, true));
            }
            SceneJob::Rebake { .. } => panic!("the new gas was lost"),
        }
        // Newer gas replaces older gas, and a rebake replaces a rebake.
        let newer = GasParams { seed: 10, ..GasParams::default() };
        let waiting =
            SceneJob::Generate { gas, emission: EmissionParams::default(), bake: true, fronts: true };
        let merged = merge_scene_jobs(
            waiting,
            SceneJob::Generate { gas: newer, emission: moved.clone(), bake: true, fronts: true },
        );
        assert!(matches!(merged, SceneJob::Generate { gas, .. } if gas.seed == 10));
        let merged = merge_scene_jobs(
            SceneJob::Rebake { emission: EmissionParams::default(), fronts: true },
            SceneJob::Rebake { emission: moved.clone(), fronts: true },
        );
        assert!(matches!(merged, SceneJob::Rebake { emission, .. } if emission.stars == moved.stars));
    }
}

//! Fuzzing on stable Rust: property tests of the NRRD reader and the TOML scene loader with
//! arbitrary bytes and with mutations of valid files. Neither may panic, hang, or allocate more
//! than its input's own estimate (the volume the header announces, plus the reader's buffers);
//! what they accept must be valid.
//!
//! The scene properties need the `serde` feature (on in the workspace's test run).
//!
//! CI runs `PROPTEST_CASES` cases (256 by default) per property; set it higher for a longer run.

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::Mutex;
use std::sync::atomic::{AtomicUsize, Ordering};

use nebula::io::nrrd::{self, VolumeKind};
#[cfg(feature = "serde")]
use nebula::params::Scene;
use proptest::prelude::*;

/// The system allocator, counting the bytes live at once.
struct Counting;

static LIVE: AtomicUsize = AtomicUsize::new(0);
static PEAK: AtomicUsize = AtomicUsize::new(0);

// SAFETY: forwards to the system allocator and only adds bookkeeping.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        let live = LIVE.fetch_add(layout.size(), Ordering::Relaxed) + layout.size();
        PEAK.fetch_max(live, Ordering::Relaxed);
        unsafe { System.alloc(layout) }
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        LIVE.fetch_sub(layout.size(), Ordering::Relaxed);
        unsafe { System.dealloc(ptr, layout) }
    }

    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        let live = LIVE.fetch_add(layout.size(), Ordering::Relaxed) + layout.size();
        PEAK.fetch_max(live, Ordering::Relaxed);
        unsafe { System.alloc_zeroed(layout) }
    }

    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        if new_size > layout.size() {
            let live = LIVE.fetch_add(new_size - layout.size(), Ordering::Relaxed) + new_size - layout.size();
            PEAK.fetch_max(live, Ordering::Relaxed);
        } else {
            LIVE.fetch_sub(layout.size() - new_size, Ordering::Relaxed);
        }
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static ALLOCATOR: Counting = Counting;

/// The tests of this file measure one at a time, so that the peak is their own.
static MEASURING: Mutex<()> = Mutex::new(());

/// The most bytes `work` had allocated at once beyond what was live before it.
fn peak_of<T>(work: impl FnOnce() -> T) -> (T, usize) {
    let base = LIVE.load(Ordering::Relaxed);
    PEAK.store(base, Ordering::Relaxed);
    let out = work();
    (out, PEAK.load(Ordering::Relaxed).saturating_sub(base))
}

/// What reading may take besides the volume: the 1 MiB read buffer, a slice of the file at a
/// time (N² voxels), the header's text, and small change.
fn reader_overhead(size: usize) -> usize {
    (1 << 20) + size * size * 16 + 64 * 1024 + (256 << 10)
}

/// A valid density file of `n`³ voxels with varied values.
fn valid_volume(n: usize) -> Vec<u8> {
    let voxels = (0..n * n * n).map(|i| [(i % 7) as f32 * 0.25, 0.5, (i % 3) as f32, 1.0]).collect();
    let volume = nebula::Volume::from_voxels(n, voxels).unwrap();
    let mut bytes = Vec::new();
    nrrd::write(&mut bytes, &volume, VolumeKind::Density, &nebula::Silent).unwrap();
    bytes
}

/// Reads `bytes` as a density volume from a file, checking the properties every input must keep.
fn read_checked(bytes: &[u8]) {
    let _one = MEASURING.lock().unwrap_or_else(|p| p.into_inner());
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("v.nrrd");
    std::fs::write(&path, bytes).unwrap();
    let header = nrrd::read_header(&path);
    let (read, peak) = peak_of(|| nrrd::read(&path, VolumeKind::Density, &nebula::Silent));
    match (&header, &read) {
        (Ok(header), Ok(volume)) => {
            assert_eq!(volume.size(), header.size);
            assert!(volume.voxels().iter().flatten().all(|v| v.is_finite() && *v >= 0.0));
            let allowed = header.volume_bytes() as usize + reader_overhead(header.size);
            assert!(peak <= allowed, "read took {peak} bytes, the estimate is {allowed}");
        }
        (Err(_), Ok(_)) => panic!("the header was refused but the volume was read"),
        (_, Err(_)) => {
            // Refused: only the header, a slice and the buffers, or the volume it announced.
            let announced =
                header.as_ref().map_or(0, |h| h.volume_bytes() as usize + reader_overhead(h.size));
            assert!(peak <= announced.max(reader_overhead(0)), "a refused file took {peak} bytes");
        }
    }
}

/// One edit of a file: a byte set, bytes cut out, bytes put in, or the file cut short.
#[derive(Debug, Clone)]
enum Edit {
    Set(usize, u8),
    Remove(usize, usize),
    Insert(usize, Vec<u8>),
    Truncate(usize),
}

fn edit() -> impl Strategy<Value = Edit> {
    prop_oneof![
        (any::<usize>(), any::<u8>()).prop_map(|(at, b)| Edit::Set(at, b)),
        (any::<usize>(), 1usize..64).prop_map(|(at, n)| Edit::Remove(at, n)),
        (any::<usize>(), proptest::collection::vec(any::<u8>(), 1..32))
            .prop_map(|(at, b)| Edit::Insert(at, b)),
        any::<usize>().prop_map(Edit::Truncate),
    ]
}

/// Applies edits, each at a place within the `focus` first bytes where it has one (the header,
/// where a mutation says most), else anywhere.
fn apply(mut bytes: Vec<u8>, edits: &[Edit], focus: usize) -> Vec<u8> {
    for edit in edits {
        let span = focus.min(bytes.len()).max(1);
        match edit {
            Edit::Set(at, b) if !bytes.is_empty() => {
                let at = at % span.min(bytes.len());
                bytes[at] = *b;
            }
            Edit::Remove(at, n) if !bytes.is_empty() => {
                let at = at % span.min(bytes.len());
                let end = (at + n).min(bytes.len());
                bytes.drain(at..end);
            }
            Edit::Insert(at, b) => {
                let at = at % (span.min(bytes.len()) + 1);
                bytes.splice(at..at, b.iter().copied());
            }
            Edit::Truncate(at) => bytes.truncate(at % (bytes.len() + 1)),
            _ => {}
        }
    }
    bytes
}

/// Header lines and values that the reader treats specially, for mutations to splice in.
const HEADER_WORDS: &[&str] = &[
    "sizes: 4 8 8 8\n",
    "sizes: 4 100000 100000 100000\n",
    "sizes: 4 18446744073709551615 1 1\n",
    "dimension: 4\n",
    "type: float\n",
    "endian: big\n",
    "encoding: raw\n",
    "space directions: none (nan,0,0) (0,1,0) (0,0,1)\n",
    "space origin: (1e999,0,0)\n",
    "nebula volume:=emission\n",
    "byte skip: -1\n",
    "data file: LIST\n",
    "\n",
    "\r\n",
    "#\n",
];

proptest! {
    #[test]
    fn arbitrary_bytes_never_panic_the_nrrd_reader(bytes in proptest::collection::vec(any::<u8>(), 0..4096)) {
        read_checked(&bytes);
    }

    #[test]
    fn arbitrary_bytes_after_the_magic_never_panic_the_nrrd_reader(
        bytes in proptest::collection::vec(any::<u8>(), 0..4096)
    ) {
        read_checked(&[&b"NRRD0004\n"[..], &bytes].concat());
    }

    #[test]
    fn mutated_volumes_never_panic_the_nrrd_reader(
        edits in proptest::collection::vec(edit(), 1..6),
        words in proptest::collection::vec((0..HEADER_WORDS.len(), any::<usize>()), 0..3),
    ) {
        let good = valid_volume(8);
        let header_end = good.windows(2).position(|w| w == b"\n\n").unwrap() + 2;
        let mut bytes = apply(good, &edits, header_end);
        for (word, at) in words {
            let at = at % (header_end.min(bytes.len()) + 1);
            bytes.splice(at..at, HEADER_WORDS[word].bytes());
        }
        read_checked(&bytes);
    }

    #[cfg(feature = "serde")]
    #[test]
    fn arbitrary_text_never_panics_the_scene_loader(text in "\\PC{0,400}") {
        check_scene(&text);
    }

    #[cfg(feature = "serde")]
    #[test]
    fn mutated_scenes_never_panic_the_scene_loader(edits in proptest::collection::vec(edit(), 1..6)) {
        let good = nebula::io::scene::to_toml(&Scene::default());
        let bytes = apply(good.into_bytes(), &edits, usize::MAX);
        if let Ok(text) = String::from_utf8(bytes) {
            check_scene(&text);
        }
    }

    #[cfg(feature = "serde")]
    #[test]
    fn scenes_with_wild_numbers_are_valid_or_refused(
        table in prop::sample::select(vec!["gas", "emission", "camera", "render", "tone"]),
        key in prop::sample::select(vec![
            "size", "seed", "frequency", "fade_radius", "gain", "contrast", "warp", "oxygen_ramp",
            "hydrogen_ramp", "exposure", "fov", "eye", "target", "step", "width", "height", "sharpness",
        ]),
        value in prop::sample::select(vec![
            "-3e38", "3e38", "1e300", "nan", "inf", "-inf", "0", "-1", "18446744073709551616",
            "[-3e38, 3e38]", "[0.4, 0.1]", "[1e30, 0, 0]", "\"x\"", "[]", "{}", "true",
        ]),
    ) {
        check_scene(&format!("[{table}]\n{key} = {value}\n"));
    }
}

#[cfg(feature = "serde")]
/// A scene the loader accepts is valid and reads back the same; one it refuses says why in one line.
fn check_scene(text: &str) {
    match nebula::io::scene::from_toml(text) {
        Ok(scene) => {
            scene.validate().expect("an accepted scene is valid");
            let again = nebula::io::scene::from_toml(&nebula::io::scene::to_toml(&scene)).unwrap();
            assert_eq!(again, scene);
        }
        Err(reason) => assert!(!reason.contains('\n'), "not one line: {reason}"),
    }
}

#[test]
fn the_allocation_counter_sees_a_volume_read() {
    let _one = MEASURING.lock().unwrap_or_else(|p| p.into_inner());
    let bytes = valid_volume(32);
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("v.nrrd");
    std::fs::write(&path, &bytes).unwrap();
    let (volume, peak) = peak_of(|| nrrd::read(&path, VolumeKind::Density, &nebula::Silent).unwrap());
    let volume_bytes = 32 * 32 * 32 * 16;
    assert!(peak >= volume_bytes, "the counter missed the volume: {peak}");
    assert!(peak <= volume_bytes + reader_overhead(32), "{peak}");
    drop(volume);
}

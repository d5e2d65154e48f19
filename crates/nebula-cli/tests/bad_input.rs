//! The table of bad inputs: every row runs the real binary on one wrong flag, file, scene, output
//! or fault, and asserts the exit code, one line on stderr naming what is wrong, and that the
//! output folder holds afterwards exactly what it held before (no partial file, no temporary).
//!
//! Faults are real: a FIFO with no writer, a pipe on stdin, `/dev/null`, a tmpfs that fills up
//! (or, where mounting is not allowed, a file-size limit the kernel enforces), and signals sent
//! while a known stage runs.

mod common;

use std::fs;
use std::io::Write;
use std::os::unix::process::{CommandExt, ExitStatusExt};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::time::{Duration, Instant};

use common::files_in;

/// What a row does besides its arguments.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Fault {
    /// Nothing: the arguments are the fault.
    None,
    /// stdin is a pipe that holds a whole valid volume (for `/dev/stdin`).
    PipedVolume,
    /// The output folder is a small file system that fills up during the write.
    FullDisk,
    /// This signal, sent while the stage runs.
    Signal(i32, Stage),
}

/// A stage a signal is sent in, each with a command that spends its time there.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Stage {
    Generate,
    Bake,
    Render,
    Write,
    /// A skybox between its faces: one face written, the next under way.
    Faces,
}

impl Stage {
    fn command(self) -> &'static [&'static str] {
        match self {
            // 384³ takes seconds to generate and little else.
            Stage::Generate => {
                &["render", "-q", "--size", "384", "--width", "16", "--height", "16", "-o", "out.png"]
            }
            // The exact bake is O(N^4): seconds at 64³, with generation in milliseconds.
            Stage::Bake => &["render", "-q", "--size", "64", "--bake", "exact", "-o", "out.png"],
            // A tiny nebula cast into 16 M pixels.
            Stage::Render => {
                &["render", "-q", "--size", "16", "--width", "4096", "--height", "4096", "-o", "out.png"]
            }
            // A 256 MiB volume; the signal goes once its file is open.
            Stage::Write => &["export", "density", "-q", "--size", "256", "-o", "out.nrrd"],
            // Six 1024² faces of a tiny nebula: the signal goes once the first is written and the
            // second is being written.
            Stage::Faces => &["skybox", "-q", "--size", "16", "--face-size", "1024", "-o", "out.png"],
        }
    }

    /// Whether `/proc` shows the stage under way in a process of which `seen` holds what it
    /// showed since it started, oldest first. (The write is seen by its open file instead:
    /// [`written_into`].)
    fn under_way(self, seen: &[Usage]) -> bool {
        const MIB: u64 = 1 << 20;
        let (Some(first), Some(now)) = (seen.first(), seen.last()) else { return false };
        let grown = now.resident.saturating_sub(first.resident);
        match self {
            // The 384³ density volume (864 MiB) being filled: before generation the process holds
            // a few MiB, and the bake's memory comes seconds after this.
            Stage::Generate => grown >= 256 * MIB,
            // Past 0.3 s of CPU time, and no bigger than at 0.1 s: generation at 64³ costs a few
            // hundredths of a second, the exact bake seconds, and the render after it would have
            // added its image and volume (16 MiB).
            Stage::Bake => {
                let Some(baked) = seen.iter().find(|u| u.cpu >= Duration::from_millis(100)) else {
                    return false;
                };
                now.cpu >= Duration::from_millis(300) && now.resident < baked.resident + 8 * MIB
            }
            // The 4096² linear image (256 MiB) being written: all before it at 16³ holds under 1 MiB.
            Stage::Render => grown >= 128 * MIB,
            Stage::Write | Stage::Faces => false,
        }
    }
}

/// What `/proc` shows of a process: its resident memory and the CPU time all its threads spent.
#[derive(Debug, Clone, Copy)]
struct Usage {
    resident: u64,
    cpu: Duration,
}

impl Usage {
    /// `None` once the process has ended (a zombie has no memory to show).
    fn of(pid: u32) -> Option<Usage> {
        let status = fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
        let kib = status.lines().find_map(|l| l.strip_prefix("VmRSS:"))?.trim().strip_suffix("kB")?;
        let stat = fs::read_to_string(format!("/proc/{pid}/stat")).ok()?;
        // The fields after the command name's closing parenthesis start at the third, the state;
        // the 14th and 15th are the user and system time in clock ticks.
        let fields: Vec<&str> = stat[stat.rfind(')')? + 2..].split(' ').collect();
        let ticks = fields.get(11)?.parse::<u64>().ok()? + fields.get(12)?.parse::<u64>().ok()?;
        // SAFETY: sysconf only reads a configuration value.
        let per_second = u64::try_from(unsafe { libc::sysconf(libc::_SC_CLK_TCK) }).ok()?.max(1);
        Some(Usage {
            resident: kib.trim().parse::<u64>().ok()? * 1024,
            cpu: Duration::from_millis(ticks * 1000 / per_second),
        })
    }
}

/// How many files in `folder` that process `pid` holds open it has written into (not the empty
/// probe that checks the folder at the start).
fn written_into(pid: u32, folder: &Path) -> usize {
    let Ok(fds) = fs::read_dir(format!("/proc/{pid}/fd")) else { return 0 };
    fds.flatten()
        .filter(|fd| {
            let position = || {
                let info =
                    fs::read_to_string(format!("/proc/{pid}/fdinfo/{}", fd.file_name().to_str()?)).ok()?;
                info.lines().find_map(|l| l.strip_prefix("pos:"))?.trim().parse::<u64>().ok()
            };
            fs::read_link(fd.path()).is_ok_and(|target| target.starts_with(folder))
                && position().is_some_and(|p| p > 0)
        })
        .count()
}

struct Row {
    args: &'static [&'static str],
    fault: Fault,
    /// What the one line on stderr must name (the option, file or key).
    names: &'static str,
}

const fn row(args: &'static [&'static str], names: &'static str) -> Row {
    Row { args, fault: Fault::None, names }
}

const fn with(fault: Fault, args: &'static [&'static str], names: &'static str) -> Row {
    Row { args, fault, names }
}

use libc::{SIGHUP, SIGINT, SIGKILL, SIGTERM};

/// `{fx}` is the folder of fixtures, outside the output folder the run starts in.
const ROWS: &[Row] = &[
    // Flags: malformed, non-finite, out of range.
    row(&["render", "--size", "abc"], "--size"),
    row(&["render", "--low-memory"], "--low-memory"),
    row(&["render", "--caster", "slices", "--step", "0.6"], "--step"),
    row(&["skybox", "--caster", "slices", "--gpu"], "--caster"),
    row(&["render", "--preset", "thesis", "--caster", "slices", "--gpu"], "--caster"),
    row(&["render", "--caster", "shear"], "--caster"),
    row(&["export", "density", "--low-memory", "--warp", "0.2", "-o", "gas.vdb"], "--low-memory"),
    row(
        &["export", "emission", "--preset", "thesis", "--low-memory", "--star", "auto", "-o", "light.vdb"],
        "--low-memory",
    ),
    row(&["render", "--preset", "thesis", "--low-memory", "--warp", "0.3"], "--low-memory"),
    row(
        &["skybox", "--low-memory", "--preset", "thesis", "--bake", "exact", "-o", "sky.png"],
        "--low-memory",
    ),
    row(&["render", "--size", "7"], "--size"),
    row(&["render", "--size=-3"], "--size"),
    row(&["render", "--size", "18446744073709551616"], "--size"),
    row(&["render", "--seed", "18446744073709551616"], "too large"),
    row(&["render", "--width", "0"], "--width"),
    row(&["render", "--height", "4294967296"], "--height"),
    row(&["render", "--fov", "nan"], "--fov"),
    row(&["render", "--fov", "180"], "--fov"),
    row(&["render", "--step", "0"], "--step"),
    row(&["render", "--step", "inf"], "--step"),
    row(&["render", "--exposure=-1"], "--exposure"),
    row(&["render", "--eye", "1,2"], "--eye"),
    row(&["render", "--eye", "1e300,0,0"], "out of range"),
    row(&["render", "--eye", "0,0,1e-9", "--target", "0,0,0"], "--target"),
    row(&["render", "--up", "0,0,0"], "--up"),
    row(&["render", "--star", "1e30,0,0"], "--star"),
    row(&["render", "--star", "auto:99"], "--star"),
    row(&["render", "--star", "0,0,0,1e9"], "--star"),
    row(&["render", "--oxygen-ramp=-3e38,3e38"], "--oxygen-ramp"),
    row(&["export", "emission", "--oxygen-ramp=-3e38,3e38", "-o", "e.nrrd"], "--oxygen-ramp"),
    row(&["render", "--hydrogen-ramp", "0.4,0.1"], "--hydrogen-ramp"),
    row(&["render", "--colors", "zzzzzz,00ff00,0000ff"], "--colors"),
    row(&["render", "--palette", "nope"], "--palette"),
    row(&["render", "--repeat=-1"], "--repeat"),
    row(&["render", "--repeat", "0"], "--repeat"),
    row(&["render", "--frequency", "nan"], "--frequency"),
    row(&["render", "--fade-radius=-1"], "--fade-radius"),
    row(&["render", "--density-scale", "1,1,1,inf"], "--density-scale"),
    row(&["render", "--gain", "2"], "--gain"),
    row(&["render", "--bit-depth", "12"], "--bit-depth"),
    row(&["render", "--model", "physical", "--hydrogen-density=-5"], "--hydrogen-density"),
    row(&["render", "--model", "physical", "--ionizing-photons", "1e48,abc"], "--ionizing-photons"),
    row(&["render", "--model", "physical", "--temperature=-5"], "--temperature"),
    row(&["render", "--temperature", "8000"], "--temperature"),
    row(&["skybox", "--face-size", "0", "-o", "sky.png"], "--face-size"),
    row(&["animate", "--fps", "0", "-o", "f-%04d.png"], "--fps"),
    row(&["animate", "--frames", "5..2", "-o", "f-%04d.png"], "--frames"),
    row(&["animate", "-o", "frames.png"], "%"),
    // Volume files: truncated, oversized, wrong-typed, FIFO, pipe, folder, /dev/null, random.
    row(&["render", "--density", "{fx}/truncated.nrrd"], "truncated"),
    row(&["render", "--density", "{fx}/long.nrrd"], "too long"),
    row(&["render", "--density", "{fx}/emission.nrrd"], "holds an emission volume"),
    row(&["render", "--emission", "{fx}/density.nrrd"], "holds a density volume"),
    row(&["render", "--density", "{fx}/fifo"], "FIFO"),
    with(Fault::PipedVolume, &["render", "--density", "/dev/stdin"], "pipe"),
    row(&["render", "--density", "{fx}"], "folder"),
    row(&["render", "--density", "/dev/null"], "device"),
    row(&["render", "--density", "{fx}/random.nrrd"], "not a NRRD file"),
    row(&["render", "--density", "{fx}/missing.nrrd"], "missing.nrrd"),
    row(&["render", "--density", "{fx}/huge.nrrd"], "--density"),
    row(&["render", "--density", "{fx}/nan-directions.nrrd"], "space directions"),
    row(&["render", "--density", "{fx}/sizes-twice.nrrd"], "appears twice"),
    row(&["render", "--density", "{fx}/endless-line.nrrd"], "64 KiB"),
    row(&["render", "--density", "{fx}/small.nrrd"], "N >= 8"),
    row(&["render", "--density", "{fx}/double.nrrd"], "type 'double'"),
    row(&["render", "--emission", "{fx}/nan-voxel.nrrd"], "NaN"),
    row(&["render", "--emission", "{fx}/truncated.nrrd"], "truncated"),
    row(&["render", "--emission", "{fx}/fifo"], "FIFO"),
    with(Fault::PipedVolume, &["render", "--emission", "/dev/stdin"], "pipe"),
    row(&["render", "--emission", "/dev/null"], "device"),
    row(&["render", "--emission", "{fx}/random.nrrd"], "not a NRRD file"),
    // (This row was `skybox --emission huge.nrrd`, which skybox has no flag for: it passed on
    // clap's unknown-argument message without reaching any size check.)
    row(&["skybox", "--size", "2048", "-o", "sky.png"], "--size 2048"),
    row(&["view", "--scene", "{fx}/fifo"], "FIFO"),
    row(&["animate", "--scene", "{fx}/unknown-key.toml", "-o", "f-%04d.png"], "nope"),
    row(&["render", "--density", "{fx}/picture.png"], "not a NRRD file"),
    // Scene files.
    row(&["render", "--scene", "{fx}/fifo"], "FIFO"),
    row(&["render", "--scene", "{fx}"], "folder"),
    row(&["render", "--scene", "/dev/null"], "device"),
    row(&["render", "--scene", "{fx}/missing.toml"], "missing.toml"),
    row(&["render", "--scene", "{fx}/random.toml"], "--scene"),
    row(&["render", "--scene", "{fx}/unknown-key.toml"], "nope"),
    row(&["render", "--scene", "{fx}/wrong-type.toml"], "gas.size"),
    row(&["render", "--scene", "{fx}/size-3.toml"], "size"),
    row(&["render", "--scene", "{fx}/ramp-overflow.toml"], "oxygen-ramp"),
    row(&["render", "--scene", "{fx}/physical-without-model.toml"], "emission.physical"),
    row(&["render", "--scene", "{fx}/truncated.toml"], "--scene"),
    row(&["render", "--scene", "{fx}/big.toml"], "1 MiB"),
    row(&["render", "--scene", "{fx}/unknown-table.toml"], "nope"),
    // Outputs: missing, read-only, special, overlong and odd paths.
    row(&["render", "-o", "no/such/folder/x.png"], "--output"),
    row(&["render", "-o", "read-only.png"], "read-only"),
    row(&["render", "-o", "a-folder"], "folder"),
    row(&["render", "-o", ".png"], "only an extension"),
    row(&["render", "-o", ".p"], "expected a file name ending in .png or .exr"),
    row(&["render", "-o", "x.jpg"], ".png or .exr"),
    row(&["render", "-o", "{fx}/device.png"], "not a regular file"),
    row(&["render", "-o", "{long}.png"], "expected at most 255"),
    row(&["export", "density", "-o", "x.raw"], ".nrrd or .vdb"),
    row(&["render", "--save-scene", "x.txt"], "--save-scene"),
    row(&["animate", "--video", "x.avi"], "--video"),
    // A file system that fills up during each kind of write.
    with(Fault::FullDisk, &["render", "-q", "--size", "32", "--dither", "on", "-o", "{out}/x.png"], "x.png"),
    with(
        Fault::FullDisk,
        &["render", "-q", "--size", "32", "--width", "256", "--height", "256", "-o", "{out}/x.exr"],
        "x.exr",
    ),
    with(Fault::FullDisk, &["export", "density", "-q", "--size", "32", "-o", "{out}/x.nrrd"], "x.nrrd"),
    // Six faces of about 17 KiB on 64 KiB: the disk fills on a later face, and none is kept (five
    // once were).
    with(
        Fault::FullDisk,
        &["skybox", "-q", "--size", "16", "--face-size", "128", "-o", "{out}/s.png"],
        "/s_",
    ),
    with(Fault::FullDisk, &["export", "emission", "-q", "--size", "32", "-o", "{out}/x.vdb"], "x.vdb"),
    // Streamed, OpenVDB's leaf buffers are written at their offsets into a file sized first.
    with(
        Fault::FullDisk,
        &[
            "export",
            "density",
            "-q",
            "--preset",
            "thesis",
            "--size",
            "32",
            "--low-memory",
            "-o",
            "{out}/x.vdb",
        ],
        "x.vdb",
    ),
    // Signals while each stage runs.
    with(Fault::Signal(SIGINT, Stage::Generate), &[], "interrupted"),
    with(Fault::Signal(SIGTERM, Stage::Generate), &[], "terminated"),
    with(Fault::Signal(SIGHUP, Stage::Generate), &[], "hung up"),
    with(Fault::Signal(SIGKILL, Stage::Generate), &[], ""),
    with(Fault::Signal(SIGINT, Stage::Bake), &[], "interrupted"),
    with(Fault::Signal(SIGTERM, Stage::Bake), &[], "terminated"),
    with(Fault::Signal(SIGHUP, Stage::Bake), &[], "hung up"),
    with(Fault::Signal(SIGKILL, Stage::Bake), &[], ""),
    with(Fault::Signal(SIGINT, Stage::Render), &[], "interrupted"),
    with(Fault::Signal(SIGTERM, Stage::Render), &[], "terminated"),
    with(Fault::Signal(SIGHUP, Stage::Render), &[], "hung up"),
    with(Fault::Signal(SIGKILL, Stage::Render), &[], ""),
    with(Fault::Signal(SIGINT, Stage::Write), &[], "interrupted"),
    with(Fault::Signal(SIGTERM, Stage::Write), &[], "terminated"),
    with(Fault::Signal(SIGHUP, Stage::Write), &[], "hung up"),
    with(Fault::Signal(SIGKILL, Stage::Write), &[], ""),
    // A skybox stopped between its faces leaves none of them (it once kept those written).
    with(Fault::Signal(SIGINT, Stage::Faces), &[], "interrupted"),
    with(Fault::Signal(SIGTERM, Stage::Faces), &[], "terminated"),
    with(Fault::Signal(SIGKILL, Stage::Faces), &[], ""),
];

/// The fixtures: good and broken volumes, scenes and a FIFO.
fn fixtures(fx: &Path) {
    let run = |args: &[&str]| {
        let out = Command::new(env!("CARGO_BIN_EXE_nebula")).current_dir(fx).args(args).output().unwrap();
        assert!(out.status.success(), "{args:?}: {}", String::from_utf8_lossy(&out.stderr));
    };
    run(&["export", "density", "-q", "--size", "16", "-o", "density.nrrd"]);
    run(&["export", "emission", "-q", "--size", "16", "-o", "emission.nrrd"]);
    run(&["render", "-q", "--size", "8", "--width", "16", "--height", "16", "-o", "picture.png"]);
    let density = fs::read(fx.join("density.nrrd")).unwrap();
    let header_end = density.windows(2).position(|w| w == b"\n\n").unwrap() + 2;
    let header = std::str::from_utf8(&density[..header_end]).unwrap();
    let data = &density[header_end..];
    let write = |name: &str, bytes: &[u8]| fs::write(fx.join(name), bytes).unwrap();
    let edited = |from: &str, to: &str| [header.replacen(from, to, 1).as_bytes(), data].concat();
    write("truncated.nrrd", &density[..density.len() - 3]);
    write("long.nrrd", &[&density[..], b"\0"].concat());
    write("huge.nrrd", &edited("sizes: 4 16 16 16", "sizes: 4 100000 100000 100000"));
    write("nan-directions.nrrd", &edited("(0,0.125,0)", "(0,nan,0)"));
    write("sizes-twice.nrrd", &edited("sizes: 4 16 16 16\n", "sizes: 4 16 16 16\nsizes: 4 16 16 16\n"));
    write("double.nrrd", &edited("type: float", "type: double"));
    write("endless-line.nrrd", &[&b"NRRD0004\ncontent: "[..], &vec![b'x'; 200_000]].concat());
    let small = edited("sizes: 4 16 16 16", "sizes: 4 4 4 4");
    write("small.nrrd", &small[..small.len() - data.len() + 4 * 4 * 64]);
    let emission = fs::read(fx.join("emission.nrrd")).unwrap();
    let mut nan = emission.clone();
    let at = nan.len() - 8;
    nan[at..at + 4].copy_from_slice(&f32::NAN.to_le_bytes());
    write("nan-voxel.nrrd", &nan);
    let mut seed = 0x2545_f491_4f6c_dd1du64;
    let random: Vec<u8> = (0..4096)
        .map(|_| {
            seed ^= seed << 13;
            seed ^= seed >> 7;
            seed ^= seed << 17;
            seed as u8
        })
        .collect();
    write("random.nrrd", &random);
    write("random.toml", &random);
    write("unknown-key.toml", b"[gas]\nnope = 1\n");
    write("unknown-table.toml", b"[nope]\nsize = 1\n");
    write("wrong-type.toml", b"[gas]\nsize = \"big\"\n");
    write("size-3.toml", b"[gas]\nsize = 3\n");
    write("ramp-overflow.toml", b"[emission]\noxygen_ramp = [-3e38, 3e38]\n");
    write("physical-without-model.toml", b"[emission.physical]\nionizing_photons = [1e49]\n");
    write("truncated.toml", b"[gas");
    write("big.toml", &[&b"[gas]\n"[..], &vec![b'#'; 2 << 20]].concat());
    std::os::unix::fs::symlink("/dev/null", fx.join("device.png")).unwrap();
    let fifo = std::ffi::CString::new(fx.join("fifo").to_str().unwrap()).unwrap();
    // SAFETY: a valid NUL-terminated path.
    assert_eq!(unsafe { libc::mkfifo(fifo.as_ptr(), 0o600) }, 0);
}

/// The output folder a row starts in: empty, or with what its outputs refuse to replace.
fn output_folder(dir: &Path) {
    let read_only = dir.join("read-only.png");
    fs::write(&read_only, b"keep me").unwrap();
    fs::set_permissions(&read_only, std::os::unix::fs::PermissionsExt::from_mode(0o444)).unwrap();
    fs::create_dir(dir.join("a-folder")).unwrap();
}

/// A small file system for full-disk rows: a 64 KiB tmpfs where mounting is allowed, else a
/// folder under a 64 KiB file-size limit (writes past it fail with EFBIG, as a full disk fails
/// with ENOSPC).
struct SmallDisk {
    path: PathBuf,
    mounted: bool,
}

const SMALL_DISK_BYTES: u64 = 64 * 1024;

impl SmallDisk {
    fn new(parent: &Path) -> SmallDisk {
        let path = parent.join("small-disk");
        fs::create_dir(&path).unwrap();
        let mounted = Command::new("mount")
            .args(["-t", "tmpfs", "-o", &format!("size={SMALL_DISK_BYTES}"), "tmpfs"])
            .arg(&path)
            .stderr(Stdio::null())
            .status()
            .is_ok_and(|s| s.success());
        SmallDisk { path, mounted }
    }

    /// Limits the file size where there is no tmpfs.
    fn limit(&self, command: &mut Command) {
        if self.mounted {
            return;
        }
        // SAFETY: setrlimit and signal are async-signal-safe, as pre_exec requires.
        unsafe {
            command.pre_exec(|| {
                let limit = libc::rlimit { rlim_cur: SMALL_DISK_BYTES, rlim_max: SMALL_DISK_BYTES };
                libc::setrlimit(libc::RLIMIT_FSIZE, &limit);
                // A write past the limit then fails with EFBIG instead of killing the process.
                libc::signal(libc::SIGXFSZ, libc::SIG_IGN);
                Ok(())
            });
        }
    }
}

impl Drop for SmallDisk {
    fn drop(&mut self) {
        if self.mounted {
            let _ = Command::new("umount").arg(&self.path).status();
        }
    }
}

fn expand(arg: &str, fx: &Path, out: &Path) -> String {
    arg.replace("{fx}", fx.to_str().unwrap())
        .replace("{out}", out.to_str().unwrap())
        .replace("{long}", &"n".repeat(300))
}

/// Sends `signal` once `/proc` shows `stage` under way ([`Stage::under_way`]; for the write, once
/// the process has written into a file in `folder`), polling, for at most two minutes.
fn signal_during(child: &mut Child, signal: i32, stage: Stage, folder: &Path) {
    let pid = child.id();
    let folder = fs::canonicalize(folder).unwrap();
    let deadline = Instant::now() + Duration::from_secs(120);
    let mut seen = Vec::new();
    loop {
        assert!(child.try_wait().unwrap().is_none(), "{stage:?}: the job ended before the stage was seen");
        let under_way = match stage {
            Stage::Write => written_into(pid, &folder) > 0,
            // A face written whole (named, as faces once were at once, or held to be named with
            // the others) and the next one begun.
            Stage::Faces => written_into(pid, &folder) + usize::from(folder.join("out_px.png").exists()) >= 2,
            _ => {
                seen.extend(Usage::of(pid));
                stage.under_way(&seen)
            }
        };
        if under_way {
            break;
        }
        assert!(
            Instant::now() < deadline,
            "{stage:?}: never seen under way (from {:?} to {:?})",
            seen.first(),
            seen.last()
        );
        std::thread::sleep(Duration::from_millis(5));
    }
    // SAFETY: kill with a live child's pid.
    unsafe { libc::kill(pid as i32, signal) };
}

/// Runs one row in a fresh output folder and checks it.
fn check(row: &Row, fx: &Path) {
    let dir = tempfile::tempdir().unwrap();
    let out_dir = dir.path().join("out");
    fs::create_dir(&out_dir).unwrap();
    output_folder(&out_dir);
    let disk = (row.fault == Fault::FullDisk).then(|| SmallDisk::new(dir.path()));
    let written = disk.as_ref().map_or(out_dir.clone(), |d| d.path.clone());
    let args: Vec<String> = match row.fault {
        Fault::Signal(_, stage) => stage.command().iter().map(|a| a.to_string()).collect(),
        _ => row.args.iter().map(|a| expand(a, fx, &written)).collect(),
    };
    let watched = [&out_dir, &written];
    let before: Vec<Vec<PathBuf>> = watched.iter().map(|d| files_in(d)).collect();
    let mut command = Command::new(env!("CARGO_BIN_EXE_nebula"));
    command.current_dir(&out_dir).args(&args).stdout(Stdio::null()).stderr(Stdio::piped());
    if let Some(disk) = &disk {
        disk.limit(&mut command);
    }
    let output: Output = match row.fault {
        Fault::PipedVolume => {
            let mut child = command.stdin(Stdio::piped()).spawn().unwrap();
            let mut stdin = child.stdin.take().unwrap();
            let volume = fs::read(fx.join("density.nrrd")).unwrap();
            // The pipe holds the whole volume; the program refuses it without reading.
            std::thread::spawn(move || {
                let _ = stdin.write_all(&volume);
            });
            child.wait_with_output().unwrap()
        }
        Fault::Signal(signal, stage) => {
            let mut child = command.stdin(Stdio::null()).spawn().unwrap();
            signal_during(&mut child, signal, stage, &out_dir);
            child.wait_with_output().unwrap()
        }
        _ => command.stdin(Stdio::null()).output().unwrap(),
    };
    let text = String::from_utf8_lossy(&output.stderr).into_owned();
    let what = format!("{:?} {args:?}", row.fault);
    match row.fault {
        Fault::Signal(SIGKILL, _) => {
            assert_eq!(output.status.signal(), Some(SIGKILL), "{what}: {text}");
            assert!(text.is_empty(), "{what}: {text}");
        }
        Fault::Signal(signal, _) => {
            assert_eq!(output.status.code(), Some(128 + signal), "{what}: {text}");
        }
        _ => assert_eq!(output.status.code(), Some(2), "{what}: {text}"),
    }
    if !text.is_empty() {
        assert_eq!(text.trim().lines().count(), 1, "{what}: not one line: {text}");
    }
    assert!(text.contains(row.names), "{what}: '{}' does not name {}", text.trim(), row.names);
    // A flag the command does not have is refused by the parser, naming it, before any check:
    // such a row would pass without testing anything.
    assert!(!text.contains("unexpected argument"), "{what}: never reaches its check: {text}");
    if row.fault == Fault::FullDisk {
        let full = text.contains("No space left") || text.contains("File too large");
        assert!(full, "{what}: not the full disk's error: {text}");
    }
    assert!(!text.contains("panicked") && !text.contains(".cargo/registry"), "{what}: {text}");
    for (folder, before) in watched.iter().zip(&before) {
        assert_eq!(&files_in(folder), before, "{what}: files left behind in {}", folder.display());
    }
    assert_eq!(fs::read(out_dir.join("read-only.png")).unwrap(), b"keep me", "{what}");
}

fn run_rows(select: impl Fn(&Row) -> bool) -> usize {
    let fx = tempfile::tempdir().unwrap();
    fixtures(fx.path());
    let rows: Vec<&Row> = ROWS.iter().filter(|r| select(r)).collect();
    // Every row runs, and every failing one is reported.
    let failures: Vec<String> = rows
        .iter()
        .filter_map(|row| {
            std::panic::catch_unwind(|| check(row, fx.path()))
                .err()
                .map(|e| e.downcast_ref::<String>().cloned().unwrap_or_else(|| format!("{:?}", row.args)))
        })
        .collect();
    assert!(
        failures.is_empty(),
        "{} of {} rows failed:\n{}",
        failures.len(),
        rows.len(),
        failures.join("\n")
    );
    rows.len()
}

#[test]
fn bad_flags_files_scenes_and_outputs_are_refused_in_one_line() {
    let count = run_rows(|r| matches!(r.fault, Fault::None | Fault::PipedVolume));
    assert!(count >= 60, "{count}");
}

#[test]
fn a_disk_filling_during_each_kind_of_write_leaves_nothing() {
    run_rows(|r| r.fault == Fault::FullDisk);
}

#[test]
fn signals_during_each_stage_leave_nothing_and_exit_with_their_code() {
    run_rows(|r| matches!(r.fault, Fault::Signal(..)));
}

/// An animation whose disk fills up: the frames finished before stay whole, the one being
/// written leaves nothing, and the run fails in one line.
#[test]
fn frames_finished_before_the_disk_fills_are_kept_whole() {
    let dir = tempfile::tempdir().unwrap();
    let disk = SmallDisk::new(dir.path());
    if !disk.mounted {
        nebula_testkit::skip(
            "frames_finished_before_the_disk_fills_are_kept_whole",
            "no tmpfs can be mounted here (needs root); a file-size limit cannot fill a disk",
            nebula_testkit::REQUIRE_MOUNT,
        );
        return;
    }
    let args = |folder: &Path| -> Vec<String> {
        ["animate", "-q", "--size", "16", "--width", "96", "--height", "96", "--duration", "1", "--fps", "12"]
            .iter()
            .map(|a| a.to_string())
            .chain(["-o".to_string(), folder.join("frame-%02d.png").to_str().unwrap().to_string()])
            .collect()
    };
    let whole = dir.path().join("whole");
    fs::create_dir(&whole).unwrap();
    let out = Command::new(env!("CARGO_BIN_EXE_nebula")).args(args(&whole)).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let frames = files_in(&whole);
    assert_eq!(frames.len(), 12);
    let total: u64 = frames.iter().map(|f| fs::metadata(f).unwrap().len()).sum();
    assert!(total > SMALL_DISK_BYTES, "the frames ({total} bytes) would all fit on the small disk");

    let out = Command::new(env!("CARGO_BIN_EXE_nebula")).args(args(&disk.path)).output().unwrap();
    let text = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{text}");
    assert_eq!(text.trim().lines().count(), 1, "{text}");
    assert!(text.contains("No space left"), "{text}");
    let kept = files_in(&disk.path);
    assert!(!kept.is_empty() && kept.len() < 12, "{kept:?}");
    for (k, path) in kept.iter().enumerate() {
        assert_eq!(path.file_name(), frames[k].file_name(), "not the first frames in order: {kept:?}");
        assert_eq!(fs::read(path).unwrap(), fs::read(&frames[k]).unwrap(), "{} is not whole", path.display());
    }
}

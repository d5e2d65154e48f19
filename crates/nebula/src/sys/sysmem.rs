//! How much memory this process may still use: the smaller of the kernel's MemAvailable and what
//! the control group leaves. `None` where neither can be read (then allocation failures are
//! still caught, just later).

use std::fs;
use std::path::{Path, PathBuf};

pub fn available_bytes() -> Option<u64> {
    available_bytes_under(Path::new("/"))
}

/// [`available_bytes`] with `/proc` and `/sys` read under `root`, so that tests can give it
/// sample files.
fn available_bytes_under(root: &Path) -> Option<u64> {
    let meminfo = fs::read_to_string(root.join("proc/meminfo")).ok().and_then(|text| mem_available(&text));
    let own = fs::read_to_string(root.join("proc/self/cgroup")).ok();
    let cgroup =
        match own.as_deref().map(|own| (cgroup_v2_headroom(root, own), cgroup_v1_headroom(root, own))) {
            Some((Some(a), Some(b))) => Some(a.min(b)),
            Some((a, b)) => a.or(b),
            None => None,
        };
    match (meminfo, cgroup) {
        (Some(a), Some(b)) => Some(a.min(b)),
        (a, b) => a.or(b),
    }
}

/// MemAvailable from /proc/meminfo's text, in bytes.
fn mem_available(meminfo: &str) -> Option<u64> {
    meminfo
        .lines()
        .find_map(|l| l.strip_prefix("MemAvailable:"))
        .and_then(|rest| rest.trim().strip_suffix("kB"))
        .and_then(|kb| kb.trim().parse::<u64>().ok())
        .map(|kb| kb * 1024)
}

fn read_number(path: &Path) -> Option<u64> {
    fs::read_to_string(path).ok()?.trim().parse::<u64>().ok()
}

/// The tightest limit of this process's cgroup (v2) and its ancestors, minus what each uses.
/// `own` is /proc/self/cgroup's text.
fn cgroup_v2_headroom(root: &Path, own: &str) -> Option<u64> {
    let path = own.lines().find_map(|l| l.strip_prefix("0::"))?.trim();
    let top = root.join("sys/fs/cgroup");
    let mut dir: PathBuf = top.join(path.trim_start_matches('/'));
    let mut tightest: Option<u64> = None;
    loop {
        // "max" (no limit) does not parse and is skipped.
        if let (Some(limit), Some(used)) =
            (read_number(&dir.join("memory.max")), read_number(&dir.join("memory.current")))
        {
            let headroom = limit.saturating_sub(used);
            tightest = Some(tightest.map_or(headroom, |t| t.min(headroom)));
        }
        if dir == top || !dir.pop() {
            break;
        }
    }
    tightest
}

/// The same for the memory controller of cgroup v1 (`memory.limit_in_bytes`, where "no limit" is
/// a huge number, which then does not bind).
fn cgroup_v1_headroom(root: &Path, own: &str) -> Option<u64> {
    let path = own.lines().find_map(|l| {
        let mut parts = l.splitn(3, ':');
        let (_, controllers, path) = (parts.next()?, parts.next()?, parts.next()?);
        controllers.split(',').any(|c| c == "memory").then_some(path)
    })?;
    let dir = root.join("sys/fs/cgroup/memory").join(path.trim_start_matches('/'));
    Some(
        read_number(&dir.join("memory.limit_in_bytes"))?
            .saturating_sub(read_number(&dir.join("memory.usage_in_bytes"))?),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    const MEMINFO: &str = "MemTotal:       24576000 kB\nMemFree:         1000000 kB\nMemAvailable:   20000000 kB\nBuffers:          100 kB\n";

    fn write(root: &Path, path: &str, text: &str) {
        let file = root.join(path);
        fs::create_dir_all(file.parent().unwrap()).unwrap();
        fs::write(file, text).unwrap();
    }

    #[test]
    fn meminfo_alone() {
        assert_eq!(mem_available(MEMINFO), Some(20_000_000 * 1024));
        assert_eq!(mem_available("MemTotal: 5 kB\n"), None);
        assert_eq!(mem_available("MemAvailable: lots\n"), None);
        let dir = tempfile::tempdir().unwrap();
        write(dir.path(), "proc/meminfo", MEMINFO);
        assert_eq!(available_bytes_under(dir.path()), Some(20_000_000 * 1024));
        assert_eq!(available_bytes_under(&dir.path().join("nothing")), None);
    }

    #[test]
    fn the_tightest_cgroup_v2_ancestor_binds() {
        let dir = tempfile::tempdir().unwrap();
        let root = dir.path();
        write(root, "proc/meminfo", MEMINFO);
        write(root, "proc/self/cgroup", "0::/user.slice/job\n");
        // The job itself has no limit; its parent leaves 3 GiB - 1 GiB.
        write(root, "sys/fs/cgroup/user.slice/job/memory.max", "max\n");
        write(root, "sys/fs/cgroup/user.slice/job/memory.current", "1000\n");
        write(root, "sys/fs/cgroup/user.slice/memory.max", &format!("{}\n", 3u64 << 30));
        write(root, "sys/fs/cgroup/user.slice/memory.current", &format!("{}\n", 1u64 << 30));
        assert_eq!(available_bytes_under(root), Some(2 << 30));
        // A limit above MemAvailable does not bind.
        write(root, "sys/fs/cgroup/user.slice/memory.max", &format!("{}\n", 1u64 << 40));
        assert_eq!(available_bytes_under(root), Some(20_000_000 * 1024));
    }

    #[test]
    fn cgroup_v1_memory_controller() {
        let dir = tempfile::tempdir().unwrap();
        let root = dir.path();
        write(root, "proc/self/cgroup", "12:cpu,cpuacct:/x\n11:memory:/docker/abc\n0::/\n");
        write(root, "sys/fs/cgroup/memory/docker/abc/memory.limit_in_bytes", "4294967296\n");
        write(root, "sys/fs/cgroup/memory/docker/abc/memory.usage_in_bytes", "1073741824\n");
        // No meminfo here: the cgroup alone answers.
        assert_eq!(available_bytes_under(root), Some(3 << 30));
        // Usage above the limit leaves nothing rather than wrapping.
        write(root, "sys/fs/cgroup/memory/docker/abc/memory.usage_in_bytes", "8589934592\n");
        assert_eq!(available_bytes_under(root), Some(0));
    }
}

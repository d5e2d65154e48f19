//! How much memory this process may still use: the smaller of the kernel's MemAvailable and what
//! the control group leaves. `None` where neither can be read (then allocation failures are
//! still caught, just later).

use std::fs;

pub fn available_bytes() -> Option<u64> {
    let meminfo = fs::read_to_string("/proc/meminfo").ok().and_then(|text| {
        text.lines()
            .find_map(|l| l.strip_prefix("MemAvailable:"))
            .and_then(|rest| rest.trim().strip_suffix("kB"))
            .and_then(|kb| kb.trim().parse::<u64>().ok())
            .map(|kb| kb * 1024)
    });
    let cgroup = match (cgroup_v2_headroom(), cgroup_v1_headroom()) {
        (Some(a), Some(b)) => Some(a.min(b)),
        (a, b) => a.or(b),
    };
    match (meminfo, cgroup) {
        (Some(a), Some(b)) => Some(a.min(b)),
        (a, b) => a.or(b),
    }
}

/// The tightest limit of this process's cgroup (v2) and its ancestors, minus what each uses.
fn cgroup_v2_headroom() -> Option<u64> {
    let own = fs::read_to_string("/proc/self/cgroup").ok()?;
    let path = own.lines().find_map(|l| l.strip_prefix("0::"))?.trim();
    let mut dir = std::path::PathBuf::from("/sys/fs/cgroup").join(path.trim_start_matches('/'));
    let mut tightest: Option<u64> = None;
    loop {
        let limit =
            fs::read_to_string(dir.join("memory.max")).ok().and_then(|l| l.trim().parse::<u64>().ok());
        let used =
            fs::read_to_string(dir.join("memory.current")).ok().and_then(|u| u.trim().parse::<u64>().ok());
        // "max" (no limit) does not parse and is skipped.
        if let (Some(limit), Some(used)) = (limit, used) {
            let headroom = limit.saturating_sub(used);
            tightest = Some(tightest.map_or(headroom, |t| t.min(headroom)));
        }
        if dir == std::path::Path::new("/sys/fs/cgroup") || !dir.pop() {
            break;
        }
    }
    tightest
}

/// The same for the memory controller of cgroup v1 (`memory.limit_in_bytes`, where "no limit" is
/// a huge number, which then does not bind).
fn cgroup_v1_headroom() -> Option<u64> {
    let own = fs::read_to_string("/proc/self/cgroup").ok()?;
    let path = own.lines().find_map(|l| {
        let mut parts = l.splitn(3, ':');
        let (_, controllers, path) = (parts.next()?, parts.next()?, parts.next()?);
        controllers.split(',').any(|c| c == "memory").then_some(path)
    })?;
    let dir = std::path::PathBuf::from("/sys/fs/cgroup/memory").join(path.trim_start_matches('/'));
    let read = |name: &str| fs::read_to_string(dir.join(name)).ok()?.trim().parse::<u64>().ok();
    Some(read("memory.limit_in_bytes")?.saturating_sub(read("memory.usage_in_bytes")?))
}

use std::fs::{self, File, OpenOptions, Permissions};
use std::io::{BufWriter, Write};
use std::os::unix::fs::{OpenOptionsExt, PermissionsExt};
use std::path::{Path, PathBuf};
use std::sync::Mutex;

use crate::error::{Error, Result};

/// Named temporary files not yet committed or dropped, so that an interrupted process can remove
/// them. Anonymous ones (`O_TMPFILE`) need no list: the kernel frees them with the process.
static PENDING: Mutex<Vec<PathBuf>> = Mutex::new(Vec::new());

/// Removes every named temporary file of an [`AtomicFile`] still open. For a front end's signal
/// handler: a killed process runs no destructors.
pub fn remove_pending() {
    let pending = PENDING.lock().unwrap_or_else(|poisoned| poisoned.into_inner());
    for path in pending.iter() {
        let _ = fs::remove_file(path);
    }
}

/// [`remove_pending`] for a process about to exit: the list stays locked, so that no other thread
/// can make a named temporary file between the removal and the exit.
pub fn remove_pending_before_exit() {
    let pending = PENDING.lock().unwrap_or_else(|poisoned| poisoned.into_inner());
    for path in pending.iter() {
        let _ = fs::remove_file(path);
    }
    std::mem::forget(pending);
}

fn remember(path: &Path) {
    PENDING.lock().unwrap_or_else(|poisoned| poisoned.into_inner()).push(path.to_path_buf());
}

fn forget(path: &Path) {
    let mut pending = PENDING.lock().unwrap_or_else(|poisoned| poisoned.into_inner());
    pending.retain(|p| p != path);
}

/// The longest file name most file systems take (ext4, xfs, btrfs, tmpfs: 255 bytes).
const NAME_MAX: usize = 255;

/// Symbolic links followed before giving up, as the kernel does (`ELOOP`).
const MAX_LINKS: usize = 40;

/// A file written under a temporary name beside its target and renamed into place by
/// [`AtomicFile::commit`]. Dropped without committing, it leaves nothing.
///
/// - [`AtomicFile::create`] checks, before any long computation, that the target can be written;
///   it creates nothing.
/// - The content goes to an anonymous file (`O_TMPFILE`) that has no name until commit, so that
///   even a process killed by SIGKILL or the out-of-memory killer leaves nothing behind. At
///   commit it is linked in under the target's name where there is no such file yet (no second
///   name at all), else under a temporary name then renamed over the target. Where the file
///   system has no anonymous files, it goes to a named temporary file, removed on error, on drop
///   and by [`remove_pending`].
/// - Temporary names are `.NAME.<16 random hex digits>.tmp`, created exclusively and drawn again
///   if taken: no other process, and no leftover of a killed run, can hold the name a run needs.
/// - A symbolic link is written through: its target is replaced and the link stays.
/// - A file that exists keeps its permissions; a read-only one is refused, not replaced.
#[derive(Debug)]
pub struct AtomicFile {
    target: PathBuf,
    folder: PathBuf,
    /// The existing target's permissions, given to the new file.
    permissions: Option<Permissions>,
    state: State,
    /// Where [`AtomicFile::commit`] leaves the file, whole but unnamed, for
    /// [`CommitGroup::commit_all`] to name with the others.
    group: Option<CommitGroup>,
}

/// Files that take their names together: each one's [`AtomicFile::commit`] writes and syncs it
/// but leaves it unnamed (an anonymous file, or a named temporary one), and
/// [`CommitGroup::commit_all`] then names them all, one rename each. A failure or a signal before
/// that leaves none of them; dropped without it, the group takes them all away. For outputs that
/// are one result in several files: a skybox's faces, a picture and the scene beside it.
#[derive(Debug, Clone, Default)]
pub struct CommitGroup(std::sync::Arc<Mutex<Vec<AtomicFile>>>);

impl CommitGroup {
    pub fn new() -> Self {
        Self::default()
    }

    /// Names every file committed into the group, in the order they were committed. Only the
    /// renames are left to do here, which fail only where the folder itself went away; a failure
    /// stops at that file, and those after it are taken away.
    pub fn commit_all(self) -> Result<()> {
        let files = std::mem::take(&mut *self.0.lock().unwrap_or_else(|p| p.into_inner()));
        for mut file in files {
            match std::mem::replace(&mut file.state, State::Done) {
                State::Sealed { file: sealed, temp } => file.place_sealed(&sealed, temp)?,
                other => file.state = other,
            }
        }
        Ok(())
    }
}

/// How many temporary names are drawn before giving up: a clash of 64 random bits is already
/// beyond chance, so a second one means something else is wrong.
const NAME_TRIES: usize = 8;

/// 64 random bits for a temporary name: from the kernel, or where it will not say, from the
/// time, the process and a count, mixed.
fn random_token() -> u64 {
    let mut bytes = [0u8; 8];
    #[cfg(target_os = "linux")]
    {
        // SAFETY: the buffer is 8 writable bytes, and getrandom writes at most that many.
        let got = unsafe { libc::getrandom(bytes.as_mut_ptr().cast(), bytes.len(), libc::GRND_NONBLOCK) };
        if got == bytes.len() as isize {
            return u64::from_le_bytes(bytes);
        }
    }
    static COUNT: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);
    let nanos =
        std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map_or(0, |d| d.as_nanos());
    let count = COUNT.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    // SplitMix64's finaliser (Steele et al. 2014), so that near inputs give far names.
    let mut z =
        (nanos as u64) ^ ((std::process::id() as u64) << 32) ^ count.wrapping_mul(0x9e37_79b9_7f4a_7c15);
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

#[derive(Debug)]
enum State {
    /// Checked but not opened: nothing on disk yet.
    Closed,
    /// Being written.
    Open { writer: BufWriter<File>, temp: Temp },
    /// Written and synced, waiting in a [`CommitGroup`] for its name.
    Sealed { file: File, temp: Temp },
    /// A named file that another program writes (ffmpeg).
    External(PathBuf),
    /// Committed or failed: nothing left to clean.
    Done,
}

#[derive(Debug)]
enum Temp {
    /// `O_TMPFILE`: linked in at commit.
    Anonymous,
    /// A named temporary file beside the target.
    Named(PathBuf),
}

impl AtomicFile {
    /// Checks that `target` can be written: its folder exists and can be written, and it is not a
    /// folder, a special file or a read-only file. A symbolic link is followed to the file it names.
    pub fn create(target: impl AsRef<Path>) -> Result<Self> {
        let given = target.as_ref();
        if given.file_name().is_none() || given.as_os_str().to_string_lossy().ends_with('/') {
            return Err(Error::format(given, "expected a file name, got a folder"));
        }
        let target = follow_links(given)?;
        let name_bytes = target.file_name().map_or(0, |n| n.len());
        if name_bytes > NAME_MAX {
            return Err(Error::format(
                given,
                format!("the file name is {name_bytes} bytes long; expected at most {NAME_MAX}"),
            ));
        }
        let folder = match target.parent() {
            Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
            _ => PathBuf::from("."),
        };
        let permissions = match fs::metadata(&target) {
            Ok(meta) if meta.is_dir() => {
                return Err(Error::format(given, "is a folder; expected a file name"));
            }
            Ok(meta) if !meta.is_file() => {
                return Err(Error::format(
                    given,
                    "is not a regular file (a device, pipe or socket); expected a file to write",
                ));
            }
            Ok(meta) if meta.permissions().mode() & 0o222 == 0 => {
                return Err(Error::format(
                    given,
                    "exists and is read-only; make it writable or remove it to replace it",
                ));
            }
            Ok(meta) => Some(meta.permissions()),
            Err(_) => None,
        };
        match fs::metadata(&folder) {
            Ok(meta) if meta.is_dir() => {}
            Ok(_) => return Err(Error::format(given, format!("{} is not a folder", folder.display()))),
            // The target is named: it is what the user typed.
            Err(e) => return Err(Error::io(given, e)),
        }
        let file = AtomicFile { target, folder, permissions, state: State::Closed, group: None };
        // An anonymous file proves the folder writable and vanishes when closed.
        match file.open_anonymous() {
            Ok(probe) => drop(probe),
            Err(Unsupported::No(e)) => return Err(Error::io(given, e)),
            Err(Unsupported::Yes) => {
                let (probe, path) = file.open_named()?;
                drop(probe);
                let _ = fs::remove_file(&path);
                forget(&path);
            }
        }
        Ok(file)
    }

    /// This file, committed with the others of `group` ([`CommitGroup`]) rather than alone.
    pub fn in_group(mut self, group: &CommitGroup) -> Self {
        self.group = Some(group.clone());
        self
    }

    /// The file's final name (a symbolic link's target, where one was given).
    pub fn target(&self) -> &Path {
        &self.target
    }

    /// A named temporary file for a program that writes the content itself (ffmpeg); it is
    /// renamed into place by [`AtomicFile::commit`] and removed if the run fails.
    pub fn external_path(&mut self) -> Result<PathBuf> {
        if let State::External(path) = &self.state {
            return Ok(path.clone());
        }
        assert!(matches!(self.state, State::Closed), "external_path before any writing");
        let (file, path) = self.open_named()?;
        drop(file);
        self.state = State::External(path.clone());
        Ok(path)
    }

    /// Where to write the content. The temporary file is made on the first call, so that nothing
    /// exists on disk until the bytes are ready.
    pub fn writer(&mut self) -> Result<&mut BufWriter<File>> {
        if matches!(self.state, State::Closed) {
            let (file, temp) = match self.open_anonymous() {
                Ok(file) => (file, Temp::Anonymous),
                Err(Unsupported::No(e)) => return Err(Error::io(&self.target, e)),
                Err(Unsupported::Yes) => {
                    let (file, path) = self.open_named()?;
                    (file, Temp::Named(path))
                }
            };
            self.state = State::Open { writer: BufWriter::with_capacity(1 << 20, file), temp };
        }
        match &mut self.state {
            State::Open { writer, .. } => Ok(writer),
            _ => panic!("writer after commit or external_path"),
        }
    }

    /// Flushes, syncs and moves the file into place. On failure nothing is left behind.
    pub fn commit(mut self) -> Result<()> {
        if matches!(self.state, State::Closed) {
            self.writer()?;
        }
        match std::mem::replace(&mut self.state, State::Done) {
            State::Open { writer, temp } => match self.group.take() {
                Some(group) => {
                    let file = self.seal(writer, &temp)?;
                    self.state = State::Sealed { file, temp };
                    group.0.lock().unwrap_or_else(|p| p.into_inner()).push(self);
                    Ok(())
                }
                None => self.finish(writer, temp),
            },
            State::External(path) => {
                // Another program wrote it: sync it here before it takes the target's name.
                let synced =
                    File::open(&path).and_then(|f| f.sync_all()).map_err(|e| Error::io(&self.target, e));
                let placed = synced.and_then(|()| self.place(&path));
                if placed.is_err() {
                    let _ = fs::remove_file(&path);
                }
                forget(&path);
                placed
            }
            State::Closed | State::Done | State::Sealed { .. } => unreachable!("opened above"),
        }
    }

    /// Flushes and syncs the content; on failure a named temporary file is taken away.
    fn seal(&self, writer: BufWriter<File>, temp: &Temp) -> Result<File> {
        let sealed = writer
            .into_inner()
            .map_err(|e| Error::io(&self.target, e.into_error()))
            .and_then(|file| file.sync_all().map(|()| file).map_err(|e| Error::io(&self.target, e)));
        if let (Err(_), Temp::Named(path)) = (&sealed, temp) {
            let _ = fs::remove_file(path);
            forget(path);
        }
        sealed
    }

    fn finish(&self, writer: BufWriter<File>, temp: Temp) -> Result<()> {
        let file = self.seal(writer, &temp)?;
        self.place_sealed(&file, temp)
    }

    /// Gives a sealed file the target's name; on failure nothing is left behind.
    fn place_sealed(&self, file: &File, temp: Temp) -> Result<()> {
        let named = match &temp {
            Temp::Named(path) => Some(path.clone()),
            Temp::Anonymous => None,
        };
        let result = (|| {
            match temp {
                Temp::Named(path) => self.place(&path),
                Temp::Anonymous => {
                    // No file by that name yet: the link is the commit, with no second name that
                    // a kill could leave behind.
                    match link_anonymous(file, &self.target) {
                        Ok(()) => return Ok(()),
                        Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => {}
                        Err(e) => return Err(Error::io(&self.target, e)),
                    }
                    let path = self.exclusively(|path| link_anonymous(file, path))?;
                    let placed = self.place(&path);
                    if placed.is_err() {
                        let _ = fs::remove_file(&path);
                    }
                    forget(&path);
                    placed
                }
            }
        })();
        if let Some(path) = named {
            if result.is_err() {
                let _ = fs::remove_file(&path);
            }
            forget(&path);
        }
        result
    }

    /// Renames a complete temporary file over the target.
    fn place(&self, temp: &Path) -> Result<()> {
        fs::rename(temp, &self.target).map_err(|e| Error::io(&self.target, e))
    }

    /// Writes the content with `write` and commits; an error names the target.
    pub fn write_with(
        mut self,
        write: impl FnOnce(&mut BufWriter<File>) -> std::io::Result<()>,
    ) -> Result<()> {
        let target = self.target.clone();
        write(self.writer()?).map_err(|e| Error::io(&target, e))?;
        self.commit()
    }

    /// Writes `bytes` and commits: for content that is ready in memory.
    pub fn write_all_and_commit(self, bytes: &[u8]) -> Result<()> {
        self.write_with(|out| out.write_all(bytes))
    }

    /// The mode a new file gets: the existing target's, else the usual 0666 less the umask.
    fn mode(&self) -> u32 {
        self.permissions.as_ref().map_or(0o666, |p| p.mode() & 0o7777)
    }

    fn open_anonymous(&self) -> std::result::Result<File, Unsupported> {
        // Linking it in later goes through /proc; without /proc, use a named file.
        if !Path::new("/proc/self/fd").is_dir() {
            return Err(Unsupported::Yes);
        }
        let opened =
            OpenOptions::new().write(true).mode(self.mode()).custom_flags(libc::O_TMPFILE).open(&self.folder);
        match opened {
            Ok(file) => {
                self.keep_permissions(&file).map_err(Unsupported::No)?;
                Ok(file)
            }
            // Kernels and file systems without O_TMPFILE answer one of these.
            Err(e) if matches!(e.raw_os_error(), Some(libc::EOPNOTSUPP | libc::EISDIR | libc::EINVAL)) => {
                Err(Unsupported::Yes)
            }
            Err(e) => Err(Unsupported::No(e)),
        }
    }

    /// Makes a file under a fresh temporary name with `make`, which must fail with
    /// `AlreadyExists` where the name is taken (as `O_EXCL` and `linkat` do): a taken name is
    /// drawn again. The name is listed (for [`remove_pending`]) from before it exists; the caller
    /// forgets it once it is gone.
    fn exclusively(&self, make: impl Fn(&Path) -> std::io::Result<()>) -> Result<PathBuf> {
        let mut last = None;
        for _ in 0..NAME_TRIES {
            let path = self.temp_name(random_token());
            // Listed before it exists, so that a signal never finds it unlisted.
            remember(&path);
            match make(&path) {
                Ok(()) => return Ok(path),
                Err(e) => {
                    forget(&path);
                    if e.kind() != std::io::ErrorKind::AlreadyExists {
                        return Err(Error::io(&self.target, e));
                    }
                    last = Some(e);
                }
            }
        }
        Err(Error::io(&self.target, last.expect("NAME_TRIES is above 0")))
    }

    fn open_named(&self) -> Result<(File, PathBuf)> {
        let opened = std::cell::RefCell::new(None);
        let path = self.exclusively(|path| {
            let file = OpenOptions::new().write(true).create_new(true).mode(self.mode()).open(path)?;
            *opened.borrow_mut() = Some(file);
            Ok(())
        })?;
        let file = opened.into_inner().expect("made by the call above");
        if let Err(e) = self.keep_permissions(&file) {
            let _ = fs::remove_file(&path);
            forget(&path);
            return Err(Error::io(&self.target, e));
        }
        Ok((file, path))
    }

    /// The umask narrows the mode given at open; an existing file's mode is restored exactly.
    fn keep_permissions(&self, file: &File) -> std::io::Result<()> {
        match &self.permissions {
            Some(p) => file.set_permissions(p.clone()),
            None => Ok(()),
        }
    }

    /// `.NAME.TOKEN.tmp` beside the target (`token` in 16 hex digits), shortened with a hash of
    /// the name where that would be longer than a file name may be.
    fn temp_name(&self, token: u64) -> PathBuf {
        let name = self.target.file_name().expect("checked in create").to_string_lossy();
        let suffix = format!(".{token:016x}.tmp");
        let mut temp = format!(".{name}{suffix}");
        if temp.len() > NAME_MAX {
            use std::hash::{Hash, Hasher};
            let mut hasher = std::collections::hash_map::DefaultHasher::new();
            name.hash(&mut hasher);
            let tag = format!("~{:016x}", hasher.finish());
            let mut keep = NAME_MAX - 1 - tag.len() - suffix.len();
            while !name.is_char_boundary(keep) {
                keep -= 1;
            }
            temp = format!(".{}{tag}{suffix}", &name[..keep]);
        }
        self.folder.join(temp)
    }
}

impl Drop for AtomicFile {
    fn drop(&mut self) {
        // Uncommitted: take the partial content away. An anonymous file goes with its handle.
        match std::mem::replace(&mut self.state, State::Done) {
            State::Open { writer, temp: Temp::Named(path) } => {
                drop(writer);
                let _ = fs::remove_file(&path);
                forget(&path);
            }
            State::Sealed { file, temp: Temp::Named(path) } => {
                drop(file);
                let _ = fs::remove_file(&path);
                forget(&path);
            }
            State::External(path) => {
                let _ = fs::remove_file(&path);
                forget(&path);
            }
            State::Open { temp: Temp::Anonymous, .. }
            | State::Sealed { temp: Temp::Anonymous, .. }
            | State::Closed
            | State::Done => {}
        }
    }
}

/// Why an anonymous temporary file could not be opened.
enum Unsupported {
    /// The file system has none: use a named one.
    Yes,
    /// A real failure (permissions, a full disk).
    No(std::io::Error),
}

/// Gives an `O_TMPFILE` file the name `path`.
fn link_anonymous(file: &File, path: &Path) -> std::io::Result<()> {
    use std::ffi::CString;
    use std::os::unix::ffi::OsStrExt;
    use std::os::unix::io::AsRawFd;
    let from = CString::new(format!("/proc/self/fd/{}", file.as_raw_fd())).expect("no NUL");
    let to = CString::new(path.as_os_str().as_bytes())
        .map_err(|_| std::io::Error::new(std::io::ErrorKind::InvalidInput, "a NUL in the file name"))?;
    // SAFETY: both are valid NUL-terminated strings that outlive the call.
    let status = unsafe {
        libc::linkat(libc::AT_FDCWD, from.as_ptr(), libc::AT_FDCWD, to.as_ptr(), libc::AT_SYMLINK_FOLLOW)
    };
    if status == 0 { Ok(()) } else { Err(std::io::Error::last_os_error()) }
}

/// The kernel's rule for links in shared folders (`fs.protected_symlinks`): in a sticky,
/// world-writable folder such as /tmp, a link is followed only if it belongs to this user or to
/// the folder's owner. Following it in user space must not get around that, or a link planted
/// in /tmp by someone else would have the target it names replaced.
fn refuse_planted_link(link: &Path, meta: &fs::Metadata) -> std::result::Result<(), String> {
    use std::os::unix::fs::MetadataExt;
    let folder = match link.parent() {
        Some(p) if !p.as_os_str().is_empty() => p,
        _ => Path::new("."),
    };
    let Ok(folder_meta) = fs::metadata(folder) else { return Ok(()) };
    let shared = folder_meta.mode() & 0o1002 == 0o1002;
    // SAFETY: geteuid has no preconditions and cannot fail.
    let me = unsafe { libc::geteuid() };
    if shared && meta.uid() != me && meta.uid() != folder_meta.uid() {
        return Err(format!(
            "is a symbolic link in the shared folder {} that belongs to another user; refusing to write through it",
            folder.display()
        ));
    }
    Ok(())
}

/// The file a path names once its symbolic links are followed (it need not exist: a dangling
/// link names the file to create).
fn follow_links(path: &Path) -> Result<PathBuf> {
    let mut current = path.to_path_buf();
    for _ in 0..MAX_LINKS {
        match fs::symlink_metadata(&current) {
            Ok(meta) if meta.file_type().is_symlink() => {
                refuse_planted_link(&current, &meta).map_err(|why| Error::format(path, why))?;
                let link = fs::read_link(&current).map_err(|e| Error::io(path, e))?;
                current = match current.parent() {
                    Some(parent) if link.is_relative() => parent.join(link),
                    _ => link,
                };
            }
            _ => return Ok(current),
        }
    }
    Err(Error::format(path, format!("more than {MAX_LINKS} symbolic links; expected a file")))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn entries(dir: &Path) -> Vec<String> {
        let mut names: Vec<String> = fs::read_dir(dir)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        names.sort();
        names
    }

    #[test]
    fn commit_renames_and_drop_cleans_up() {
        let dir = tempfile::tempdir().unwrap();
        let target = dir.path().join("out.bin");
        let mut file = AtomicFile::create(&target).unwrap();
        file.writer().unwrap().write_all(b"partial").unwrap();
        assert!(!target.exists());
        drop(file);
        assert!(!target.exists());
        assert!(entries(dir.path()).is_empty(), "temp file left behind");

        AtomicFile::create(&target).unwrap().write_all_and_commit(b"whole").unwrap();
        assert_eq!(fs::read(&target).unwrap(), b"whole");
        assert_eq!(entries(dir.path()), ["out.bin"]);
    }

    #[test]
    fn nothing_exists_on_disk_until_commit() {
        let dir = tempfile::tempdir().unwrap();
        let mut file = AtomicFile::create(dir.path().join("out.bin")).unwrap();
        assert!(entries(dir.path()).is_empty(), "create made a file");
        file.writer().unwrap().write_all(&[7; 3 << 20]).unwrap();
        assert!(entries(dir.path()).is_empty(), "the content has a name before commit");
        file.commit().unwrap();
        assert_eq!(entries(dir.path()), ["out.bin"]);
    }

    #[test]
    fn missing_folders_and_folders_as_targets_are_refused() {
        let dir = tempfile::tempdir().unwrap();
        assert!(AtomicFile::create(dir.path().join("no/such/folder/out.png")).is_err());
        assert!(AtomicFile::create(dir.path()).is_err());
        assert!(AtomicFile::create("/dev/null").is_err(), "a device is not replaced");
    }

    #[test]
    fn symbolic_links_are_written_through() {
        let dir = tempfile::tempdir().unwrap();
        let real = dir.path().join("real.png");
        fs::write(&real, b"old").unwrap();
        let link = dir.path().join("link.png");
        std::os::unix::fs::symlink("real.png", &link).unwrap();
        AtomicFile::create(&link).unwrap().write_all_and_commit(b"new").unwrap();
        assert!(fs::symlink_metadata(&link).unwrap().file_type().is_symlink(), "the link was replaced");
        assert_eq!(fs::read(&real).unwrap(), b"new");
        // A dangling link names the file to make.
        let dangling = dir.path().join("dangling.png");
        std::os::unix::fs::symlink("made.png", &dangling).unwrap();
        AtomicFile::create(&dangling).unwrap().write_all_and_commit(b"made").unwrap();
        assert_eq!(fs::read(dir.path().join("made.png")).unwrap(), b"made");
    }

    #[test]
    fn a_link_planted_by_another_user_in_a_sticky_folder_is_not_followed() {
        let dir = tempfile::tempdir().unwrap();
        let shared = dir.path().join("shared");
        fs::create_dir(&shared).unwrap();
        fs::set_permissions(&shared, Permissions::from_mode(0o1777)).unwrap();
        let victim = dir.path().join("victim.png");
        fs::write(&victim, b"mine").unwrap();
        let link = shared.join("out.png");
        std::os::unix::fs::symlink(&victim, &link).unwrap();
        // Someone else's link: only root can make one here.
        if std::os::unix::fs::lchown(&link, Some(65534), Some(65534)).is_err() {
            nebula_testkit::skip(
                "a_link_planted_by_another_user_in_a_sticky_folder_is_not_followed",
                "giving a link to another user needs root",
                nebula_testkit::REQUIRE_MOUNT,
            );
            return;
        }
        let error = AtomicFile::create(&link).unwrap_err().to_string();
        assert!(error.contains("belongs to another user; refusing to write through it"), "{error}");
        assert_eq!(fs::read(&victim).unwrap(), b"mine");
        // The same link in a folder that is not shared is followed.
        let private = dir.path().join("private.png");
        std::os::unix::fs::symlink(&victim, &private).unwrap();
        std::os::unix::fs::lchown(&private, Some(65534), Some(65534)).unwrap();
        AtomicFile::create(&private).unwrap().write_all_and_commit(b"new").unwrap();
        assert_eq!(fs::read(&victim).unwrap(), b"new");
    }

    #[test]
    fn an_existing_file_keeps_its_mode_and_a_read_only_one_is_refused() {
        let dir = tempfile::tempdir().unwrap();
        let target = dir.path().join("out.bin");
        fs::write(&target, b"old").unwrap();
        fs::set_permissions(&target, Permissions::from_mode(0o640)).unwrap();
        AtomicFile::create(&target).unwrap().write_all_and_commit(b"new").unwrap();
        assert_eq!(fs::metadata(&target).unwrap().permissions().mode() & 0o7777, 0o640);

        fs::set_permissions(&target, Permissions::from_mode(0o444)).unwrap();
        let error = AtomicFile::create(&target).unwrap_err().to_string();
        assert!(error.contains("read-only"), "{error}");
        assert_eq!(fs::read(&target).unwrap(), b"new");
    }

    #[test]
    fn a_group_is_named_all_at_once_or_not_at_all() {
        let dir = tempfile::tempdir().unwrap();
        let names = ["a.png", "b.png", "c.toml"];
        // Committed into a group, nothing is named until the group is.
        let group = CommitGroup::new();
        for name in names {
            AtomicFile::create(dir.path().join(name))
                .unwrap()
                .in_group(&group)
                .write_all_and_commit(name.as_bytes())
                .unwrap();
        }
        assert!(entries(dir.path()).is_empty(), "{:?}", entries(dir.path()));
        group.commit_all().unwrap();
        assert_eq!(entries(dir.path()), names);
        for name in names {
            assert_eq!(fs::read(dir.path().join(name)).unwrap(), name.as_bytes());
        }
        // A group dropped before it is named (a later file failed) leaves the old files as they
        // were and no new one.
        let group = CommitGroup::new();
        AtomicFile::create(dir.path().join("a.png"))
            .unwrap()
            .in_group(&group)
            .write_all_and_commit(b"new")
            .unwrap();
        AtomicFile::create(dir.path().join("d.png"))
            .unwrap()
            .in_group(&group)
            .write_all_and_commit(b"new")
            .unwrap();
        drop(group);
        assert_eq!(entries(dir.path()), names);
        assert_eq!(fs::read(dir.path().join("a.png")).unwrap(), b"a.png");
        // Files outside a group are committed at once, as before.
        AtomicFile::create(dir.path().join("e.png")).unwrap().write_all_and_commit(b"e").unwrap();
        assert!(dir.path().join("e.png").is_file());
    }

    #[test]
    fn temporary_names_are_drawn_again_where_taken() {
        let dir = tempfile::tempdir().unwrap();
        let target = dir.path().join("x.png");
        let file = AtomicFile::create(&target).unwrap();
        // Two draws differ; a maker that finds every name taken gives up with that error, and
        // leaves nothing listed or on disk.
        assert_ne!(file.temp_name(random_token()), file.temp_name(random_token()));
        let tries = std::cell::Cell::new(0);
        let taken = file.exclusively(|_| {
            tries.set(tries.get() + 1);
            Err(std::io::ErrorKind::AlreadyExists.into())
        });
        assert!(matches!(taken, Err(Error::Io { .. })), "{taken:?}");
        assert_eq!(tries.get(), NAME_TRIES);
        assert!(PENDING.lock().unwrap().iter().all(|p| !p.starts_with(dir.path())));
        // A name taken once is passed over for the next.
        let first = std::cell::Cell::new(true);
        let path = file
            .exclusively(|path| {
                if first.replace(false) {
                    return Err(std::io::ErrorKind::AlreadyExists.into());
                }
                fs::write(path, b"y")
            })
            .unwrap();
        assert_eq!(fs::read(&path).unwrap(), b"y");
        forget(&path);
        // The names a run of the old scheme would have used (`.x.png.PID.N.tmp`) do not stand
        // in the way, and commit leaves only the target.
        for n in 0..4 {
            fs::write(dir.path().join(format!(".x.png.{}.{n}.tmp", std::process::id())), b"old").unwrap();
        }
        fs::remove_file(&path).unwrap();
        file.write_all_and_commit(b"z").unwrap();
        assert_eq!(fs::read(&target).unwrap(), b"z");
        assert_eq!(entries(dir.path()).len(), 5, "{:?}", entries(dir.path()));
    }

    #[test]
    fn the_longest_legal_name_gets_a_temporary_name_that_fits() {
        let dir = tempfile::tempdir().unwrap();
        for name in ["a".repeat(250) + ".png", "é".repeat(125) + ".png"] {
            let target = dir.path().join(&name);
            let file = AtomicFile::create(&target).unwrap();
            assert!(file.temp_name(u64::MAX).file_name().unwrap().len() <= NAME_MAX);
            file.write_all_and_commit(b"x").unwrap();
            assert_eq!(fs::read(&target).unwrap(), b"x");
        }
    }
}

//! Files: the only part of the library that touches the file system.
//!
//! Every write goes to a temporary file beside the target and is renamed over it once complete,
//! so a failed or interrupted run never leaves a partial file under the target's name.

mod atomic;
pub mod exr;
pub mod nrrd;
pub mod png;
#[cfg(feature = "serde")]
pub mod scene;
pub mod vdb;

pub use atomic::{AtomicFile, CommitGroup, remove_pending, remove_pending_before_exit};

use std::fs::File;
use std::io::BufWriter;
use std::os::unix::fs::{FileTypeExt, OpenOptionsExt};
use std::path::Path;

use crate::error::{Error, Result};
use crate::grid::Volume;
use crate::sys::progress::Progress;
use nrrd::VolumeKind;

/// A volume format's writer, [`nrrd::write`] or [`vdb::write`], into an atomic file's buffer.
pub type WriteVolume = fn(&mut BufWriter<File>, &Volume, VolumeKind, &dyn Progress) -> std::io::Result<()>;

/// Writes a volume with a format's `write` into an already opened atomic file and commits it.
pub fn write_file(
    file: AtomicFile,
    write: WriteVolume,
    volume: &Volume,
    kind: VolumeKind,
    progress: &dyn Progress,
) -> Result<()> {
    file.write_with(|out| write(out, volume, kind, progress))
}

/// Opens an input file, which must be a regular file: a volume's length is checked against its
/// header before any reading, and a FIFO without a writer would block forever. Opened without
/// blocking and checked on the handle, so that nothing can swap the file in between.
pub fn open_input(path: &Path) -> Result<File> {
    let file = std::fs::OpenOptions::new()
        .read(true)
        .custom_flags(libc::O_NONBLOCK)
        .open(path)
        .map_err(|e| Error::io(path, e))?;
    let kind = file.metadata().map_err(|e| Error::io(path, e))?.file_type();
    let what = if kind.is_file() {
        return Ok(file);
    } else if kind.is_dir() {
        "a folder"
    } else if kind.is_fifo() {
        "a pipe or FIFO"
    } else if kind.is_char_device() || kind.is_block_device() {
        "a device"
    } else {
        "a socket"
    };
    Err(Error::format(path, format!("is {what}; expected a regular file (save a stream to a file first)")))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn only_regular_files_are_inputs() {
        let dir = tempfile::tempdir().unwrap();
        let fifo = dir.path().join("fifo");
        let name = std::ffi::CString::new(fifo.to_str().unwrap()).unwrap();
        // SAFETY: a valid NUL-terminated path.
        assert_eq!(unsafe { libc::mkfifo(name.as_ptr(), 0o600) }, 0);
        // A FIFO with no writer is refused at once instead of blocking.
        for (path, what) in [
            (fifo.as_path(), "a pipe or FIFO"),
            (dir.path(), "a folder"),
            (Path::new("/dev/null"), "a device"),
        ] {
            let error = open_input(path).unwrap_err().to_string();
            assert!(error.contains(&format!("is {what}; expected a regular file")), "{error}");
        }
        let file = dir.path().join("ok");
        std::fs::write(&file, b"x").unwrap();
        assert!(open_input(&file).is_ok());
    }
}

//! `remove_pending` removes every unfinished temporary file of the process, so it is tested in a
//! process of its own: beside the library's other tests it would remove their files too.

use std::fs;

use nebula::io::{AtomicFile, remove_pending};

#[test]
fn pending_files_can_be_removed_from_outside() {
    let dir = tempfile::tempdir().unwrap();
    let mut file = AtomicFile::create(dir.path().join("big.nrrd")).unwrap();
    // The named temporary file, as on a file system without anonymous files (and for ffmpeg).
    let temp = file.external_path().unwrap();
    fs::write(&temp, b"half").unwrap();
    assert_eq!(fs::read_dir(dir.path()).unwrap().count(), 1);
    remove_pending();
    assert_eq!(fs::read_dir(dir.path()).unwrap().count(), 0);
    drop(file);
    assert_eq!(fs::read_dir(dir.path()).unwrap().count(), 0);
}

//! Large buffers: refused rather than aborted when memory is short, backed by transparent huge
//! pages where the kernel offers them, and filled in parallel.
//!
//! A 256^3 volume is 256 MiB; with 4 KiB pages the first touch of each page costs a fault, which
//! made allocating a volume take longer than baking it. With 2 MiB pages there are 512 times fewer.

use rayon::prelude::*;

use crate::error::{Error, Result};

/// A vector of `len` copies of `value`, or an out-of-memory error naming `what`.
pub fn filled<T: Copy + Send + Sync>(len: usize, value: T, what: &'static str) -> Result<Vec<T>> {
    let bytes = len.checked_mul(std::mem::size_of::<T>());
    let refuse = || Error::OutOfMemory { what, bytes: bytes.map_or(u64::MAX, |b| b as u64) };
    let bytes = bytes.ok_or_else(refuse)?;
    let mut v: Vec<T> = Vec::new();
    v.try_reserve_exact(len).map_err(|_| refuse())?;
    advise_huge_pages(v.as_mut_ptr().cast(), bytes);
    v.spare_capacity_mut()[..len].par_chunks_mut(1 << 15).for_each(|chunk| {
        for slot in chunk {
            slot.write(value);
        }
    });
    // SAFETY: the loop above initialised all `len` elements, and `len` is within the capacity
    // reserved.
    unsafe { v.set_len(len) };
    Ok(v)
}

#[cfg(target_os = "linux")]
fn advise_huge_pages(ptr: *mut u8, bytes: usize) {
    const HUGE: usize = 2 << 20;
    if bytes < 2 * HUGE {
        return;
    }
    // Only whole 2 MiB pages inside the buffer can be huge.
    let start = (ptr as usize).next_multiple_of(HUGE);
    let end = (ptr as usize + bytes) / HUGE * HUGE;
    if end > start {
        // SAFETY: [start, end) lies inside the allocation just reserved; madvise only changes how
        // the kernel backs it, and failure (e.g. no THP support) is harmless.
        unsafe {
            libc::madvise(start as *mut libc::c_void, end - start, libc::MADV_HUGEPAGE);
        }
    }
}

#[cfg(not(target_os = "linux"))]
fn advise_huge_pages(_ptr: *mut u8, _bytes: usize) {}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fills_and_refuses() {
        let v = filled(100_000, 7u32, "test").unwrap();
        assert!(v.len() == 100_000 && v.iter().all(|&x| x == 7));
        assert!(matches!(filled(usize::MAX / 2, 0u64, "test"), Err(Error::OutOfMemory { .. })));
    }
}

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

/// A vector of `len` zeroed values whose pages are only backed as they are first written, or an
/// out-of-memory error naming `what`: for a buffer filled slice by slice while another is
/// released ([`release`]), so that the two need not be resident at once.
pub(crate) fn zeroed<T: Zeroable>(len: usize, what: &'static str) -> Result<Vec<T>> {
    let refuse = || Error::OutOfMemory {
        what,
        bytes: len.checked_mul(std::mem::size_of::<T>()).map_or(u64::MAX, |b| b as u64),
    };
    let layout = std::alloc::Layout::array::<T>(len).map_err(|_| refuse())?;
    if layout.size() == 0 {
        return Ok(Vec::new());
    }
    // SAFETY: the layout has a non-zero size. The allocator zeroes the block (for large blocks by
    // mapping fresh pages, untouched until written), and all-zero bytes are a valid `T` (the
    // `Zeroable` promise). The vector takes the block with the layout it was allocated with.
    unsafe {
        let ptr = std::alloc::alloc_zeroed(layout).cast::<T>();
        if ptr.is_null() {
            return Err(refuse());
        }
        advise_huge_pages(ptr.cast(), layout.size());
        Ok(Vec::from_raw_parts(ptr, len, len))
    }
}

/// Types for which all-zero bytes are a valid value.
///
/// # Safety
/// Every bit pattern of zeros must be a valid value of the type.
pub(crate) unsafe trait Zeroable: Copy {}
// SAFETY: zero bytes are 0 (integers) and +0.0 (floats); arrays of them are zeros throughout.
unsafe impl Zeroable for f32 {}
unsafe impl Zeroable for u16 {}
unsafe impl<T: Zeroable, const N: usize> Zeroable for [T; N] {}

/// Gives the pages wholly inside `buf` back to the kernel, for a buffer that has been read for
/// the last time: what it held reads as zero afterwards, and its memory is no longer resident.
pub(crate) fn release<T: Zeroable>(buf: &mut [T]) {
    const PAGE: usize = 4096;
    let start = (buf.as_mut_ptr() as usize).next_multiple_of(PAGE);
    let end = (buf.as_mut_ptr() as usize + std::mem::size_of_val(buf)) / PAGE * PAGE;
    #[cfg(target_os = "linux")]
    if end > start {
        // SAFETY: [start, end) lies inside `buf`, which this call borrows mutably, so nothing else
        // reads it meanwhile. MADV_DONTNEED on private anonymous memory keeps the pages mapped and
        // makes them read as zero, a valid `T`; on memory it cannot drop it fails harmlessly.
        unsafe {
            libc::madvise(start as *mut libc::c_void, end - start, libc::MADV_DONTNEED);
        }
    }
    #[cfg(not(target_os = "linux"))]
    let _ = (start, end);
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

    #[test]
    fn zeroed_buffers_are_zero_and_released_ones_read_as_zero() {
        let mut v = zeroed::<[u16; 4]>(1 << 20, "test").unwrap();
        assert!(v.len() == 1 << 20 && v.iter().all(|&x| x == [0; 4]));
        v[12345] = [1, 2, 3, 4];
        assert_eq!(v[12345], [1, 2, 3, 4]);
        assert!(matches!(zeroed::<f32>(usize::MAX / 2, "test"), Err(Error::OutOfMemory { .. })));
        let mut w = filled(1 << 20, 7.0f32, "test").unwrap();
        release(&mut w[1000..]);
        // Only whole pages inside the slice go: the values before them are kept.
        assert!(w[..1000].iter().all(|&x| x == 7.0));
        let page = 4096 / 4;
        let tail = &w[2 * page + 1000..w.len() - 2 * page];
        #[cfg(target_os = "linux")]
        assert!(tail.iter().all(|&x| x == 0.0), "released pages read as zero");
        assert!(tail.iter().all(|&x| x == 0.0 || x == 7.0));
    }
}

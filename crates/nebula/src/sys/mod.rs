//! What every stage stands on: SIMD dispatch, large allocations and the memory left for them,
//! progress reporting, and the comparisons that check fast paths against their references.

pub mod alloc;
pub mod compare;
pub mod progress;
pub mod simd;
pub mod sysmem;

/// Runs `work` on a pool of `threads` threads and checks it gives what one thread gives: for
/// the tests that every stage is independent of the thread count.
#[cfg(test)]
pub(crate) fn same_on_one_thread_and_three<T: Send + PartialEq + std::fmt::Debug>(
    work: impl Fn() -> T + Send + Sync,
) -> T {
    let on = |threads| rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap().install(&work);
    let one = on(1);
    assert_eq!(one, on(3), "one thread and three differ");
    one
}

//! What every stage stands on: SIMD dispatch, large allocations, progress reporting, and the
//! comparisons that check fast paths against their references.

pub mod alloc;
pub mod compare;
pub mod progress;
pub mod simd;

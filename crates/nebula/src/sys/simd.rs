//! Runtime SIMD dispatch.
//!
//! Hot loops are written once, as plain Rust over slices, in `#[inline(always)]` bodies; the
//! [`kernel!`] macro compiles each body three times (AVX-512, AVX2 and baseline) and picks one at
//! run time. The bodies use no fused multiply-add and no reassociation, so every level computes the
//! same operations in the same order per element: results are bit-identical across levels, which
//! the tests check.

use std::sync::atomic::{AtomicU8, Ordering};

/// An instruction-set level a kernel can be compiled for.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum Level {
    /// Whatever the baseline target offers (SSE2 on x86-64).
    Scalar,
    /// AVX2 (256-bit vectors with gathers).
    Avx2,
    /// AVX-512 F/VL/BW/DQ (512-bit vectors with gathers and masks).
    Avx512,
}

impl Level {
    /// Every level, lowest first.
    pub const ALL: [Level; 3] = [Level::Scalar, Level::Avx2, Level::Avx512];

    /// Its name, as `NEBULA_SIMD` spells it.
    pub fn name(self) -> &'static str {
        match self {
            Level::Scalar => "scalar",
            Level::Avx2 => "avx2",
            Level::Avx512 => "avx512",
        }
    }

    /// The level named `name`, if any.
    pub fn from_name(name: &str) -> Option<Level> {
        Level::ALL.into_iter().find(|l| l.name() == name)
    }

    /// The best level this CPU supports.
    pub fn detect() -> Level {
        #[cfg(target_arch = "x86_64")]
        {
            if std::arch::is_x86_feature_detected!("avx512f")
                && std::arch::is_x86_feature_detected!("avx512vl")
                && std::arch::is_x86_feature_detected!("avx512bw")
                && std::arch::is_x86_feature_detected!("avx512dq")
                && std::arch::is_x86_feature_detected!("avx2")
                && std::arch::is_x86_feature_detected!("fma")
            {
                return Level::Avx512;
            }
            if std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma") {
                return Level::Avx2;
            }
        }
        Level::Scalar
    }

    /// Whether this CPU can run kernels compiled for this level.
    pub fn is_supported(self) -> bool {
        self <= Level::detect()
    }
}

const UNSET: u8 = u8::MAX;
static CAP: AtomicU8 = AtomicU8::new(UNSET);

/// Caps the level kernels use from now on (for tests and benchmarks); the detected level is used
/// where the cap is higher.
pub fn set_cap(level: Level) {
    CAP.store(level as u8, Ordering::Relaxed);
}

/// The level kernels use: the detected one, lowered to the cap if one is set.
pub fn active() -> Level {
    let detected = Level::detect();
    match CAP.load(Ordering::Relaxed) {
        UNSET => detected,
        cap => Level::ALL.into_iter().find(|l| *l as u8 == cap).map_or(detected, |c| c.min(detected)),
    }
}

/// Defines `$name(level, args...)`, which runs `$body(args...)` compiled for `level`.
/// `$body` must be `#[inline(always)]` so that each instance is compiled with its level's features.
macro_rules! kernel {
    ($vis:vis fn $name:ident => $body:ident ( $($arg:ident : $ty:ty),* $(,)? ) $(-> $ret:ty)?) => {
        $vis fn $name(level: $crate::sys::simd::Level, $($arg: $ty),*) $(-> $ret)? {
            #[cfg(target_arch = "x86_64")]
            #[target_feature(enable = "avx512f,avx512vl,avx512bw,avx512dq,avx2,fma")]
            fn avx512($($arg: $ty),*) $(-> $ret)? {
                $body($($arg),*)
            }
            #[cfg(target_arch = "x86_64")]
            #[target_feature(enable = "avx2,fma")]
            fn avx2($($arg: $ty),*) $(-> $ret)? {
                $body($($arg),*)
            }
            match level {
                #[cfg(target_arch = "x86_64")]
                // SAFETY: `level` is only ever a level the CPU supports (`Level::active` never
                // exceeds `Level::detect`, and callers pass nothing else).
                $crate::sys::simd::Level::Avx512 if level.is_supported() => unsafe { avx512($($arg),*) },
                #[cfg(target_arch = "x86_64")]
                // SAFETY: as above.
                $crate::sys::simd::Level::Avx2 if level.is_supported() => unsafe { avx2($($arg),*) },
                _ => $body($($arg),*),
            }
        }
    };
}
pub(crate) use kernel;

/// The levels a test compares: every level this CPU runs. The others are reported as skipped, or
/// fail the test under `NEBULA_REQUIRE_SIMD=1`, so that a comparison of scalar with scalar never
/// passes for one of all levels.
#[cfg(test)]
pub(crate) fn levels_under_test(test: &str) -> Vec<Level> {
    Level::ALL
        .into_iter()
        .filter(|level| {
            let supported = level.is_supported();
            if !supported {
                let reason = format!("this CPU cannot run the {} kernels", level.name());
                nebula_testkit::skip(test, &reason, nebula_testkit::REQUIRE_SIMD);
            }
            supported
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_round_trip_and_levels_order() {
        for level in Level::ALL {
            assert_eq!(Level::from_name(level.name()), Some(level));
        }
        assert!(Level::Scalar < Level::Avx2 && Level::Avx2 < Level::Avx512);
        assert!(Level::Scalar.is_supported());
        assert!(active() <= Level::detect());
    }
}

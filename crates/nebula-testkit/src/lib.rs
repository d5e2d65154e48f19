//! What the workspace's tests share.
//!
//! A test that cannot run here (no GPU adapter, no X server, a CPU without AVX-512, no OpenVDB
//! reader) must not pass silently. [`skip`] writes one line straight to the process's stderr, past
//! the test harness's output capture, so that it shows in `cargo test`'s output; and where the
//! environment variable that CI sets for that resource is `1`, it fails the test instead.

use std::io::Write;

/// Set by CI, which installs lavapipe, Xvfb and xdotool: a missing adapter, X server or tool fails.
pub const REQUIRE_GPU: &str = "NEBULA_REQUIRE_GPU";
/// Set by CI, whose machines have AVX-512: a SIMD level the CPU lacks fails.
pub const REQUIRE_SIMD: &str = "NEBULA_REQUIRE_SIMD";
/// Set where OpenVDB's Python module (pyopenvdb, with numpy) is installed: a missing one fails the
/// tests that read VDB files back with it.
pub const REQUIRE_OPENVDB: &str = "NEBULA_REQUIRE_OPENVDB";
/// Set where ffmpeg and ffprobe are installed: a missing one fails the video tests.
pub const REQUIRE_FFMPEG: &str = "NEBULA_REQUIRE_FFMPEG";

/// Set where pynrrd, SimpleITK and VTK are installed (CI puts them in a virtual environment and
/// names its interpreter in `NEBULA_NRRD_PYTHON`): a missing one fails the NRRD reader tests.
pub const REQUIRE_NRRD_READERS: &str = "NEBULA_REQUIRE_NRRD_READERS";

/// Set where the tests run as root and may mount a small tmpfs (CI does): a test that needs a
/// disk that really fills up fails instead of skipping.
pub const REQUIRE_MOUNT: &str = "NEBULA_REQUIRE_MOUNT";

/// Whether `flag` is set to 1.
pub fn required(flag: &str) -> bool {
    std::env::var(flag).as_deref() == Ok("1")
}

/// Reports that `test` skips what it cannot do here, because of `reason`: a visible line, or a
/// panic where `flag` is set to 1.
#[track_caller]
pub fn skip(test: &str, reason: &str, flag: &str) {
    assert!(!required(flag), "{flag}=1, but {test} cannot run: {reason}");
    let line = format!("SKIPPED {test}: {reason} (set {flag}=1 to make this a failure)\n");
    // Not `eprintln!`: the harness captures that, and a skip must be seen.
    let _ = std::io::stderr().lock().write_all(line.as_bytes());
}

/// 64-bit FNV-1a of `bytes`: a small, stable checksum for recorded outputs.
pub fn fnv1a(bytes: &[u8]) -> u64 {
    bytes.iter().fold(0xcbf2_9ce4_8422_2325, |h, &b| (h ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fnv1a_matches_its_published_test_vectors() {
        assert_eq!(fnv1a(b""), 0xcbf2_9ce4_8422_2325);
        assert_eq!(fnv1a(b"a"), 0xaf63_dc4c_8601_ec8c);
        assert_eq!(fnv1a(b"foobar"), 0x8594_4171_f739_67e8);
    }

    #[test]
    fn a_required_resource_fails_and_an_optional_one_is_reported() {
        // A flag no one sets: the skip is reported and the test goes on.
        skip("this test", "nothing is missing", "NEBULA_TESTKIT_NEVER_SET");
        let flag = "NEBULA_TESTKIT_SELF_TEST";
        // SAFETY: this test is the only user of this variable, and no other thread reads it.
        unsafe { std::env::set_var(flag, "1") };
        let failed = std::panic::catch_unwind(|| skip("this test", "the resource is missing", flag));
        unsafe { std::env::remove_var(flag) };
        let message = *failed.unwrap_err().downcast::<String>().unwrap();
        assert!(message.contains("NEBULA_TESTKIT_SELF_TEST=1, but this test cannot run"), "{message}");
    }
}

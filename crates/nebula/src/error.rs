//! The library's one error type.

use std::fmt;
use std::path::PathBuf;

/// Everything that can go wrong in the library. Each variant names the input at fault and what was
/// expected, so that a front end can print it as one line.
#[derive(Debug)]
#[non_exhaustive]
pub enum Error {
    /// A parameter lies outside its valid range. `name` is the parameter's name as the command line
    /// spells it (without the leading dashes).
    InvalidParameter {
        /// The parameter, e.g. `size` or `fov`.
        name: &'static str,
        /// What a valid value looks like.
        expected: String,
        /// The value that was given, as text.
        got: String,
    },
    /// A volume or image would need more memory than can be had.
    OutOfMemory {
        /// What was being allocated.
        what: &'static str,
        /// How many bytes it needs.
        bytes: u64,
    },
    /// Reading or writing a file failed.
    Io {
        /// The file.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
    /// A file exists but its content is not what was expected (a malformed NRRD header, truncated
    /// data, an unsupported type, a volume of the wrong kind, a broken PNG).
    Format {
        /// The file.
        path: PathBuf,
        /// What is wrong and what was expected.
        reason: String,
    },
    /// A job refused before any work, already worded as one line that names the option at
    /// fault (`--low-memory: cannot stream with --gpu; ...`, `--size 1024: the job needs ...`).
    Refused(String),
    /// An input named by an option (`--density FILE`) could not be read: what went wrong is
    /// `source`, kept whole.
    Input {
        /// The option, as the command line spells it (`--density`).
        option: &'static str,
        source: Box<Error>,
    },
    /// The GPU (or another device) failed: no adapter, its limits, a lost device.
    Device(String),
}

/// The library's result type.
pub type Result<T, E = Error> = std::result::Result<T, E>;

impl Error {
    /// Shorthand for [`Error::InvalidParameter`].
    pub fn invalid(name: &'static str, expected: impl Into<String>, got: impl fmt::Display) -> Self {
        Error::InvalidParameter { name, expected: expected.into(), got: compact_numbers(&got.to_string()) }
    }

    /// Shorthand for [`Error::Refused`].
    pub fn refused(line: impl Into<String>) -> Self {
        Error::Refused(line.into())
    }

    /// This error as the failure of the input that `option` named (`--density FILE: ...`).
    pub fn for_option(self, option: &'static str) -> Self {
        Error::Input { option, source: Box::new(self) }
    }

    pub(crate) fn format(path: impl Into<PathBuf>, reason: impl Into<String>) -> Self {
        Error::Format { path: path.into(), reason: reason.into() }
    }

    pub(crate) fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        Error::Io { path: path.into(), source }
    }
}

/// Each comma-separated number written in whichever of its plain and exponent forms is shorter,
/// so that 1e30 is echoed as `1e30`, not as 31 digits.
pub(crate) fn compact_numbers(text: &str) -> String {
    text.split(',')
        .map(|part| match part.trim().parse::<f64>() {
            // Only long ones: `--size 100000` is echoed as typed, not as 1e5.
            Ok(v) if v.is_finite() && part.trim().len() > 12 && format!("{v:e}").len() < part.len() => {
                format!("{v:e}")
            }
            _ => part.to_string(),
        })
        .collect::<Vec<_>>()
        .join(",")
}

impl fmt::Display for Error {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Error::InvalidParameter { name, expected, got } => {
                write!(f, "{name}: expected {expected}, got {got}")
            }
            Error::OutOfMemory { what, bytes } => {
                write!(f, "{what} needs {} of memory, which could not be allocated", human_bytes(*bytes))
            }
            Error::Io { path, source } => write!(f, "{}: {source}", path.display()),
            Error::Format { path, reason } => write!(f, "{}: {reason}", path.display()),
            Error::Refused(line) => f.write_str(line),
            Error::Input { option, source } => write!(f, "{option} {source}"),
            Error::Device(why) => write!(f, "--gpu: {why}"),
        }
    }
}

impl std::error::Error for Error {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            Error::Io { source, .. } => Some(source),
            Error::Input { source, .. } => Some(source.as_ref()),
            _ => None,
        }
    }
}

/// Formats a byte count the way people read memory sizes: `1.5 GiB`.
pub fn human_bytes(bytes: u64) -> String {
    const UNITS: [&str; 5] = ["B", "KiB", "MiB", "GiB", "TiB"];
    let mut value = bytes as f64;
    let mut unit = 0;
    while value >= 1024.0 && unit + 1 < UNITS.len() {
        value /= 1024.0;
        unit += 1;
    }
    if unit == 0 { format!("{bytes} B") } else { format!("{value:.1} {}", UNITS[unit]) }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bytes_read_like_memory_sizes() {
        assert_eq!(human_bytes(512), "512 B");
        assert_eq!(human_bytes(1536), "1.5 KiB");
        assert_eq!(human_bytes(32 << 30), "32.0 GiB");
    }

    #[test]
    fn invalid_parameter_names_the_input_and_the_expectation() {
        let e = Error::invalid("size", "an integer of at least 8", 4);
        assert_eq!(e.to_string(), "size: expected an integer of at least 8, got 4");
    }

    #[test]
    fn huge_and_tiny_numbers_are_echoed_short() {
        let star = format!("{},{},{}", 1e30f32, 0.25f32, 1e-12f32);
        let e = Error::invalid("star", "a point", star);
        assert_eq!(e.to_string(), "star: expected a point, got 1e30,0.25,1e-12");
        assert_eq!(compact_numbers("sho"), "sho");
        assert_eq!(compact_numbers("100000"), "100000");
    }
}

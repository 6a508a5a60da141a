use std::fmt;
use std::path::PathBuf;

use crate::validate::Invalid;

/// Where a setting came from: a file (and the line, when the file holds the key), a command-line
/// flag, or the built-in defaults.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Location {
    /// A file path, a flag such as `--set timing.rate_hz=0`, or `built-in defaults`.
    pub origin: String,
    /// 1-based line in the file, when known.
    pub line: Option<usize>,
}

impl fmt::Display for Location {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self.line {
            Some(line) => write!(f, "{}:{line}", self.origin),
            None => f.write_str(&self.origin),
        }
    }
}

/// Why a config could not be loaded. Each renders as one line naming the file, the key path and,
/// where known, the line; all of them are bad input (exit status 2 in the binary).
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    /// The file could not be read.
    #[error("{}: cannot read the config file: {source}", path.display())]
    Read {
        /// The file asked for.
        path: PathBuf,
        /// What the OS said.
        source: std::io::Error,
    },
    /// The file is binary, not text.
    #[error("{}: not a TOML file: it is not UTF-8 text", path.display())]
    NotText {
        /// The file asked for.
        path: PathBuf,
    },
    /// The text is not TOML.
    #[error("{at}: not valid TOML: {message}")]
    Syntax {
        /// File and line.
        at: Location,
        /// The parser's message.
        message: String,
    },
    /// A key that does not exist, or a value of the wrong type.
    #[error("{at}: {key}: {message}")]
    Key {
        /// File and line, or the flag.
        at: Location,
        /// Dotted key path.
        key: String,
        /// What is wrong.
        message: String,
    },
    /// A value outside its range or breaking a cross-field rule.
    #[error("{at}: {} = {}: {}", invalid.key, invalid.value, invalid.reason)]
    Invalid {
        /// File and line, or the flag.
        at: Location,
        /// The rule that failed.
        invalid: Invalid,
    },
    /// A command-line override that is not `KEY=VALUE`.
    #[error("{origin}: {message}")]
    Override {
        /// The flag as given.
        origin: String,
        /// What is wrong.
        message: String,
    },
}

impl ConfigError {
    /// The dotted key path at fault, when the error concerns one key.
    pub fn key(&self) -> Option<&str> {
        match self {
            Self::Key { key, .. } => Some(key),
            Self::Invalid { invalid, .. } => Some(&invalid.key),
            _ => None,
        }
    }
}

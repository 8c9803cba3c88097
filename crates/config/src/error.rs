//! The one error type of the configuration: file, key, line and message.

use super::*;

/// A configuration error: which file, which key, which line, and what is wrong.
#[derive(Debug, Clone, PartialEq)]
pub struct ConfigError {
    /// The file (or `--set` for a command-line override).
    pub file: String,
    /// The dotted key, when the error belongs to one.
    pub key: Option<String>,
    /// The 1-based line in the file, when the source has it.
    pub line: Option<usize>,
    /// What is wrong, quoting the bad value.
    pub message: String,
}

impl fmt::Display for ConfigError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}", self.file)?;
        if let Some(l) = self.line {
            write!(f, ":{l}")?;
        }
        if let Some(k) = &self.key {
            write!(f, ": key `{k}`")?;
        }
        write!(f, ": {}", self.message)
    }
}

impl std::error::Error for ConfigError {}

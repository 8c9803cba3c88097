//! [`ConfigError`]: the one error type of a bad configuration value, for every crate that
//! checks one (the configuration's `load`, the board's `[board]` tables in `pendubot-daq`, the
//! safety monitor's `[safety]` in `pendubot-control`). It lives here, at the bottom of the
//! workspace, so that all of them can return the same type: a crate that does not know the file
//! returns the key and the message ([`ConfigError::at_key`]), and `pendubot_config::load` adds
//! the file and the line it knows.

use std::fmt;

/// A configuration error: which file, which key, which line, and what is wrong.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ConfigError {
    /// The file (or `--set` for a command-line override); empty while the checking crate does
    /// not know it yet.
    pub file: String,
    /// The dotted key, when the error belongs to one, e.g. `board.joint1.counts_per_rev`.
    pub key: Option<String>,
    /// The 1-based line in the file, when the source has it.
    pub line: Option<usize>,
    /// What is wrong, quoting the bad value.
    pub message: String,
}

impl ConfigError {
    /// An error on the dotted `key` whose file is not known here (the loader adds it).
    pub fn at_key(key: impl Into<String>, message: impl Into<String>) -> ConfigError {
        ConfigError {
            file: String::new(),
            key: Some(key.into()),
            line: None,
            message: message.into(),
        }
    }

    /// An error of `file` as a whole (no key, no line).
    pub fn in_file(file: impl Into<String>, message: impl Into<String>) -> ConfigError {
        ConfigError {
            file: file.into(),
            key: None,
            line: None,
            message: message.into(),
        }
    }

    /// The key split at its dots (empty without a key).
    pub fn key_path(&self) -> Vec<String> {
        self.key
            .as_deref()
            .map(|k| k.split('.').map(str::to_string).collect())
            .unwrap_or_default()
    }
}

impl fmt::Display for ConfigError {
    /// `FILE:LINE: key `KEY`: MESSAGE`, leaving out what is not known.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let mut sep = "";
        if !self.file.is_empty() {
            write!(f, "{}", self.file)?;
            if let Some(l) = self.line {
                write!(f, ":{l}")?;
            }
            sep = ": ";
        }
        if let Some(k) = &self.key {
            write!(f, "{sep}key `{k}`")?;
            sep = ": ";
        }
        write!(f, "{sep}{}", self.message)
    }
}

impl std::error::Error for ConfigError {}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_message_names_what_is_known_of_file_line_and_key() {
        let mut e = ConfigError::at_key("board.joint1.counts_per_rev", "must be positive, got 0");
        assert_eq!(
            e.to_string(),
            "key `board.joint1.counts_per_rev`: must be positive, got 0"
        );
        assert_eq!(e.key_path(), ["board", "joint1", "counts_per_rev"]);
        e.file = "config/rig.toml".into();
        e.line = Some(12);
        assert_eq!(
            e.to_string(),
            "config/rig.toml:12: key `board.joint1.counts_per_rev`: must be positive, got 0"
        );
        let whole = ConfigError::in_file("gains.toml", "cannot read it");
        assert_eq!(whole.to_string(), "gains.toml: cannot read it");
        assert!(whole.key_path().is_empty());
    }
}

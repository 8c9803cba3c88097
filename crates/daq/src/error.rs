//! The error type of the hardware backends ([`DaqError`]) and of their configuration
//! ([`ConfigError`], the workspace's one, re-exported).
//!
//! Messages are lower-case, quote the bad value and, for errors that come from a vendor library,
//! carry that library's own text (`msg_get_error_messageA`, `comedi_strerror`) and its code.

use crate::{BoardError, ErrorKind};
use std::fmt;

/// An error of a hardware backend: a [`kind`](BoardError::kind) for the loop and a message for
/// people.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct DaqError {
    kind: ErrorKind,
    message: String,
    /// The vendor library's own error code, if the error came from it.
    code: Option<i32>,
}

impl DaqError {
    /// An error of `kind` with a message.
    pub fn new(kind: ErrorKind, message: impl Into<String>) -> DaqError {
        DaqError {
            kind,
            message: message.into(),
            code: None,
        }
    }

    /// An error reported by a vendor library: `what` failed with `code`, described by the
    /// library as `library_message`.
    pub fn from_library(kind: ErrorKind, what: &str, code: i32, library_message: &str) -> DaqError {
        DaqError {
            kind,
            message: format!("{what} failed: {library_message} (code {code})"),
            code: Some(code),
        }
    }

    /// The vendor library's error code, if the error came from it.
    pub fn code(&self) -> Option<i32> {
        self.code
    }

    /// The message without the kind.
    pub fn message(&self) -> &str {
        &self.message
    }

    /// The same error with `context` put in front of the message.
    pub fn context(mut self, context: &str) -> DaqError {
        self.message = format!("{context}: {}", self.message);
        self
    }
}

impl fmt::Display for DaqError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.message)
    }
}

impl std::error::Error for DaqError {}

impl BoardError for DaqError {
    fn kind(&self) -> ErrorKind {
        self.kind
    }
}

/// A configuration value that is missing, malformed or out of range: the workspace's one
/// [`ConfigError`] (defined in `pendubot-model`); this crate fills only its key and message.
pub use pendubot_model::ConfigError;

impl From<ConfigError> for DaqError {
    fn from(e: ConfigError) -> DaqError {
        DaqError::new(ErrorKind::Config, format!("invalid configuration: {e}"))
    }
}

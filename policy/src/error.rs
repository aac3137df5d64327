//! The crate's error type.

use std::path::PathBuf;

/// Everything that can go wrong in this crate.
#[derive(Debug, thiserror::Error)]
pub enum PolicyError {
    /// A tensor operation failed inside candle (a shape bug, usually ours).
    #[error("tensor operation failed: {0}")]
    Tensor(#[from] candle_core::Error),
    /// A configuration or argument is not usable; the message says which and why.
    #[error("invalid configuration: {0}")]
    Config(String),
    /// An environment reported an error while resetting or stepping.
    #[error("environment {index} failed: {source}")]
    Env {
        /// Index of the environment inside its [`crate::rollout::VecEnv`].
        index: usize,
        /// What the environment said.
        #[source]
        source: EnvError,
    },
    /// A checkpoint could not be read, written or used.
    #[error("checkpoint {path}: {reason}")]
    Checkpoint {
        /// The file or directory concerned.
        path: PathBuf,
        /// What is wrong with it.
        reason: String,
    },
}

/// Shorthand for results of this crate.
pub type Result<T, E = PolicyError> = std::result::Result<T, E>;

/// An error raised by an [`crate::env::Env`] implementation.
///
/// Environments of other crates (the driving world, whose reward comes from a sandboxed
/// script) wrap whatever went wrong in this type.
#[derive(Debug)]
pub struct EnvError(Box<dyn std::error::Error + Send + Sync + 'static>);

impl EnvError {
    /// Wraps any error.
    pub fn new(error: impl Into<Box<dyn std::error::Error + Send + Sync + 'static>>) -> Self {
        EnvError(error.into())
    }

    /// Builds an error from a message.
    pub fn msg(message: impl std::fmt::Display) -> Self {
        EnvError(message.to_string().into())
    }
}

impl std::fmt::Display for EnvError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        self.0.fmt(f)
    }
}

impl std::error::Error for EnvError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        self.0.source()
    }
}

/// Builds a [`PolicyError::Config`] from a format string.
macro_rules! config_err {
    ($($arg:tt)*) => {
        $crate::error::PolicyError::Config(format!($($arg)*))
    };
}
pub(crate) use config_err;

//! What goes wrong with a configuration: a file that does not parse, a value a run
//! cannot start with.

use super::Target;

/// A configuration that does not parse or that a run cannot start with.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    /// A target name [`Target::parse`] does not know.
    #[error("unknown scenario `{0}`; expected one of {names}", names = Target::NAMES.join(", "))]
    UnknownScenario(String),
    /// A value a run cannot start with (the message names the field and the bound).
    #[error("{0}")]
    Invalid(String),
    /// A configuration file that is not TOML of a [`TrainConfig`](super::TrainConfig).
    #[error("{origin}{at}: {message}")]
    Parse {
        /// The file, as the caller named it.
        origin: String,
        /// `:line (`the line`)` where the parser points, else empty.
        at: String,
        /// The parser's message (with "did you mean …?" for a near-miss field name).
        message: String,
    },
    /// A configuration file whose values a run cannot start with.
    #[error("{origin}: {error}")]
    InFile {
        /// The file (and line, where known), as the caller named it.
        origin: String,
        /// What is wrong with it (not a `source`: the message says it once).
        error: Box<ConfigError>,
    },
    /// The configuration does not serialise as TOML.
    #[error(transparent)]
    Write(#[from] toml::ser::Error),
}

pub(super) fn invalid(message: impl Into<String>) -> ConfigError {
    ConfigError::Invalid(message.into())
}

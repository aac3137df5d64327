//! Why a drive or lab node, or its configuration, fails: typed, with the error it
//! came from as its source.

use crate::node::RosError;
use std::path::PathBuf;

/// A ROS configuration file that cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    /// The file could not be read.
    #[error("{}: {source}", path.display())]
    Read {
        /// The file.
        path: PathBuf,
        /// What the read met.
        source: std::io::Error,
    },
    /// The text is not TOML of a [`crate::config::RosConfig`].
    #[error("{origin}: {source}")]
    Parse {
        /// The file, or `the configuration` for a text.
        origin: String,
        /// The parser's error (with the line).
        source: toml::de::Error,
    },
    /// A value a node cannot run with.
    #[error("{origin}: {message}")]
    Invalid {
        /// The file, or `the configuration` for a text.
        origin: String,
        /// The field, its value and what it must be.
        message: String,
    },
}

/// Why a drive or lab node stopped with an error.
#[derive(Debug, thiserror::Error)]
pub enum NodeFailure {
    /// Talking to the master or a peer failed.
    #[error(transparent)]
    Ros(#[from] RosError),
    /// The policy could not act.
    #[error("the policy: {0}")]
    Policy(#[from] ogr_policy::PolicyError),
    /// The simulator refused a reset or a step.
    #[error("the simulator: {0}")]
    Sim(#[from] ogr_sim::SimError),
    /// The simulator was stepped before its episode was reset.
    #[error("the simulator has no episode (it was not reset)")]
    NotReset,
    /// The policy's action does not have the simulator's three heads.
    #[error("the policy has {0} action heads, the simulator 3")]
    ActionHeads(usize),
    /// No drive node subscribed in time.
    #[error("no drive node subscribed to {topic} within 30 s")]
    NoDriveNode {
        /// The episode topic it should subscribe to.
        topic: String,
    },
}

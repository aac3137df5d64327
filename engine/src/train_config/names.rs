//! The named choices of a configuration: the controller, the observation layout and the
//! executor.

use ogr_sim::env::Controller;
use serde::{Deserialize, Serialize};

/// Which low-level controller executes the policy's decisions.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "kebab-case")]
pub enum ControllerName {
    /// The clarabel MPC (the paper's RL-MPC executor).
    Mpc,
    /// Pure pursuit (cheaper; tests only).
    PurePursuit,
}

impl ControllerName {
    /// `mpc` or `pure-pursuit` (as `config.toml` and `--controller` write it).
    pub fn name(self) -> &'static str {
        match self {
            ControllerName::Mpc => "mpc",
            ControllerName::PurePursuit => "pure-pursuit",
        }
    }

    /// The simulator's controller.
    pub fn controller(self) -> Controller {
        match self {
            ControllerName::Mpc => Controller::Mpc,
            ControllerName::PurePursuit => Controller::PurePursuit,
        }
    }
}

impl std::fmt::Display for ControllerName {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// Which vehicles the policy observes ([`ogr_sim::observation::Layout`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum ObservationName {
    /// Leader and follower in the ego's lane and in each lane beside it, plus the nearest
    /// others, with a presence flag and the inverse time to collision.
    Lanes,
    /// The six nearest vehicles, zeros when missing (the first layout).
    Nearest,
}

impl ObservationName {
    /// The simulator's layout.
    pub fn layout(self) -> ogr_sim::observation::Layout {
        match self {
            ObservationName::Lanes => ogr_sim::observation::Layout::Lanes,
            ObservationName::Nearest => ogr_sim::observation::Layout::Nearest,
        }
    }
}

/// Which executor trains the branches.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "kebab-case")]
pub enum ExecutorName {
    /// Worker threads in this process (`threads` of them).
    #[default]
    Local,
    /// One Ray job per branch, through the cluster's Job Submission API.
    Ray,
}

impl ExecutorName {
    pub(super) fn is_local(&self) -> bool {
        *self == ExecutorName::Local
    }
}

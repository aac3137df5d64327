//! The crate's error type.

use thiserror::Error;

/// Everything that can go wrong in the simulator. Bad input gives an error naming the
/// offending value and, where there is a closed set, the allowed ones; nothing panics.
#[derive(Debug, Error)]
pub enum SimError {
    /// A scenario name that is not one of the known scenarios.
    #[error("unknown scenario `{value}`; allowed: overtaking, merging, intersection")]
    UnknownScenario {
        /// The name that was given.
        value: String,
    },
    /// A task string that does not parse.
    #[error("invalid task `{value}`: {reason}")]
    InvalidTask {
        /// The task text that was given.
        value: String,
        /// Why it was rejected, with the allowed values.
        reason: String,
    },
    /// A task whose second level does not belong to the scenario (e.g. a turn for overtaking).
    #[error("task `{task}` does not fit scenario `{scenario}`: {reason}")]
    TaskMismatch {
        /// The scenario.
        scenario: String,
        /// The task.
        task: String,
        /// What would fit.
        reason: String,
    },
    /// An action component outside its range.
    #[error("action component {component} = {value} is out of range 0..{max}")]
    InvalidAction {
        /// Which sub-action (0, 1 or 2).
        component: usize,
        /// The value that was given.
        value: usize,
        /// The number of choices of that sub-action.
        max: usize,
    },
    /// `step` before `reset` or after the episode ended.
    #[error("the episode is not running (call reset first; it ended with {0})")]
    EpisodeNotRunning(String),
    /// An observation buffer of the wrong length.
    #[error("observation buffer has length {got}, expected {expected}")]
    ObservationBuffer {
        /// Length of the buffer given.
        got: usize,
        /// Required length (the layout's, [`crate::env::Env::observation_len`]).
        expected: usize,
    },
    /// A* found no route between two lanes.
    #[error("no route from lane {from} to lane {to}")]
    NoRoute {
        /// Start lane id.
        from: usize,
        /// Goal lane id.
        to: usize,
    },
    /// Scenario construction failed (e.g. traffic could not be placed).
    #[error("scenario build failed: {0}")]
    Build(String),
    /// The MPC could not be set up.
    #[error("MPC setup failed: {0}")]
    Mpc(String),
    /// An invalid configuration value.
    #[error("invalid config `{field}` = {value}: {reason}")]
    Config {
        /// The field name.
        field: &'static str,
        /// The value given.
        value: String,
        /// What is allowed.
        reason: String,
    },
    /// A recorded MPC problem file that does not parse.
    #[error("MPC problem file, line {line}: {reason}")]
    ProblemFile {
        /// 1-based line number.
        line: usize,
        /// What is wrong there.
        reason: String,
    },
    /// Writing a PNG or GIF failed.
    #[error("render output `{path}`: {message}")]
    Render {
        /// The output path.
        path: String,
        /// What went wrong.
        message: String,
    },
    /// A world given from outside (another simulator, recorded poses) failed or sent
    /// something unusable.
    #[error("simulator `{simulator}`: {message}")]
    External {
        /// Which outside source (a simulator's name, "external state").
        simulator: String,
        /// What went wrong.
        message: String,
    },
}

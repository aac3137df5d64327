//! The bridge's messages: one JSON object per line each way (docs/SIMULATORS.md).
//! Requests carry `op`; every reply carries `ok`, and `error` when it is false.

use ogr_sim::world::external::{Anchor, ExternalState, VehicleState};
use serde::{Deserialize, Serialize};

/// The protocol version this side speaks.
pub const PROTOCOL: u32 = 1;

/// One vehicle on the wire: OGR's frame (x along the road, y left, heading
/// counter-clockwise), SI units, body centre.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WireVehicle {
    /// x (m).
    pub x: f64,
    /// y (m).
    pub y: f64,
    /// Heading (rad).
    pub heading: f64,
    /// Speed (m/s).
    pub speed: f64,
    /// Longitudinal acceleration (m/s²).
    #[serde(default)]
    pub accel: f64,
}

impl From<WireVehicle> for VehicleState {
    fn from(v: WireVehicle) -> VehicleState {
        VehicleState {
            x: v.x,
            y: v.y,
            heading: v.heading,
            speed: v.speed,
            accel: v.accel,
        }
    }
}

/// A simulator-defined signal the adapter reports (hello).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct WireSignal {
    /// Its name.
    pub name: String,
    /// Its unit.
    #[serde(default)]
    pub unit: String,
    /// What it means.
    #[serde(default)]
    pub description: String,
}

/// The reply to `hello`: who the adapter is and what it can do.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Hello {
    /// The simulator's name.
    pub simulator: String,
    /// Its version.
    #[serde(default)]
    pub version: String,
    /// The protocol version the adapter speaks.
    pub protocol: u32,
    /// How the ego can be driven: `continuous` (acceleration, steering), `meta`.
    #[serde(default)]
    pub executors: Vec<String>,
    /// The map kinds it builds (`straight`).
    #[serde(default)]
    pub maps: Vec<String>,
    /// What each step reports beyond the states: `collision`, `off_road`, `reward`,
    /// `reward_terms`, `sv_collisions`.
    #[serde(default)]
    pub reports: Vec<String>,
    /// The simulator's own signals.
    #[serde(default)]
    pub signals: Vec<WireSignal>,
}

/// The road the adapter builds (OGR's frame: lane 0 the leftmost at y = 0, lane i at
/// y = −i · lane_width).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct WireMap {
    /// `straight`.
    pub kind: String,
    /// Number of lanes.
    pub lanes: usize,
    /// Lane width (m).
    pub lane_width: f64,
    /// Road length (m).
    pub length_m: f64,
    /// Speed limit (m/s).
    pub speed_limit_mps: f64,
}

/// A `reset` request.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Reset {
    /// Always `reset`.
    pub op: &'static str,
    /// The episode's seed.
    pub seed: u64,
    /// The task's text form (`high/mode2`), for the adapter's logs.
    pub task_name: String,
    /// The task in the simulator's own configuration vocabulary.
    pub task: serde_json::Value,
    /// The road to build.
    pub map: WireMap,
    /// Where the ego starts (body centre).
    pub ego: WireVehicle,
    /// `continuous` or `meta`.
    pub executor: &'static str,
    /// The step length (s): one simulation frame per step.
    pub dt: f64,
    /// OGR's wheelbase (m), for converting steering to the simulator's vehicle model.
    pub wheelbase: f64,
}

/// What `reset` and `step` answer: the states after them.
#[derive(Debug, Clone, PartialEq, Deserialize)]
pub struct StateReply {
    /// The ego.
    pub ego: WireVehicle,
    /// The steering angle the ego applied (rad, left positive), when reported.
    #[serde(default)]
    pub ego_steering: Option<f64>,
    /// Every other vehicle.
    #[serde(default)]
    pub others: Vec<WireVehicle>,
    /// The simulator's collision verdict.
    #[serde(default)]
    pub collision: Option<bool>,
    /// The simulator's off-road verdict.
    #[serde(default)]
    pub off_road: Option<bool>,
    /// Whether the simulator ended the episode.
    #[serde(default)]
    pub terminated: bool,
    /// The simulator's own reward of the step.
    #[serde(default)]
    pub reward: Option<f64>,
    /// The adapter's wall time of the simulator's step (s).
    #[serde(default)]
    pub step_s: Option<f64>,
}

impl StateReply {
    /// The states as the simulator's world takes them.
    pub fn external_state(&self) -> ExternalState {
        ExternalState {
            ego: self.ego.into(),
            ego_anchor: Anchor::Centre,
            others: self.others.iter().map(|v| (*v).into()).collect(),
            collision: self.collision,
            off_road: self.off_road,
            reward: self.reward,
        }
    }
}

/// A `step` request: the executor's command.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(untagged)]
pub enum Command {
    /// Acceleration (m/s²) and steering (rad, left positive).
    Continuous {
        /// Always `step`.
        op: &'static str,
        /// Acceleration.
        accel: f64,
        /// Steering.
        steer: f64,
    },
    /// A discrete meta-action by name (`LANE_LEFT`, `IDLE`, `LANE_RIGHT`, `FASTER`,
    /// `SLOWER`).
    Meta {
        /// Always `step`.
        op: &'static str,
        /// The meta-action.
        meta: &'static str,
    },
}

//! The signal catalogue: named scalar signals for reward programs.
//!
//! Every step fills a fixed [`Signals`] array indexed by the [`Signal`] enum, so the hot
//! path never touches strings. Booleans are 0/1, integers whole numbers. The names are
//! stable: reward registries refer to them. [`catalogue`] documents each one.

mod fill;

pub(crate) use fill::{fill, StepFacts};

/// Gap reported when there is no vehicle ahead/behind (m).
pub const GAP_NONE: f64 = 100.0;
/// Largest reported time to collision (s).
pub const TTC_MAX: f64 = 10.0;
/// Radius for `vehicles_nearby` (m).
pub const NEARBY_RADIUS: f64 = 30.0;

/// Kind of a signal's value.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SignalKind {
    /// A real number.
    Float,
    /// A whole number.
    Int,
    /// 0 or 1.
    Bool,
}

impl SignalKind {
    /// "float", "int" or "bool".
    pub fn name(self) -> &'static str {
        match self {
            SignalKind::Float => "float",
            SignalKind::Int => "int",
            SignalKind::Bool => "bool",
        }
    }
}

/// Description of one signal.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SignalSpec {
    /// snake_case name.
    pub name: &'static str,
    /// Value kind.
    pub kind: SignalKind,
    /// Unit ("" for dimensionless).
    pub unit: &'static str,
    /// What it means.
    pub description: &'static str,
    /// The values it can take, `[min, max]`, where the simulator bounds it by
    /// construction (a cap or a clamp); `None` where the scenario sets the bounds.
    pub range: Option<[f64; 2]>,
    /// What it reports when there is nothing to measure (no vehicle ahead, no junction),
    /// where that is a fixed number: the value a registry default for it must have, so a
    /// frame of defaults describes the empty road the simulator would report.
    pub none: Option<f64>,
}

/// Index of each signal in [`Signals`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[repr(usize)]
pub enum Signal {
    /// Ego speed.
    EgoSpeed,
    /// Speed limit of the lane the ego is on.
    SpeedLimit,
    /// Reference speed decoded from the action (after the waypoint cap).
    TargetSpeed,
    /// Longitudinal acceleration applied this step.
    EgoAccel,
    /// Change of the applied acceleration per second.
    EgoJerk,
    /// Steering angle applied this step.
    Steering,
    /// Change of the steering angle per second.
    SteeringRate,
    /// Yaw rate of the ego.
    YawRate,
    /// Lateral (centripetal) acceleration, speed times yaw rate.
    LateralAccel,
    /// Ego heading minus the heading of its lane at its position (wrapped).
    HeadingError,
    /// Signed offset of the ego's body centre from its lane's centre line (left positive).
    LaneOffset,
    /// Index of the ego's lane across its road, 0 = leftmost.
    LaneIndex,
    /// Number of lanes of the ego's road.
    LaneCount,
    /// 1 when a lane change was commanded this step, the target lane differs from the ego's, or the ego is between lanes (|lane_offset| > 1 m).
    LaneChange,
    /// The lane-change sub-action: -1 left, 0 keep, 1 right.
    LaneChangeCmd,
    /// The waypoint sub-action (0 = nearest of the five ahead).
    WaypointIndex,
    /// The reference-speed sub-action (0 = stop … 4 = speed limit).
    SpeedIndex,
    /// Distance travelled along the route from the start.
    Progress,
    /// Progress made during this step (negative when going backwards).
    ProgressStep,
    /// Route distance left to the goal (0 at or past it).
    DistanceToGoal,
    /// Route distance from the start to the goal.
    RouteLength,
    /// Distance from the ego to the selected target pose.
    WaypointDistance,
    /// Bumper-to-bumper gap to the nearest vehicle ahead in the ego's corridor (100 when none).
    FrontGap,
    /// Speed of the nearest vehicle ahead in the ego's corridor (the ego's speed when none).
    FrontSpeed,
    /// Front vehicle speed minus ego speed (0 when none).
    FrontRelSpeed,
    /// Bumper-to-bumper gap to the nearest vehicle behind in the ego's corridor (100 when none).
    RearGap,
    /// Speed of the nearest vehicle behind in the ego's corridor (the ego's speed when none).
    RearSpeed,
    /// Time to collision with the leader in the ego's lane at the current speeds (10 when none or not closing).
    LeaderTtc,
    /// Bumper gap to the nearest vehicle ahead in the lane the ego is moving into: the target lane during a lane change, else its own lane (100 when none).
    TargetLaneFrontGap,
    /// Bumper gap to the nearest vehicle behind in the lane the ego is moving into (100 when none).
    TargetLaneRearGap,
    /// How fast that vehicle behind closes in: its speed minus the ego's along the lane, positive when closing (0 when none).
    TargetLaneRearClosing,
    /// Smallest time to collision with any vehicle within 50 m under constant velocities (10 when none).
    MinTtc,
    /// Centre-to-centre distance to the nearest surrounding vehicle (100 when none).
    NearestVehicleDistance,
    /// Number of surrounding vehicles within 30 m of the ego.
    VehiclesNearby,
    /// 1 when a lane exists to the left and no vehicle is beside the ego there (±15 m).
    LeftLaneFree,
    /// 1 when a lane exists to the right and no vehicle is beside the ego there (±15 m).
    RightLaneFree,
    /// How far the ego exceeds the speed limit (0 when within it).
    SpeedOverLimit,
    /// Route distance to the intersection's conflict area (0 inside, 100 when none or past it).
    DistanceToJunction,
    /// 1 while the ego is on a ramp or acceleration lane.
    OnRamp,
    /// 1 when the ego's body overlaps a surrounding vehicle.
    Collision,
    /// 1 when the task is completed this step.
    Success,
    /// 1 when the step limit is reached without success or collision.
    Timeout,
    /// 1 when the ego's body centre leaves the drivable surface.
    OffRoad,
    /// 1 while the ego's body centre is inside the intersection area.
    InIntersection,
    /// 1 while some surrounding vehicle is inside the intersection area.
    JunctionOccupied,
    /// 1 when two surrounding vehicles overlap this step (a simulator health signal).
    SvCollision,
    /// 1 when the MPC failed this step and the safe fallback command was used.
    MpcFailed,
    /// QP iterations of this step's MPC solve (active-set additions and drops; interior-point iterations with clarabel).
    MpcIterations,
    /// Step index within the episode (1 after the first step).
    Step,
    /// Simulated time since reset.
    Time,
    /// The external simulator's own reward of this step (0 in OGR's simulator).
    SimReward,
}

/// Number of signals.
pub const SIGNAL_COUNT: usize = 51;

impl Signal {
    /// Every signal in catalogue order.
    pub const ALL: [Signal; SIGNAL_COUNT] = [
        Signal::EgoSpeed,
        Signal::SpeedLimit,
        Signal::TargetSpeed,
        Signal::EgoAccel,
        Signal::EgoJerk,
        Signal::Steering,
        Signal::SteeringRate,
        Signal::YawRate,
        Signal::LateralAccel,
        Signal::HeadingError,
        Signal::LaneOffset,
        Signal::LaneIndex,
        Signal::LaneCount,
        Signal::LaneChange,
        Signal::LaneChangeCmd,
        Signal::WaypointIndex,
        Signal::SpeedIndex,
        Signal::Progress,
        Signal::ProgressStep,
        Signal::DistanceToGoal,
        Signal::RouteLength,
        Signal::WaypointDistance,
        Signal::FrontGap,
        Signal::FrontSpeed,
        Signal::FrontRelSpeed,
        Signal::RearGap,
        Signal::RearSpeed,
        Signal::LeaderTtc,
        Signal::TargetLaneFrontGap,
        Signal::TargetLaneRearGap,
        Signal::TargetLaneRearClosing,
        Signal::MinTtc,
        Signal::NearestVehicleDistance,
        Signal::VehiclesNearby,
        Signal::LeftLaneFree,
        Signal::RightLaneFree,
        Signal::SpeedOverLimit,
        Signal::DistanceToJunction,
        Signal::OnRamp,
        Signal::Collision,
        Signal::Success,
        Signal::Timeout,
        Signal::OffRoad,
        Signal::InIntersection,
        Signal::JunctionOccupied,
        Signal::SvCollision,
        Signal::MpcFailed,
        Signal::MpcIterations,
        Signal::Step,
        Signal::Time,
        Signal::SimReward,
    ];

    /// Its specification.
    pub fn spec(self) -> &'static SignalSpec {
        &CATALOGUE[self as usize]
    }

    /// Its name.
    pub fn name(self) -> &'static str {
        self.spec().name
    }

    /// Looks a signal up by name (not for the hot path).
    pub fn from_name(name: &str) -> Option<Signal> {
        CATALOGUE
            .iter()
            .position(|s| s.name == name)
            .map(|i| Signal::ALL[i])
    }
}

static CATALOGUE: [SignalSpec; SIGNAL_COUNT] = [
    SignalSpec { name: "ego_speed", kind: SignalKind::Float, unit: "m/s", description: "Ego speed.", range: None, none: None },
    SignalSpec { name: "speed_limit", kind: SignalKind::Float, unit: "m/s", description: "Speed limit of the lane the ego is on.", range: None, none: None },
    SignalSpec { name: "target_speed", kind: SignalKind::Float, unit: "m/s", description: "Reference speed decoded from the action (after the waypoint cap).", range: None, none: None },
    SignalSpec { name: "ego_accel", kind: SignalKind::Float, unit: "m/s^2", description: "Longitudinal acceleration applied this step.", range: None, none: None },
    SignalSpec { name: "ego_jerk", kind: SignalKind::Float, unit: "m/s^3", description: "Change of the applied acceleration per second.", range: None, none: None },
    SignalSpec { name: "steering", kind: SignalKind::Float, unit: "rad", description: "Steering angle applied this step.", range: None, none: None },
    SignalSpec { name: "steering_rate", kind: SignalKind::Float, unit: "rad/s", description: "Change of the steering angle per second.", range: None, none: None },
    SignalSpec { name: "yaw_rate", kind: SignalKind::Float, unit: "rad/s", description: "Yaw rate of the ego.", range: None, none: None },
    SignalSpec { name: "lateral_accel", kind: SignalKind::Float, unit: "m/s^2", description: "Lateral (centripetal) acceleration, speed times yaw rate.", range: None, none: None },
    SignalSpec { name: "heading_error", kind: SignalKind::Float, unit: "rad", description: "Ego heading minus the heading of its lane at its position (wrapped).", range: None, none: None },
    SignalSpec { name: "lane_offset", kind: SignalKind::Float, unit: "m", description: "Signed offset of the ego's body centre from its lane's centre line (left positive).", range: None, none: None },
    SignalSpec { name: "lane_index", kind: SignalKind::Int, unit: "", description: "Index of the ego's lane across its road, 0 = leftmost.", range: None, none: None },
    SignalSpec { name: "lane_count", kind: SignalKind::Int, unit: "", description: "Number of lanes of the ego's road.", range: None, none: None },
    SignalSpec { name: "lane_change", kind: SignalKind::Bool, unit: "", description: "1 when a lane change was commanded this step, the target lane differs from the ego's, or the ego is between lanes (|lane_offset| > 1 m).", range: Some([0.0, 1.0]), none: None },
    SignalSpec { name: "lane_change_cmd", kind: SignalKind::Int, unit: "", description: "The lane-change sub-action: -1 left, 0 keep, 1 right.", range: None, none: None },
    SignalSpec { name: "waypoint_index", kind: SignalKind::Int, unit: "", description: "The waypoint sub-action (0 = nearest of the five ahead).", range: None, none: None },
    SignalSpec { name: "speed_index", kind: SignalKind::Int, unit: "", description: "The reference-speed sub-action (0 = stop … 4 = speed limit).", range: None, none: None },
    SignalSpec { name: "progress", kind: SignalKind::Float, unit: "m", description: "Distance travelled along the route from the start.", range: None, none: None },
    SignalSpec { name: "progress_step", kind: SignalKind::Float, unit: "m", description: "Progress made during this step (negative when going backwards).", range: None, none: None },
    SignalSpec { name: "distance_to_goal", kind: SignalKind::Float, unit: "m", description: "Route distance left to the goal (0 at or past it).", range: None, none: None },
    SignalSpec { name: "route_length", kind: SignalKind::Float, unit: "m", description: "Route distance from the start to the goal.", range: None, none: None },
    SignalSpec { name: "waypoint_distance", kind: SignalKind::Float, unit: "m", description: "Distance from the ego to the selected target pose.", range: None, none: None },
    SignalSpec { name: "front_gap", kind: SignalKind::Float, unit: "m", description: "Bumper-to-bumper gap to the nearest vehicle ahead in the ego's corridor (100 when none).", range: Some([0.0, GAP_NONE]), none: Some(GAP_NONE) },
    SignalSpec { name: "front_speed", kind: SignalKind::Float, unit: "m/s", description: "Speed of the nearest vehicle ahead in the ego's corridor (the ego's speed when none).", range: None, none: None },
    SignalSpec { name: "front_rel_speed", kind: SignalKind::Float, unit: "m/s", description: "Front vehicle speed minus ego speed (0 when none).", range: None, none: Some(0.0) },
    SignalSpec { name: "rear_gap", kind: SignalKind::Float, unit: "m", description: "Bumper-to-bumper gap to the nearest vehicle behind in the ego's corridor (100 when none).", range: Some([0.0, GAP_NONE]), none: Some(GAP_NONE) },
    SignalSpec { name: "rear_speed", kind: SignalKind::Float, unit: "m/s", description: "Speed of the nearest vehicle behind in the ego's corridor (the ego's speed when none).", range: None, none: None },
    SignalSpec { name: "leader_ttc", kind: SignalKind::Float, unit: "s", description: "Time to collision with the leader in the ego's lane at the current speeds (10 when none or not closing).", range: Some([0.0, TTC_MAX]), none: Some(TTC_MAX) },
    SignalSpec { name: "target_lane_front_gap", kind: SignalKind::Float, unit: "m", description: "Bumper gap to the nearest vehicle ahead in the lane the ego is moving into: the target lane during a lane change, else its own lane (100 when none).", range: Some([0.0, GAP_NONE]), none: Some(GAP_NONE) },
    SignalSpec { name: "target_lane_rear_gap", kind: SignalKind::Float, unit: "m", description: "Bumper gap to the nearest vehicle behind in the lane the ego is moving into: the target lane during a lane change, else its own lane (100 when none).", range: Some([0.0, GAP_NONE]), none: Some(GAP_NONE) },
    SignalSpec { name: "target_lane_rear_closing", kind: SignalKind::Float, unit: "m/s", description: "Speed of the nearest vehicle behind in the lane the ego is moving into, minus the ego's, along the lane: positive when it closes in (0 when none).", range: None, none: Some(0.0) },
    SignalSpec { name: "min_ttc", kind: SignalKind::Float, unit: "s", description: "Smallest time to collision with any vehicle within 50 m under constant velocities (10 when none).", range: Some([0.0, TTC_MAX]), none: Some(TTC_MAX) },
    SignalSpec { name: "nearest_vehicle_distance", kind: SignalKind::Float, unit: "m", description: "Centre-to-centre distance to the nearest surrounding vehicle (100 when none).", range: Some([0.0, GAP_NONE]), none: Some(GAP_NONE) },
    SignalSpec { name: "vehicles_nearby", kind: SignalKind::Int, unit: "", description: "Number of surrounding vehicles within 30 m of the ego.", range: None, none: None },
    SignalSpec { name: "left_lane_free", kind: SignalKind::Bool, unit: "", description: "1 when a lane exists to the left and no vehicle is beside the ego there (±15 m).", range: Some([0.0, 1.0]), none: None },
    SignalSpec { name: "right_lane_free", kind: SignalKind::Bool, unit: "", description: "1 when a lane exists to the right and no vehicle is beside the ego there (±15 m).", range: Some([0.0, 1.0]), none: None },
    SignalSpec { name: "speed_over_limit", kind: SignalKind::Float, unit: "m/s", description: "How far the ego exceeds the speed limit (0 when within it).", range: None, none: None },
    SignalSpec { name: "distance_to_junction", kind: SignalKind::Float, unit: "m", description: "Route distance to the intersection's conflict area (0 inside, 100 when none or past it).", range: Some([0.0, GAP_NONE]), none: Some(GAP_NONE) },
    SignalSpec { name: "on_ramp", kind: SignalKind::Bool, unit: "", description: "1 while the ego is on a ramp or acceleration lane.", range: Some([0.0, 1.0]), none: None },
    SignalSpec { name: "collision", kind: SignalKind::Bool, unit: "", description: "1 when the ego's body overlaps a surrounding vehicle.", range: Some([0.0, 1.0]), none: None },
    SignalSpec { name: "success", kind: SignalKind::Bool, unit: "", description: "1 when the task is completed this step.", range: Some([0.0, 1.0]), none: None },
    SignalSpec { name: "timeout", kind: SignalKind::Bool, unit: "", description: "1 when the step limit is reached without success or collision.", range: Some([0.0, 1.0]), none: None },
    SignalSpec { name: "off_road", kind: SignalKind::Bool, unit: "", description: "1 when the ego's body centre leaves the drivable surface.", range: Some([0.0, 1.0]), none: None },
    SignalSpec { name: "in_intersection", kind: SignalKind::Bool, unit: "", description: "1 while the ego's body centre is inside the intersection area.", range: Some([0.0, 1.0]), none: None },
    SignalSpec { name: "junction_occupied", kind: SignalKind::Bool, unit: "", description: "1 while some surrounding vehicle is inside the intersection area.", range: Some([0.0, 1.0]), none: None },
    SignalSpec { name: "sv_collision", kind: SignalKind::Bool, unit: "", description: "1 when two surrounding vehicles overlap this step (a simulator health signal).", range: Some([0.0, 1.0]), none: None },
    SignalSpec { name: "mpc_failed", kind: SignalKind::Bool, unit: "", description: "1 when the MPC failed this step and the safe fallback command was used.", range: Some([0.0, 1.0]), none: None },
    SignalSpec { name: "mpc_iterations", kind: SignalKind::Int, unit: "", description: "QP iterations of this step's MPC solve (active-set additions and drops; interior-point iterations with clarabel).", range: None, none: None },
    SignalSpec { name: "step", kind: SignalKind::Int, unit: "", description: "Step index within the episode (1 after the first step).", range: None, none: None },
    SignalSpec { name: "time", kind: SignalKind::Float, unit: "s", description: "Simulated time since reset.", range: None, none: None },
    SignalSpec { name: "sim_reward", kind: SignalKind::Float, unit: "", description: "The external simulator's own reward of this step (highway-env's `_reward`, MetaDrive's `reward_function`); 0 in OGR's simulator, which has none (a world given from outside only).", range: None, none: None },
];

/// The catalogue of all signals, in [`Signal`] order.
pub fn catalogue() -> &'static [SignalSpec] {
    &CATALOGUE
}

/// The catalogue as a Markdown table (name, kind, unit, description), for docs and CLIs.
pub fn catalogue_markdown() -> String {
    let mut out = String::from("| name | kind | unit | description |\n|---|---|---|---|\n");
    for s in catalogue() {
        out.push_str(&format!(
            "| `{}` | {} | {} | {} |\n",
            s.name,
            s.kind.name(),
            s.unit,
            s.description.replace('|', "\\|")
        ));
    }
    out
}

/// One step's signal values.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Signals(pub [f64; SIGNAL_COUNT]);

impl Default for Signals {
    fn default() -> Self {
        Signals([0.0; SIGNAL_COUNT])
    }
}

impl Signals {
    /// Value of `s`.
    #[inline]
    pub fn get(&self, s: Signal) -> f64 {
        self.0[s as usize]
    }

    /// Sets `s`.
    #[inline]
    pub fn set(&mut self, s: Signal, v: f64) {
        self.0[s as usize] = v;
    }

    /// Sets a boolean signal.
    #[inline]
    pub fn set_bool(&mut self, s: Signal, v: bool) {
        self.0[s as usize] = if v { 1.0 } else { 0.0 };
    }

    /// The values in catalogue order.
    pub fn as_slice(&self) -> &[f64] {
        &self.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn catalogue_is_consistent() {
        const { assert!(SIGNAL_COUNT >= 30) };
        for (i, s) in Signal::ALL.iter().enumerate() {
            assert_eq!(*s as usize, i);
            assert_eq!(Signal::from_name(s.name()), Some(*s));
        }
        let mut names: Vec<&str> = catalogue().iter().map(|s| s.name).collect();
        names.sort_unstable();
        names.dedup();
        assert_eq!(names.len(), SIGNAL_COUNT, "names are unique");
        for n in [
            "ego_speed",
            "speed_limit",
            "target_speed",
            "ego_accel",
            "ego_jerk",
            "steering",
            "steering_rate",
            "yaw_rate",
            "heading_error",
            "lane_offset",
            "lane_index",
            "lane_count",
            "lane_change",
            "progress",
            "progress_step",
            "distance_to_goal",
            "route_length",
            "waypoint_distance",
            "front_gap",
            "front_speed",
            "front_rel_speed",
            "rear_gap",
            "rear_speed",
            "leader_ttc",
            "target_lane_front_gap",
            "target_lane_rear_gap",
            "target_lane_rear_closing",
            "min_ttc",
            "nearest_vehicle_distance",
            "vehicles_nearby",
            "left_lane_free",
            "right_lane_free",
            "collision",
            "success",
            "timeout",
            "off_road",
            "in_intersection",
            "mpc_failed",
            "step",
            "time",
        ] {
            assert!(Signal::from_name(n).is_some(), "missing {n}");
        }
    }
}

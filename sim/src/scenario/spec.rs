//! A scenario as data: what a scenario file (`docs/SCENARIOS.md`) says, validated. The
//! builders read nothing else, so the three built-ins (shipped as files) and a user's
//! file take the same path.

use super::{Density, Scenario, SpeedMode, Task, TaskMode};
use crate::error::SimError;
use crate::vehicle::DrivingStyle;

/// A closed range `[lo, hi]` a value is drawn from uniformly (`lo < hi`).
pub type Span = (f64, f64);

/// A validated scenario.
#[derive(Debug, Clone, PartialEq)]
pub struct ScenarioSpec {
    /// The scenario's name (`overtaking`, or a user's own).
    pub name: String,
    /// The task as the agents read it (one or two sentences).
    pub description: String,
    /// The episode's step limit (steps of the environment's `dt`, 0.1 s by default).
    pub max_steps: usize,
    /// The road and the ego's start and goal on it.
    pub road: RoadSpec,
    /// The random traffic.
    pub traffic: TrafficSpec,
    /// Vehicles placed by name, before the random traffic.
    pub vehicles: Vec<NamedVehicle>,
    /// Scripted events of named vehicles.
    pub events: Vec<EventSpec>,
    /// The task set the file lists, easiest first (what a run on the file trains).
    pub tasks: Vec<Task>,
    /// The target tasks (the built-ins: their high-density ones).
    pub target_tasks: Vec<Task>,
}

/// The road layout, one of three families, with the ego's place on it.
#[derive(Debug, Clone, PartialEq)]
pub enum RoadSpec {
    /// A straight multi-lane road (the overtaking family).
    Straight(StraightRoad, StraightEgo),
    /// A main road with an on-ramp and an acceleration lane (the merging family).
    OnRamp(OnRampRoad, OnRampEgo),
    /// An unsignalised four-way intersection (the intersection family).
    Intersection(IntersectionRoad, IntersectionEgo),
}

/// A straight road along +x; lane 0 is the leftmost.
#[derive(Debug, Clone, PartialEq)]
pub struct StraightRoad {
    /// Number of lanes (1..=8).
    pub lanes: usize,
    /// Length (m).
    pub length_m: f64,
    /// Speed limit (m/s).
    pub speed_limit_mps: f64,
}

/// The ego on a straight road.
#[derive(Debug, Clone, PartialEq)]
pub struct StraightEgo {
    /// Its lane (0 = leftmost); `ScenarioOptions::random_ego_lane` draws one instead.
    pub lane: usize,
    /// Start station of its body centre (m).
    pub start_m: f64,
    /// Initial speed as fractions of the speed limit.
    pub speed: Span,
    /// Goal distance along the route (m).
    pub goal_distance_m: f64,
}

/// Two main lanes, an acceleration lane on their right and a ramp joining it.
#[derive(Debug, Clone, PartialEq)]
pub struct OnRampRoad {
    /// Main road length (m).
    pub length_m: f64,
    /// Main road speed limit (m/s).
    pub speed_limit_mps: f64,
    /// Ramp and acceleration lane speed limit (m/s).
    pub ramp_speed_limit_mps: f64,
    /// Station where the ramp starts (m).
    pub ramp_start_m: f64,
    /// How far right of the acceleration lane the ramp starts (m).
    pub ramp_offset_m: f64,
    /// Station where the acceleration lane (the merge zone) starts (m).
    pub merge_start_m: f64,
    /// Station where it ends (m).
    pub merge_end_m: f64,
    /// A parked vehicle at the end of the acceleration lane.
    pub obstacle_at_end: bool,
}

/// The ego on the ramp.
#[derive(Debug, Clone, PartialEq)]
pub struct OnRampEgo {
    /// Earliest start, from the ramp's start (m).
    pub start_after_m: f64,
    /// Latest start, before the ramp's end (m).
    pub start_before_end_m: f64,
    /// Initial speed as fractions of the ramp's limit.
    pub speed: Span,
    /// Goal station on the main road's right lane (m).
    pub goal_station_m: f64,
}

/// Four arms (south, east, north, west), two lanes each way, right-hand traffic.
#[derive(Debug, Clone, PartialEq)]
pub struct IntersectionRoad {
    /// Half the side of the junction square (m); stop lines sit on its edges.
    pub junction_half_m: f64,
    /// Distance from the centre to each arm's far end (m).
    pub arm_end_m: f64,
    /// Speed limit (m/s).
    pub speed_limit_mps: f64,
    /// Connectors closer than this at any point conflict (m).
    pub conflict_clearance_m: f64,
}

/// The ego on the south approach.
#[derive(Debug, Clone, PartialEq)]
pub struct IntersectionEgo {
    /// Start station on the approach lane, from the arm's far end (m).
    pub start_m: Span,
    /// Initial speed as fractions of the speed limit.
    pub speed: Span,
    /// Goal distance along the exit lane (m).
    pub goal_on_exit_m: f64,
}

/// The random surrounding vehicles placed at reset.
#[derive(Debug, Clone, PartialEq)]
pub struct TrafficSpec {
    /// Vehicles per density, in `Density` order (empty, low, medium, high).
    pub counts: [usize; 4],
    /// Placement draws per vehicle before giving up on the rest.
    pub placement_tries: usize,
    /// Least centre-to-centre distance of two vehicles on one lane (m).
    pub min_spacing_m: f64,
    /// Initial speed as fractions of each vehicle's desired speed (never above the limit).
    pub initial_speed: Span,
    /// Driving-style mix.
    pub styles: StyleMix,
    /// How vehicles are placed and how fast they want to go, by road family.
    pub flow: Flow,
}

/// The road-family part of the traffic.
#[derive(Debug, Clone, PartialEq)]
pub enum Flow {
    /// Straight roads and on-ramps.
    Lanes {
        /// Stations where vehicles are placed (m).
        spawn_m: Span,
        /// Straight roads: the least distance from the ego's start (m), on its own lane
        /// and on the others.
        clear_of_ego_m: Option<(f64, f64)>,
        /// Desired speeds per speed mode, fractions of the limit, ahead of the ego and
        /// behind it.
        speed_modes: [ModeSpeeds; 3],
    },
    /// The intersection.
    Junction {
        /// Vehicles stop being placed this far before the stop line (m).
        stop_short_m: f64,
        /// On the ego's approach, vehicles keep this far behind it (m).
        clear_behind_ego_m: f64,
        /// Desired speed as fractions of the limit.
        desired_speed: Span,
        /// Initial speed as fractions of the desired speed (then capped to stop in time).
        approach_speed: Span,
    },
}

/// Desired-speed fractions of one speed mode.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ModeSpeeds {
    /// Vehicles starting ahead of the ego.
    pub ahead: Span,
    /// Vehicles starting behind it.
    pub behind: Span,
}

/// Shares of the three driving styles (they sum to 1).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StyleMix {
    /// Aggressive drivers.
    pub aggressive: f64,
    /// Normal drivers.
    pub normal: f64,
    /// Conservative drivers.
    pub conservative: f64,
}

impl StyleMix {
    /// The paper's mix: a quarter aggressive, half normal, a quarter conservative.
    pub const PAPER: StyleMix = StyleMix {
        aggressive: 0.25,
        normal: 0.5,
        conservative: 0.25,
    };

    /// The style a uniform draw `u` in [0, 1) picks.
    pub fn pick(&self, u: f64) -> DrivingStyle {
        if u < self.aggressive {
            DrivingStyle::Aggressive
        } else if u < self.aggressive + self.normal {
            DrivingStyle::Normal
        } else {
            DrivingStyle::Conservative
        }
    }
}

/// A vehicle placed by name at a given lane, station and speed.
#[derive(Debug, Clone, PartialEq)]
pub struct NamedVehicle {
    /// Its name, which events refer to.
    pub name: String,
    /// Its lane (0 = leftmost main-road lane).
    pub lane: usize,
    /// Station of its body centre (m).
    pub s_m: f64,
    /// Its initial and desired speed (m/s).
    pub speed_mps: f64,
    /// Its driving style.
    pub style: DrivingStyle,
}

/// A scripted event: when `trigger` first holds, vehicle `vehicle` does `action`.
#[derive(Debug, Clone, PartialEq)]
pub struct EventSpec {
    /// Index into [`ScenarioSpec::vehicles`].
    pub vehicle: usize,
    /// When it happens.
    pub trigger: Trigger,
    /// What the vehicle does.
    pub action: EventAction,
}

/// When a scripted event fires (once).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Trigger {
    /// At this episode time (s).
    Time(f64),
    /// When the ego's centre comes within this distance of the vehicle's (m).
    EgoWithin(f64),
}

/// What a scripted vehicle does.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum EventAction {
    /// Brake at `decel_mps2` down to `to_speed_mps`, then keep that speed.
    Brake {
        /// Deceleration (m/s², positive).
        decel_mps2: f64,
        /// Speed to brake down to (m/s).
        to_speed_mps: f64,
    },
    /// Change one lane to the left (`true`) or right.
    ChangeLane {
        /// Towards the left.
        left: bool,
    },
    /// Change one lane towards the ego's lane (nothing when already in it).
    CutIn,
}

impl ScenarioSpec {
    /// The built-in family this scenario belongs to (its task kinds and agents' notes).
    pub fn kind(&self) -> Scenario {
        match self.road {
            RoadSpec::Straight(..) => Scenario::Overtaking,
            RoadSpec::OnRamp(..) => Scenario::Merging,
            RoadSpec::Intersection(..) => Scenario::Intersection,
        }
    }

    /// Vehicles placed at random for `density`.
    pub fn vehicle_count(&self, density: Density) -> usize {
        self.traffic.counts[density.index()]
    }

    /// Checks that `task` is of this scenario's family (density × speed mode, or ×
    /// movement for the intersection). Every such task can be built, listed in
    /// [`ScenarioSpec::tasks`] or not: the file defines traffic for every density.
    pub fn check_task(&self, task: &Task) -> Result<(), SimError> {
        self.kind().check_task(task)
    }

    /// The speed mode of `task` (the middle one for a movement).
    pub(crate) fn speed_mode(task: &Task) -> SpeedMode {
        match task.mode {
            TaskMode::Speed(m) => m,
            TaskMode::Turn(_) => SpeedMode::Mode1,
        }
    }
}

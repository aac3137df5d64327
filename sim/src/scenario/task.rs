//! The two-level task set t_ij: traffic density × (speed mode | intersection task).

use crate::error::SimError;
use std::fmt;
use std::str::FromStr;

/// The three scenarios of the paper.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Scenario {
    /// Multi-lane overtaking on a straight three-lane road.
    Overtaking,
    /// On-ramp merging onto a two-lane main road.
    Merging,
    /// Unsignalized four-way intersection, two lanes per direction.
    Intersection,
}

impl Scenario {
    /// All scenarios in order.
    pub const ALL: [Scenario; 3] = [
        Scenario::Overtaking,
        Scenario::Merging,
        Scenario::Intersection,
    ];

    /// Lower-case name ("overtaking", "merging", "intersection").
    pub fn name(self) -> &'static str {
        match self {
            Scenario::Overtaking => "overtaking",
            Scenario::Merging => "merging",
            Scenario::Intersection => "intersection",
        }
    }

    /// Every task of this scenario (4 densities × 3 second-level values), easiest first.
    pub fn tasks(self) -> Vec<Task> {
        let mut v = Vec::with_capacity(12);
        for d in Density::ALL {
            match self {
                Scenario::Intersection => {
                    for t in Turn::ALL {
                        v.push(Task {
                            density: d,
                            mode: TaskMode::Turn(t),
                        });
                    }
                }
                _ => {
                    for m in SpeedMode::ALL {
                        v.push(Task {
                            density: d,
                            mode: TaskMode::Speed(m),
                        });
                    }
                }
            }
        }
        v
    }

    /// The default task: medium density with the middle second-level value.
    pub fn default_task(self) -> Task {
        match self {
            Scenario::Intersection => Task {
                density: Density::Medium,
                mode: TaskMode::Turn(Turn::Left),
            },
            _ => Task {
                density: Density::Medium,
                mode: TaskMode::Speed(SpeedMode::Mode1),
            },
        }
    }

    /// Checks that `task` belongs to this scenario.
    pub fn check_task(self, task: &Task) -> Result<(), SimError> {
        let ok = matches!(
            (self, task.mode),
            (Scenario::Intersection, TaskMode::Turn(_))
                | (Scenario::Overtaking | Scenario::Merging, TaskMode::Speed(_))
        );
        if ok {
            Ok(())
        } else {
            Err(SimError::TaskMismatch {
                scenario: self.name().into(),
                task: task.to_string(),
                reason: match self {
                    Scenario::Intersection => {
                        "the intersection takes left, straight or right".into()
                    }
                    _ => "overtaking and merging take mode0, mode1 or mode2".into(),
                },
            })
        }
    }
}

impl fmt::Display for Scenario {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for Scenario {
    type Err = SimError;
    fn from_str(s: &str) -> Result<Self, SimError> {
        match s.trim().to_ascii_lowercase().as_str() {
            "overtaking" | "overtake" | "highway" => Ok(Scenario::Overtaking),
            "merging" | "merge" | "on-ramp" | "onramp" => Ok(Scenario::Merging),
            "intersection" | "junction" => Ok(Scenario::Intersection),
            _ => Err(SimError::UnknownScenario {
                value: s.to_string(),
            }),
        }
    }
}

/// First task level: traffic density.
///
/// Vehicle counts (surrounding vehicles placed at reset; fewer only if placement fails):
///
/// | density | overtaking | merging (+1 parked obstacle) | intersection |
/// |---------|-----------:|-----------------------------:|-------------:|
/// | empty   | 0          | 0                            | 0            |
/// | low     | 8          | 6                            | 4            |
/// | medium  | 16         | 12                           | 8            |
/// | high    | 24         | 18                           | 12           |
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Density {
    /// No surrounding vehicles.
    Empty,
    /// Light traffic.
    Low,
    /// Moderate traffic.
    Medium,
    /// Dense traffic.
    High,
}

impl Density {
    /// All densities, easiest first.
    pub const ALL: [Density; 4] = [Density::Empty, Density::Low, Density::Medium, Density::High];

    /// Level index i of t_ij (0..=3).
    pub fn index(self) -> usize {
        self as usize
    }

    /// Name ("empty", "low", "medium", "high").
    pub fn name(self) -> &'static str {
        ["empty", "low", "medium", "high"][self as usize]
    }

    /// Number of surrounding vehicles for `scenario` (see the table above).
    pub fn vehicle_count(self, scenario: Scenario) -> usize {
        let per = match scenario {
            Scenario::Overtaking => 8,
            Scenario::Merging => 6,
            Scenario::Intersection => 4,
        };
        per * self as usize
    }
}

/// Second task level for overtaking and merging: the pattern of surrounding-vehicle speeds.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum SpeedMode {
    /// `mode0`: uniform flow, desired speeds 70–80% of the limit.
    Mode0,
    /// `mode1`: mixed speeds, 45–100% of the limit.
    Mode1,
    /// `mode2`: slow vehicles ahead of the ego (30–55%), fast ones behind (70–100%).
    Mode2,
}

impl SpeedMode {
    /// All modes.
    pub const ALL: [SpeedMode; 3] = [SpeedMode::Mode0, SpeedMode::Mode1, SpeedMode::Mode2];
    /// Name ("mode0", "mode1", "mode2").
    pub fn name(self) -> &'static str {
        ["mode0", "mode1", "mode2"][self as usize]
    }
}

/// Second task level for the intersection: the ego's movement.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Turn {
    /// Turn left (from the inner lane).
    Left,
    /// Go straight.
    Straight,
    /// Turn right (from the outer lane).
    Right,
}

impl Turn {
    /// All turns.
    pub const ALL: [Turn; 3] = [Turn::Left, Turn::Straight, Turn::Right];
    /// Name ("left", "straight", "right").
    pub fn name(self) -> &'static str {
        ["left", "straight", "right"][self as usize]
    }
}

/// Second level of a task.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum TaskMode {
    /// A speed mode (overtaking, merging).
    Speed(SpeedMode),
    /// An intersection movement.
    Turn(Turn),
}

impl TaskMode {
    /// Level index j of t_ij (0..=2).
    pub fn index(self) -> usize {
        match self {
            TaskMode::Speed(m) => m as usize,
            TaskMode::Turn(t) => t as usize,
        }
    }
}

/// A task t_ij, a plain value passed to `reset`. Text form `DENSITY/SECOND`, e.g.
/// `high/mode2` or `medium/left`; DENSITY ∈ {empty, low, medium, high}, SECOND ∈
/// {mode0, mode1, mode2} for overtaking and merging, {left, straight, right} for the
/// intersection. Parsing is case-insensitive.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct Task {
    /// Traffic density (level i).
    pub density: Density,
    /// Speed mode or movement (level j).
    pub mode: TaskMode,
}

impl fmt::Display for Task {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let second = match self.mode {
            TaskMode::Speed(m) => m.name(),
            TaskMode::Turn(t) => t.name(),
        };
        write!(f, "{}/{}", self.density.name(), second)
    }
}

impl FromStr for Task {
    type Err = SimError;
    fn from_str(s: &str) -> Result<Self, SimError> {
        let bad = |reason: &str| SimError::InvalidTask {
            value: s.to_string(),
            reason: reason.to_string(),
        };
        let lower = s.trim().to_ascii_lowercase();
        let (d, m) = lower
            .split_once('/')
            .ok_or_else(|| bad("expected DENSITY/SECOND, e.g. high/mode2 or medium/left"))?;
        let density = match d.trim() {
            "empty" => Density::Empty,
            "low" => Density::Low,
            "medium" => Density::Medium,
            "high" => Density::High,
            other => {
                return Err(bad(&format!(
                    "density `{other}` is not one of empty, low, medium, high"
                )))
            }
        };
        let mode = match m.trim() {
            "mode0" => TaskMode::Speed(SpeedMode::Mode0),
            "mode1" => TaskMode::Speed(SpeedMode::Mode1),
            "mode2" => TaskMode::Speed(SpeedMode::Mode2),
            "left" => TaskMode::Turn(Turn::Left),
            "straight" => TaskMode::Turn(Turn::Straight),
            "right" => TaskMode::Turn(Turn::Right),
            other => {
                return Err(bad(&format!(
                "second level `{other}` is not one of mode0, mode1, mode2, left, straight, right"
            )))
            }
        };
        Ok(Task { density, mode })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parse_and_display_round_trip() {
        for sc in Scenario::ALL {
            for t in sc.tasks() {
                let back: Task = t.to_string().parse().expect("parse");
                assert_eq!(back, t);
                sc.check_task(&t).expect("belongs");
            }
            assert_eq!(sc.to_string().parse::<Scenario>().expect("scenario"), sc);
        }
        assert_eq!(
            "High/Mode2".parse::<Task>().expect("t").to_string(),
            "high/mode2"
        );
    }

    #[test]
    fn errors_name_the_value_and_the_allowed_ones() {
        let e = "crowded/left".parse::<Task>().unwrap_err().to_string();
        assert!(
            e.contains("crowded") && e.contains("empty, low, medium, high"),
            "{e}"
        );
        let e = "low/uturn".parse::<Task>().unwrap_err().to_string();
        assert!(e.contains("uturn") && e.contains("straight"), "{e}");
        let e = "roundabout".parse::<Scenario>().unwrap_err().to_string();
        assert!(
            e.contains("roundabout") && e.contains("overtaking, merging, intersection"),
            "{e}"
        );
        let t: Task = "low/left".parse().expect("t");
        assert!(Scenario::Overtaking.check_task(&t).is_err());
    }
}

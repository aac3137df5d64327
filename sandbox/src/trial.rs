//! The real observations a script is judged on when it is checked, and what it costs
//! on them.
//!
//! A script is judged on a [`Trial`]: frames the host recorded from real episodes
//! (the engine takes them from the audit's reference episodes), each with the
//! [`FrameSite`] it came from. [`crate::check_on`] evaluates the script on every one:
//! a failure there is a refusal that names the frame; a failure only on the
//! registry's defaults (variables without a default read as 0, values no road has)
//! is a warning. On the same frames it measures the script's mean cost per
//! evaluation, deterministically — Rhai operations as the interpreter counts them,
//! WebAssembly fuel — and refuses a script over the budget
//! ([`Limits::max_mean_operations`], [`Limits::wasm_max_mean_fuel`]).

use crate::error::EvalError;
use crate::frame::Frame;
use crate::limits::Limits;
use std::fmt;

/// Where a trial frame was recorded.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct FrameSite {
    /// The task of the episode.
    pub task: String,
    /// The episode, e.g. the reference driver that drove it.
    pub episode: String,
    /// The simulation step (1 for the first step after the reset).
    pub step: usize,
}

impl fmt::Display for FrameSite {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "task `{}`, episode `{}`, step {}",
            self.task, self.episode, self.step
        )
    }
}

/// One recorded frame and where it came from.
#[derive(Debug, Clone, PartialEq)]
pub struct TrialFrame {
    /// Where it was recorded.
    pub site: FrameSite,
    /// Its values, in the registry's order.
    pub frame: Frame,
}

/// Real frames a script is judged on (empty: none recorded; the script is then judged
/// on the registry's defaults alone).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Trial {
    /// The frames, in the order they are evaluated.
    pub frames: Vec<TrialFrame>,
}

/// The unit a script's cost is counted in.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CostUnit {
    /// Operations of the Rhai interpreter (the reference form; each expression node
    /// counts one), whatever form the script runs in.
    RhaiOperations,
    /// WebAssembly fuel (about one unit per instruction); a module whose code is
    /// statically bounded within the budget counts its bound.
    WasmFuel,
}

impl CostUnit {
    /// The budget `limits` set for the mean cost in this unit.
    pub fn budget(self, limits: &Limits) -> u64 {
        match self {
            Self::RhaiOperations => limits.max_mean_operations,
            Self::WasmFuel => limits.wasm_max_mean_fuel,
        }
    }

    /// The name of the limit that sets the budget.
    pub fn limit_name(self) -> &'static str {
        match self {
            Self::RhaiOperations => "max_mean_operations",
            Self::WasmFuel => "wasm_max_mean_fuel",
        }
    }

    /// The default budget.
    pub fn default_budget(self) -> u64 {
        self.budget(&Limits::default())
    }
}

impl fmt::Display for CostUnit {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Self::RhaiOperations => "Rhai operations",
            Self::WasmFuel => "units of WebAssembly fuel",
        })
    }
}

/// A script's mean cost per evaluation on the frames it was judged on.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Cost {
    /// Mean cost per evaluation.
    pub mean: f64,
    /// The highest cost of one evaluation.
    pub max: u64,
    /// The frames it was measured on.
    pub frames: usize,
    /// The unit.
    pub unit: CostUnit,
    /// The budget the mean was held to.
    pub budget: u64,
}

impl fmt::Display for Cost {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "{:.0} {} per evaluation on average (at most {}) over {} frame(s); the budget is {}",
            self.mean, self.unit, self.max, self.frames, self.budget
        )
    }
}

/// Why a script did not pass its trial.
#[derive(Debug, Clone, PartialEq)]
pub(crate) enum TrialFailure {
    /// An evaluation failed on the frame at `site`.
    Fails {
        /// Where.
        site: Option<FrameSite>,
        /// How.
        error: EvalError,
    },
    /// The measured mean cost is over the budget.
    TooCostly {
        /// The cost over the frames measured so far (`frames` of them).
        measured: Cost,
        /// The frames of the whole trial.
        of: usize,
    },
}

impl TrialFailure {
    /// The refusal's text (without the script's name).
    pub(crate) fn message(&self) -> String {
        match self {
            Self::Fails { site, error } => {
                let component = error
                    .component
                    .as_deref()
                    .map(|c| format!(" (component `{}`)", crate::source_text::escaped(c)))
                    .unwrap_or_default();
                let place = match site {
                    Some(s) => format!("on the recorded frame at {s}"),
                    None => "evaluated once on the registry's defaults".into(),
                };
                format!(
                    "{place}, the script fails{component}: {} error: {}",
                    error.kind, error.message
                )
            }
            Self::TooCostly { measured, of } => {
                let over = if measured.frames < *of {
                    format!(
                        " (measured on the first {} of {of} frames, whose cost alone already exceeds the budget for all {of})",
                        measured.frames
                    )
                } else {
                    format!(" over {of} recorded frame(s)")
                };
                format!(
                    "the script costs {:.0} {unit} per evaluation on average{over}; the budget is {} {unit}, which bounds the time every training step and every audit spends in the reward (to change it, set `{}` in the `[limits]` table of the run configuration, or of a file given to `ogr reward check|audit --limits FILE`; default {})",
                    measured.mean,
                    measured.budget,
                    measured.unit.limit_name(),
                    measured.unit.default_budget(),
                    unit = measured.unit,
                )
            }
        }
    }
}

/// Evaluates every frame of `frames` with `eval` (which returns one evaluation's
/// cost) and holds the mean cost to `budget`. Stops at the first failure, or as soon
/// as the cost so far exceeds `budget` times the number of frames (the mean can then
/// only be over it), so a costly script costs at most about that much to judge.
pub(crate) fn run_trial<'a>(
    frames: impl ExactSizeIterator<Item = (Option<&'a FrameSite>, &'a Frame)>,
    unit: CostUnit,
    budget: u64,
    mut eval: impl FnMut(&Frame) -> Result<u64, EvalError>,
) -> Result<Cost, TrialFailure> {
    let n = frames.len();
    let allowed = (budget as u128) * (n as u128);
    let (mut sum, mut max, mut done) = (0u128, 0u64, 0usize);
    for (site, frame) in frames {
        let cost = eval(frame).map_err(|error| TrialFailure::Fails {
            site: site.cloned(),
            error,
        })?;
        sum += cost as u128;
        max = max.max(cost);
        done += 1;
        if sum > allowed {
            let measured = Cost {
                mean: sum as f64 / done as f64,
                max,
                frames: done,
                unit,
                budget,
            };
            return Err(TrialFailure::TooCostly { measured, of: n });
        }
    }
    Ok(Cost {
        mean: if done == 0 {
            0.0
        } else {
            sum as f64 / done as f64
        },
        max,
        frames: done,
        unit,
        budget,
    })
}

//! The outcome-ordering check: a reward judged on recorded episodes before it trains.
//!
//! A reward that pays more for crashing than for arriving, or for waiting than for
//! driving on, teaches exactly that, and PPO finds the hole faster than a person reading
//! the script does. So a reward is first evaluated on a fixed [`Library`] of reference
//! episodes of the target's scenario, one per task and driver:
//!
//! * the simulator's lane-keeping rule (mostly successes);
//! * random actions — what an untrained policy, whose logits start near zero, does;
//! * a reckless driver: the farthest waypoint at the limit, no braking, a lane change
//!   every two seconds (collisions in traffic);
//! * a dawdler: the rule, but waiting whenever it is ahead of 60 % of the route in the
//!   time limit (timeouts that made progress);
//! * a driver that stands still (timeouts without progress).
//!
//! Each episode's return (the reward summed over every simulation step, as training
//! sums it) is grouped by [`OutcomeClass`], and the class means must be ordered
//! **success > timeout > stopped > collision** ([`ORDER`]). A reward that breaks the order
//! goes back to the reward generator with the table as a repair round, and becomes a
//! fault that fails its branch if the repairs do not fix it; `ogr reward audit` prints
//! the same table for a person and exits with status 4.
//!
//! The library is deterministic (fixed seeds, every decision taken each step) and
//! recorded once per process for each scenario, movement and controller ([`Library::cached`]).

use crate::driving_env::accumulate;
use crate::train_config::Target;
use ogr_agents::agents::{Rejection, RewardJudge};
use ogr_sandbox::{
    EvalError, Frame, FrameBuilder, FrameSite, Registry, RewardProgram, Trial, TrialFrame,
};
use ogr_sim::env::{lane_keeping_driver, Controller};
use ogr_sim::{Action, Env as SimEnv, EnvConfig, Outcome, Signal, Signals, SimError, Task};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::collections::HashMap;
use std::fmt::Write as _;
use std::sync::{Arc, Mutex, OnceLock};

/// A timeout that covered less than this share of the route counts as [`OutcomeClass::Stopped`].
pub const STOPPED_BELOW: f64 = 0.25;

/// Steps of each reference episode a reward is checked on ([`Library::trial`]).
pub const TRIAL_STEPS_PER_EPISODE: usize = 20;

/// The dawdler waits whenever it is ahead of this share of the route per share of time.
const DAWDLE_SHARE: f64 = 0.6;

/// What an episode's end says about the driving, for the ordering check.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum OutcomeClass {
    /// The task was completed.
    Success,
    /// Time ran out after at least [`STOPPED_BELOW`] of the route.
    Timeout,
    /// Time ran out with less of the route behind.
    Stopped,
    /// A collision, or leaving the road.
    Collision,
}

/// The order the class means must have, best first.
pub const ORDER: [OutcomeClass; 4] = [
    OutcomeClass::Success,
    OutcomeClass::Timeout,
    OutcomeClass::Stopped,
    OutcomeClass::Collision,
];

impl OutcomeClass {
    /// The class of an episode that ended with `outcome` after `progress` of the route
    /// (0 at the start, 1 at the goal).
    pub fn of(outcome: Outcome, progress: f64) -> OutcomeClass {
        match outcome {
            Outcome::Success => OutcomeClass::Success,
            Outcome::Collision | Outcome::OffRoad => OutcomeClass::Collision,
            Outcome::Timeout if progress < STOPPED_BELOW => OutcomeClass::Stopped,
            Outcome::Timeout => OutcomeClass::Timeout,
        }
    }

    /// Its name ("success", "timeout", "stopped", "collision").
    pub fn name(self) -> &'static str {
        match self {
            OutcomeClass::Success => "success",
            OutcomeClass::Timeout => "timeout",
            OutcomeClass::Stopped => "stopped",
            OutcomeClass::Collision => "collision",
        }
    }
}

/// A reference driver of the library.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ReferenceDriver {
    /// The simulator's lane-keeping rule.
    Rule,
    /// Uniformly random actions (an untrained policy).
    Random,
    /// Full speed, no braking, a lane change every two seconds.
    Reckless,
    /// The rule, waiting whenever ahead of 60 % of the route in the time limit.
    Dawdler,
    /// Standing still.
    Stopper,
}

impl ReferenceDriver {
    /// Every driver, in the library's order.
    pub const ALL: [ReferenceDriver; 5] = [
        ReferenceDriver::Rule,
        ReferenceDriver::Random,
        ReferenceDriver::Reckless,
        ReferenceDriver::Dawdler,
        ReferenceDriver::Stopper,
    ];

    /// Its name.
    pub fn name(self) -> &'static str {
        match self {
            ReferenceDriver::Rule => "lane-keeping rule",
            ReferenceDriver::Random => "random actions",
            ReferenceDriver::Reckless => "reckless",
            ReferenceDriver::Dawdler => "dawdler",
            ReferenceDriver::Stopper => "stopper",
        }
    }

    /// The action at `step` given the last signals; `ahead` says whether the ego is ahead
    /// of the dawdler's schedule.
    fn act(self, sig: &Signals, step: usize, ahead: bool, rng: &mut ChaCha8Rng) -> Action {
        match self {
            ReferenceDriver::Rule => lane_keeping_driver(sig),
            ReferenceDriver::Random => Action {
                waypoint: rng.random_range(0..5),
                speed: rng.random_range(0..5),
                lane_change: rng.random_range(0..3),
            },
            ReferenceDriver::Reckless => Action {
                waypoint: 4,
                speed: 4,
                lane_change: if step.is_multiple_of(20) {
                    [0, 2][rng.random_range(0..2)]
                } else {
                    1
                },
            },
            ReferenceDriver::Dawdler => {
                let mut a = lane_keeping_driver(sig);
                if ahead {
                    a.speed = 0;
                }
                a
            }
            ReferenceDriver::Stopper => Action {
                waypoint: 0,
                speed: 0,
                lane_change: 1,
            },
        }
    }
}

/// One recorded reference episode: the signals of every simulation step.
#[derive(Debug, Clone)]
pub struct ReferenceEpisode {
    /// Who drove it.
    pub driver: ReferenceDriver,
    /// Its task.
    pub task: Task,
    /// How it ended.
    pub outcome: Outcome,
    /// Share of the route covered (0 to 1).
    pub progress: f64,
    /// Its class.
    pub class: OutcomeClass,
    /// The signals of each step after the reset, in order.
    pub steps: Vec<Signals>,
}

/// Libraries recorded in this process, by target name and controller.
type LibraryCache = HashMap<(String, &'static str), Arc<Library>>;

/// The reference episodes of one target and controller.
#[derive(Debug, Clone)]
pub struct Library {
    /// The target's name.
    pub target: String,
    /// Every episode: each task of the target with each driver.
    pub episodes: Vec<ReferenceEpisode>,
}

fn controller_key(c: Controller) -> &'static str {
    match c {
        Controller::Mpc => "mpc",
        Controller::PurePursuit => "pure-pursuit",
    }
}

impl Library {
    /// Drives every task of `target` once with each [`ReferenceDriver`] (seeds fixed by
    /// the task and driver), every decision taken each step.
    pub fn record(target: &Target, controller: Controller) -> Result<Library, SimError> {
        let cfg = EnvConfig {
            controller,
            ..EnvConfig::default()
        };
        let mut sim = SimEnv::new(target.scenario, cfg)?;
        let mut obs = vec![0.0f32; sim.observation_len()];
        let mut episodes = Vec::new();
        for (t, task) in target.tasks().into_iter().enumerate() {
            for (d, driver) in ReferenceDriver::ALL.into_iter().enumerate() {
                let seed = 0xA0D1_7000 + (t * 16 + d) as u64;
                let mut rng = ChaCha8Rng::seed_from_u64(seed);
                let mut sig = sim.reset(seed, task, &mut obs)?;
                let route = sig.get(Signal::RouteLength).max(1e-9);
                let limit = sim.world().map_or(400, |w| w.max_steps) as f64;
                let mut steps = Vec::new();
                let outcome = loop {
                    let time_share = steps.len() as f64 / limit;
                    let ahead = sig.get(Signal::Progress) / route > DAWDLE_SHARE * time_share;
                    let action = driver.act(&sig, steps.len(), ahead, &mut rng);
                    let st = sim.step(action, &mut obs)?;
                    sig = st.signals;
                    steps.push(st.signals);
                    if let Some(o) = st.outcome {
                        break o;
                    }
                };
                let progress = (sig.get(Signal::Progress) / route).clamp(0.0, 1.0);
                episodes.push(ReferenceEpisode {
                    driver,
                    task,
                    outcome,
                    progress,
                    class: OutcomeClass::of(outcome, progress),
                    steps,
                });
            }
        }
        Ok(Library {
            target: target.name(),
            episodes,
        })
    }

    /// The library of `target` under `controller`, recorded on first use in this process.
    pub fn cached(target: &Target, controller: Controller) -> Result<Arc<Library>, SimError> {
        static CACHE: OnceLock<Mutex<LibraryCache>> = OnceLock::new();
        let key = (target.name(), controller_key(controller));
        let cache = CACHE.get_or_init(Default::default);
        if let Some(l) = cache.lock().ok().and_then(|c| c.get(&key).cloned()) {
            return Ok(l);
        }
        let library = Arc::new(Library::record(target, controller)?);
        if let Ok(mut c) = cache.lock() {
            c.insert(key, library.clone());
        }
        Ok(library)
    }

    /// The frames a reward is checked on (see `ogr_sandbox::trial`): from each episode,
    /// [`TRIAL_STEPS_PER_EPISODE`] steps evenly spread over it, its last step (where
    /// the outcome is set) included, each named by task, driver and step.
    pub fn trial(&self, registry: &Registry) -> Result<Trial, EvalError> {
        let mut builder = FrameBuilder::new(registry)?;
        let mut frames = Vec::new();
        for e in &self.episodes {
            let n = e.steps.len();
            let k = TRIAL_STEPS_PER_EPISODE.min(n);
            // Step indices n·(j+1)/k − 1 for j < k: ascending, distinct, the last n − 1.
            for j in 0..k {
                let i = n * (j + 1) / k - 1;
                let mut frame = Frame::defaults(registry);
                builder.fill(&e.steps[i].0, &mut frame)?;
                frames.push(TrialFrame {
                    site: FrameSite {
                        task: e.task.to_string(),
                        episode: e.driver.name().to_string(),
                        step: i + 1,
                    },
                    frame,
                });
            }
        }
        Ok(Trial { frames })
    }

    /// How many episodes fall in `class`.
    pub fn count(&self, class: OutcomeClass) -> usize {
        self.episodes.iter().filter(|e| e.class == class).count()
    }
}

/// One class's returns under the audited reward.
#[derive(Debug, Clone, PartialEq)]
pub struct ClassReturns {
    /// The class.
    pub class: OutcomeClass,
    /// Its episodes.
    pub episodes: usize,
    /// Mean episode return.
    pub mean: f64,
    /// Lowest episode return.
    pub min: f64,
    /// Highest episode return.
    pub max: f64,
    /// Mean per-component sums, in the program's component order.
    pub components: Vec<f64>,
}

/// A pair of classes in the wrong order.
#[derive(Debug, Clone, PartialEq)]
pub struct Violation {
    /// The class that should return more.
    pub better: OutcomeClass,
    /// The class that returns as much or more.
    pub worse: OutcomeClass,
    /// Their mean returns.
    pub better_mean: f64,
    /// The mean of `worse`.
    pub worse_mean: f64,
}

impl std::fmt::Display for Violation {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "{} episodes return {:.2} on average, not less than {} episodes ({:.2})",
            self.worse.name(),
            self.worse_mean,
            self.better.name(),
            self.better_mean
        )
    }
}

/// What the audit found.
#[derive(Debug, Clone, PartialEq)]
pub struct Audit {
    /// The target the library drove.
    pub target: String,
    /// The reward's components.
    pub components: Vec<String>,
    /// Returns per class, in [`ORDER`] (classes without episodes left out).
    pub classes: Vec<ClassReturns>,
    /// Every pair of classes out of order.
    pub violations: Vec<Violation>,
}

impl Audit {
    /// Whether every class that has episodes is in order.
    pub fn ordered(&self) -> bool {
        self.violations.is_empty()
    }

    /// The class's returns, if it has episodes.
    pub fn class(&self, c: OutcomeClass) -> Option<&ClassReturns> {
        self.classes.iter().find(|r| r.class == c)
    }

    /// A markdown table of the returns by outcome, the components' mean sums, and the
    /// verdict.
    pub fn markdown(&self) -> String {
        let mut out = format!(
            "mean return by outcome over the reference episodes of {} (the order must be {}):\n\n| outcome | episodes | mean | min | max |",
            self.target,
            ORDER.map(|c| c.name()).join(" > ")
        );
        for c in &self.components {
            let _ = write!(out, " {} |", escape(c));
        }
        out.push_str("\n|---|---:|---:|---:|---:|");
        out.push_str(&"---:|".repeat(self.components.len()));
        out.push('\n');
        for r in &self.classes {
            let _ = write!(
                out,
                "| {} | {} | {:.2} | {:.2} | {:.2} |",
                r.class.name(),
                r.episodes,
                r.mean,
                r.min,
                r.max
            );
            for v in &r.components {
                let _ = write!(out, " {v:.2} |");
            }
            out.push('\n');
        }
        out.push('\n');
        if self.ordered() {
            out.push_str("order: right\n");
        } else {
            for v in &self.violations {
                let _ = writeln!(out, "order: WRONG: {v}");
            }
        }
        out
    }
}

/// A component name as it may be shown in a table (control characters escaped, `|`
/// quoted).
fn escape(name: &str) -> String {
    name.chars()
        .flat_map(|c| {
            if c.is_control() || matches!(c, '\u{202a}'..='\u{202e}' | '\u{2066}'..='\u{2069}') {
                c.escape_unicode().collect::<Vec<_>>()
            } else if c == '|' {
                vec!['\\', '|']
            } else {
                vec![c]
            }
        })
        .collect()
}

/// Evaluates `program` on every episode of `library` and checks the order of the class
/// means. A failing evaluation is returned as it is (the reward cannot train either).
pub fn audit(
    program: &mut RewardProgram,
    registry: &Registry,
    library: &Library,
) -> Result<Audit, EvalError> {
    let mut builder = FrameBuilder::new(registry)?;
    let mut frame = Frame::defaults(registry);
    let n = program.components().len();
    let mut by_class: HashMap<OutcomeClass, (Vec<f64>, Vec<f64>)> = HashMap::new();
    for e in &library.episodes {
        let (mut ret, mut sums) = (0.0, vec![0.0; n]);
        for sig in &e.steps {
            builder.fill(&sig.0, &mut frame)?;
            ret += program.evaluate(&frame)?;
            accumulate(&mut sums, program.values());
        }
        let entry = by_class
            .entry(e.class)
            .or_insert_with(|| (Vec::new(), Vec::new()));
        entry.0.push(ret);
        accumulate(&mut entry.1, &sums);
    }
    // Components a call-evaluated reward named late are 0 where they had not appeared.
    let n = program.components().len();
    let classes: Vec<ClassReturns> = ORDER
        .iter()
        .filter_map(|c| {
            let (rets, sums) = by_class.get(c)?;
            let k = rets.len() as f64;
            Some(ClassReturns {
                class: *c,
                episodes: rets.len(),
                mean: rets.iter().sum::<f64>() / k,
                min: rets.iter().copied().fold(f64::INFINITY, f64::min),
                max: rets.iter().copied().fold(f64::NEG_INFINITY, f64::max),
                components: (0..n)
                    .map(|i| sums.get(i).copied().unwrap_or(0.0) / k)
                    .collect(),
            })
        })
        .collect();
    let mut violations = Vec::new();
    for (i, better) in classes.iter().enumerate() {
        for worse in &classes[i + 1..] {
            if worse.mean >= better.mean {
                violations.push(Violation {
                    better: better.class,
                    worse: worse.class,
                    better_mean: better.mean,
                    worse_mean: worse.mean,
                });
            }
        }
    }
    Ok(Audit {
        target: library.target.clone(),
        components: program.components().to_vec(),
        classes,
        violations,
    })
}

/// The audit as the judge of generated rewards: a reward whose outcomes are out of order
/// goes back to the generator with the table ([`Audit::markdown`]) and the violations.
/// Its [`Library::trial`] is what the generator checks a new script on.
pub struct AuditJudge<'a> {
    /// The registry the rewards compile against.
    pub registry: &'a Registry,
    /// The reference episodes of the run's target and controller.
    pub library: Arc<Library>,
    /// The library's frames a script is checked on.
    pub trial: Trial,
}

impl<'a> AuditJudge<'a> {
    /// The judge over `library`, with its trial frames for `registry`.
    pub fn new(registry: &'a Registry, library: Arc<Library>) -> Result<Self, EvalError> {
        let trial = library.trial(registry)?;
        Ok(Self {
            registry,
            library,
            trial,
        })
    }
}

/// The judge of a run without the audit (`reward_audit = false`): every reward that
/// compiles and runs is accepted, but it is still checked on the reference episodes'
/// frames ([`Library::trial`]) — real observations, not the registry's defaults, so a
/// reward that divides by a variable whose default no road has is not refused.
pub struct FramesJudge {
    /// The library's frames a script is checked on.
    pub trial: Trial,
}

impl FramesJudge {
    /// The judge with `library`'s trial frames for `registry`.
    pub fn new(registry: &Registry, library: &Library) -> Result<Self, EvalError> {
        Ok(Self {
            trial: library.trial(registry)?,
        })
    }
}

impl RewardJudge for FramesJudge {
    fn trial(&self) -> Option<&Trial> {
        Some(&self.trial)
    }

    fn judge(&self, _: &mut RewardProgram) -> Result<(), Rejection> {
        Ok(())
    }
}

impl RewardJudge for AuditJudge<'_> {
    fn trial(&self) -> Option<&Trial> {
        Some(&self.trial)
    }

    fn judge(&self, program: &mut RewardProgram) -> Result<(), Rejection> {
        match audit(program, self.registry, &self.library) {
            Ok(a) if a.ordered() => Ok(()),
            Ok(a) => Err(Rejection {
                problem: a.markdown(),
                data: serde_json::json!({
                    "violations": a
                        .violations
                        .iter()
                        .map(|v| serde_json::json!({
                            "better": v.better.name(),
                            "worse": v.worse.name(),
                            "better_mean": v.better_mean,
                            "worse_mean": v.worse_mean,
                        }))
                        .collect::<Vec<_>>(),
                }),
            }),
            Err(e) => Err(Rejection {
                problem: format!("the reward fails on a recorded reference episode: {e}"),
                data: serde_json::json!({ "violations": [] }),
            }),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::baselines::EXPERT_REWARD;
    use ogr_sandbox::{Limits, ScriptSource};

    fn registry() -> Registry {
        Registry::load(
            &std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../observation_registry.toml"),
            &crate::glue::sim_catalogue(),
        )
        .unwrap()
    }

    fn audit_of(script: &str, library: &Library) -> Audit {
        let registry = registry();
        let src = ScriptSource::rhai("audited.rhai", script);
        let mut p = RewardProgram::compile(&src, &registry, &Limits::default()).unwrap();
        audit(&mut p, &registry, library).unwrap()
    }

    fn overtaking() -> Arc<Library> {
        Library::cached(
            &Target::parse("overtaking").unwrap(),
            Controller::PurePursuit,
        )
        .unwrap()
    }

    #[test]
    fn the_library_covers_every_outcome() {
        let lib = overtaking();
        assert_eq!(lib.episodes.len(), 12 * ReferenceDriver::ALL.len());
        for c in ORDER {
            assert!(lib.count(c) >= 3, "{}: {}", c.name(), lib.count(c));
        }
        // Deterministic: a second recording is the same episodes.
        let again = Library::record(
            &Target::parse("overtaking").unwrap(),
            Controller::PurePursuit,
        )
        .unwrap();
        for (a, b) in lib.episodes.iter().zip(&again.episodes) {
            assert_eq!((a.outcome, a.steps.len()), (b.outcome, b.steps.len()));
            assert_eq!(a.steps.last(), b.steps.last());
        }
    }

    #[test]
    fn the_expert_reward_orders_the_outcomes() {
        let a = audit_of(EXPERT_REWARD, &overtaking());
        assert!(a.ordered(), "{}", a.markdown());
        // Crashing costs at least what a successful episode earns.
        let (success, collision) = (
            a.class(OutcomeClass::Success).unwrap(),
            a.class(OutcomeClass::Collision).unwrap(),
        );
        assert!(collision.max < 0.0, "{}", a.markdown());
        assert!(
            success.mean - collision.mean >= success.mean,
            "{}",
            a.markdown()
        );
    }

    #[test]
    fn a_reward_where_crashing_pays_is_flagged() {
        // The first expert reward: a collision's -10 against ~150 of progress.
        let crash_pays = r#"
            fn reward(obs) {
                #{
                    progress: clamp(obs.progress_step / 2.0, -1.0, 1.0),
                    speed: 0.3 * min(obs.speed_ratio, 1.0),
                    collision: if obs.collision { -10.0 } else { 0.0 },
                    terminal: if obs.success { 10.0 } else if obs.timeout { -5.0 } else { 0.0 },
                }
            }"#;
        let a = audit_of(crash_pays, &overtaking());
        assert!(!a.ordered());
        assert!(
            a.violations
                .iter()
                .any(|v| v.worse == OutcomeClass::Collision && v.better == OutcomeClass::Stopped),
            "{}",
            a.markdown()
        );
        let text = a.markdown();
        assert!(
            text.contains("order: WRONG") && text.contains("collision episodes return"),
            "{text}"
        );
    }

    #[test]
    fn a_reward_where_waiting_pays_is_flagged() {
        // A bonus for every step alive: the longest episodes, timeouts, earn the most.
        let wait_pays = r#"
            fn reward(obs) {
                #{
                    alive: 0.1,
                    terminal: if obs.success { 5.0 } else if obs.collision { -50.0 } else { 0.0 },
                }
            }"#;
        let a = audit_of(wait_pays, &overtaking());
        assert!(
            a.violations
                .iter()
                .any(|v| v.better == OutcomeClass::Success
                    && matches!(v.worse, OutcomeClass::Timeout | OutcomeClass::Stopped)),
            "{}",
            a.markdown()
        );
    }

    #[test]
    fn component_names_are_escaped_in_the_table() {
        assert_eq!(escape("a\u{1b}[31mb"), "a\\u{1b}[31mb");
        assert_eq!(escape("x\u{202e}y|z\n"), "x\\u{202e}y\\|z\\u{a}");
    }
}

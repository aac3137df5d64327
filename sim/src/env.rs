//! The environment contract: `reset(seed, task)` / `step(action)` returning the
//! observation (written into a caller buffer), the signals and the outcome, if any.
//! Deterministic: the same seed, task and actions give bit-identical trajectories.

use crate::action::{build_reference, Action, Target, SPEED_FRACTIONS, WAYPOINT_TIME};
use crate::error::SimError;
use crate::geometry::{heading_vec, to_local, Vec2};
use crate::mpc::{Mpc, MpcConfig};
use crate::observation::{self, Layout};
use crate::road::LaneKind;
use crate::scenario::{self, Scenario, ScenarioOptions, ScenarioSpec, Task, LANE_WIDTH};
use crate::signals::{self, Signal, Signals, StepFacts};
use crate::world::{Outcome, World};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use std::sync::Arc;

/// Which low-level controller turns the decoded action into inputs.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Controller {
    /// The clarabel MPC (the paper's executor).
    Mpc,
    /// A pure-pursuit steering law with proportional speed control (cheap, for tests).
    PurePursuit,
}

/// Environment settings.
#[derive(Debug, Clone, PartialEq)]
pub struct EnvConfig {
    /// MPC settings (its `dt` is also the world's step length).
    pub mpc: MpcConfig,
    /// Low-level controller.
    pub controller: Controller,
    /// Scenario builder options.
    pub options: ScenarioOptions,
    /// Overrides the scenario's step limit.
    pub max_steps: Option<usize>,
    /// False parks the ego off the map (traffic-only runs).
    pub ego_present: bool,
    /// Which vehicles the observation shows ([`Layout`]).
    pub observation: Layout,
    /// Refuse a commanded lane change whose gap in the target lane is too short
    /// ([`gap_accepted`]). Not the paper's executor, which changes lanes as told: off by
    /// default.
    pub lane_change_gap_check: bool,
    /// A scenario file's scenario to build instead of the built-in one [`Env::new`]
    /// names (its family must be that one).
    pub scenario: Option<Arc<ScenarioSpec>>,
}

impl Default for EnvConfig {
    fn default() -> Self {
        EnvConfig {
            mpc: MpcConfig::default(),
            controller: Controller::Mpc,
            options: ScenarioOptions::default(),
            max_steps: None,
            ego_present: true,
            observation: Layout::default(),
            lane_change_gap_check: false,
            scenario: None,
        }
    }
}

/// What one step returns besides the observation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Step {
    /// This step's signals.
    pub signals: Signals,
    /// Set when the episode ended this step.
    pub outcome: Option<Outcome>,
}

/// Per-episode counters.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct EpisodeStats {
    /// Steps taken.
    pub steps: usize,
    /// MPC solves.
    pub mpc_solves: u64,
    /// MPC failures (fallback command used).
    pub mpc_failures: u64,
    /// SV–SV overlaps summed over steps.
    pub sv_collisions: usize,
    /// How it ended, once it has.
    pub outcome: Option<Outcome>,
}

/// One environment instance; reuse it across episodes (`reset` is cheap).
#[derive(Debug)]
pub struct Env {
    scenario: Scenario,
    spec: Arc<ScenarioSpec>,
    cfg: EnvConfig,
    mpc: Mpc,
    world: Option<World>,
    task: Option<Task>,
    target: Target,
    waypoints: [(Vec2, f64, f64); 5],
    action: Action,
    signals: Signals,
    stats: EpisodeStats,
    reference: Vec<[f64; 4]>,
    prev_input: [f64; 2],
    prev_progress: f64,
    target_lane: i32,
    changing_lane: bool,
}

impl Env {
    /// A new environment for built-in `scenario` (its shipped file), or for the
    /// scenario file `cfg.scenario` of that family.
    pub fn new(scenario: Scenario, cfg: EnvConfig) -> Result<Env, SimError> {
        let spec = match &cfg.scenario {
            Some(spec) if spec.kind() == scenario => spec.clone(),
            Some(spec) => {
                return Err(SimError::Build(format!(
                    "scenario file `{}` is of the {} family, not {scenario}",
                    spec.name,
                    spec.kind()
                )))
            }
            None => Arc::new(scenario::builtin::spec(scenario)?.clone()),
        };
        Self::with_spec(spec, cfg)
    }

    /// A new environment for the scenario `spec` (a scenario file's).
    pub fn with_spec(spec: Arc<ScenarioSpec>, cfg: EnvConfig) -> Result<Env, SimError> {
        let mpc = Mpc::new(cfg.mpc.clone())?;
        let n = cfg.mpc.horizon;
        Ok(Env {
            scenario: spec.kind(),
            spec,
            mpc,
            world: None,
            task: None,
            target: Target::default(),
            waypoints: [(Vec2::zeros(), 0.0, 0.0); 5],
            action: Action::CRUISE,
            signals: Signals::default(),
            stats: EpisodeStats::default(),
            reference: vec![[0.0; 4]; n],
            prev_input: [0.0; 2],
            prev_progress: 0.0,
            target_lane: 0,
            changing_lane: false,
            cfg,
        })
    }

    /// The scenario's family (the built-in it resembles: its task kinds).
    pub fn scenario(&self) -> Scenario {
        self.scenario
    }

    /// The scenario this environment builds.
    pub fn spec(&self) -> &ScenarioSpec {
        &self.spec
    }

    /// The task of the current episode.
    pub fn task(&self) -> Option<Task> {
        self.task
    }

    /// The world of the current episode (None before the first reset).
    pub fn world(&self) -> Option<&World> {
        self.world.as_ref()
    }

    /// The decoded target of the last action.
    pub fn target(&self) -> &Target {
        &self.target
    }

    /// The five candidate waypoints of A1 at the last decode: (position, heading, arc).
    pub fn waypoints(&self) -> &[(Vec2, f64, f64); 5] {
        &self.waypoints
    }

    /// The last action.
    pub fn last_action(&self) -> Action {
        self.action
    }

    /// The signals of the last reset/step.
    pub fn signals(&self) -> &Signals {
        &self.signals
    }

    /// This episode's counters.
    pub fn stats(&self) -> EpisodeStats {
        self.stats
    }

    /// The MPC's counters (solve count, failures, timings) for this episode.
    pub fn mpc_stats(&self) -> crate::mpc::MpcStats {
        self.mpc.stats()
    }

    /// The MPC reference of the last step (stages 1..=N).
    pub fn reference(&self) -> &[[f64; 4]] {
        &self.reference
    }

    /// Length of the observation this environment writes (its layout's).
    pub fn observation_len(&self) -> usize {
        self.cfg.observation.obs_len()
    }

    /// The observation layout.
    pub fn observation_layout(&self) -> Layout {
        self.cfg.observation
    }

    fn check_buffer(&self, obs: &[f32]) -> Result<(), SimError> {
        let expected = self.observation_len();
        if obs.len() == expected {
            Ok(())
        } else {
            Err(SimError::ObservationBuffer {
                got: obs.len(),
                expected,
            })
        }
    }

    /// Starts an episode: builds the scenario for `task` from `seed`, writes the first
    /// observation into `obs` (length [`Env::observation_len`]) and returns the initial
    /// signals.
    pub fn reset(&mut self, seed: u64, task: Task, obs: &mut [f32]) -> Result<Signals, SimError> {
        self.reset_with(seed, task, obs, |_| Ok(()))
    }

    /// [`Env::reset`] with the world built from the scenario handed to `place` before
    /// the first observation: an outside simulator overwrites it with its own states
    /// ([`World::set_external`]); the in-process reset places nothing.
    pub fn reset_with(
        &mut self,
        seed: u64,
        task: Task,
        obs: &mut [f32],
        place: impl FnOnce(&mut World) -> Result<(), SimError>,
    ) -> Result<Signals, SimError> {
        self.check_buffer(obs)?;
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut layout = scenario::build_spec(&self.spec, &task, &self.cfg.options, &mut rng)?;
        if let Some(m) = self.cfg.max_steps {
            layout.max_steps = m;
        }
        let mut world = World::new(layout, self.cfg.ego_present, self.cfg.mpc.dt);
        place(&mut world)?;
        self.mpc.reset();
        self.mpc.reset_stats();
        self.stats = EpisodeStats::default();
        self.task = Some(task);
        self.action = Action {
            waypoint: 4,
            speed: 2,
            lane_change: 1,
        };
        self.prev_input = [0.0; 2];
        self.prev_progress = world.progress;
        self.target_lane = 0;
        self.world = Some(world);
        self.decode(self.action);
        self.fill_signals(None, false, 0);
        if let Some(w) = &self.world {
            observation::write(w, &self.target, self.cfg.observation, obs);
        }
        Ok(self.signals)
    }

    /// Writes the current observation into `out` (length [`Env::observation_len`]).
    pub fn observe(&self, out: &mut [f32]) -> Result<(), SimError> {
        self.check_buffer(out)?;
        match &self.world {
            Some(w) => {
                observation::write(w, &self.target, self.cfg.observation, out);
                Ok(())
            }
            None => Err(SimError::EpisodeNotRunning("no reset yet".into())),
        }
    }

    fn decode(&mut self, action: Action) {
        let Some(w) = &self.world else { return };
        // Target lane, in lanes left of the route: sticky, at most one lane from the ego's.
        let m = (w.route_lat_rear / LANE_WIDTH).round() as i32;
        // The lane at offset m from the route (where the ego's rear axle is).
        let (pr, hr) = w.route.path.point_extrapolated(w.route_s_rear);
        let probe = pr + heading_vec(hr + std::f64::consts::FRAC_PI_2) * (m as f64 * LANE_WIDTH);
        let lane = w.net.locate(probe, &[]).map(|(l, _)| &w.net.lanes[l]);
        let ok = |l: Option<usize>| l.is_some_and(|id| w.net.lanes[id].kind != LaneKind::Connector);
        let mut k = (self.target_lane - action.lane_change_dir()).clamp(m - 1, m + 1);
        if k > m && !lane.is_some_and(|l| ok(l.left)) || k < m && !lane.is_some_and(|l| ok(l.right))
        {
            k = m;
        }
        // The optional gap check refuses a lane change into a gap that is too short.
        if self.cfg.lane_change_gap_check && k != self.target_lane && k != m {
            let centre_lane = (w.route_lat_centre / LANE_WIDTH).round() as i32;
            if !gap_accepted(w, (k - centre_lane).clamp(-1, 1)) {
                k = m;
            }
        }
        self.target_lane = k;
        self.changing_lane = k != m;
        let lateral = k as f64 * LANE_WIDTH;
        w.route.waypoints_ahead(w.route_s_rear, &mut self.waypoints);
        let (p, h, s_w) = self.waypoints[action.waypoint.min(4)];
        let n = heading_vec(h + std::f64::consts::FRAC_PI_2);
        let limit = lane.map(|l| l.speed_limit).unwrap_or(10.0);
        let v_a2 = SPEED_FRACTIONS[action.speed.min(4)] * limit;
        let v_cap = ((s_w - w.route_s_rear) / WAYPOINT_TIME).max(0.0);
        self.target = Target {
            pos: p + n * lateral,
            psi: h,
            speed: v_a2.min(v_cap),
            route_s: s_w,
            lateral,
        };
        self.action = action;
    }

    /// Advances one step with `action`; writes the next observation into `obs`.
    pub fn step(&mut self, action: Action, obs: &mut [f32]) -> Result<Step, SimError> {
        self.step_with(action, obs, |w, [a, d]| {
            w.step(a, d);
            Ok(())
        })
    }

    /// [`Env::step`] with the world advanced by `advance`, given the controller's command
    /// (acceleration, steering): the in-process step is [`World::step`]; an outside
    /// simulator applies [`World::limit_input`] of it and reports where everything is
    /// ([`World::advance_external`]). Decoding, the MPC, the signals, the outcome and the
    /// observation are the same code either way.
    pub fn step_with(
        &mut self,
        action: Action,
        obs: &mut [f32],
        advance: impl FnOnce(&mut World, [f64; 2]) -> Result<(), SimError>,
    ) -> Result<Step, SimError> {
        self.check_buffer(obs)?;
        let action = Action::from_indices(action.indices())?;
        match (&self.world, self.stats.outcome) {
            (None, _) => return Err(SimError::EpisodeNotRunning("no reset yet".into())),
            (Some(_), Some(o)) => return Err(SimError::EpisodeNotRunning(o.to_string())),
            _ => {}
        }
        self.decode(action);
        let Some(w) = self.world.as_mut() else {
            return Err(SimError::EpisodeNotRunning("no reset yet".into()));
        };
        let dt = w.dt;
        build_reference(
            &w.route,
            w.route_s_rear,
            w.route_lat_rear,
            w.ego.v,
            &self.target,
            dt,
            &mut self.reference,
        );
        let (cmd, mpc_ok, iters) = match self.cfg.controller {
            Controller::Mpc => {
                let c = self.mpc.solve(&w.ego, w.ego_input, &self.reference);
                ([c.accel, c.steer], c.ok, c.iterations)
            }
            Controller::PurePursuit => (pure_pursuit(w, &self.reference), true, 0),
        };
        self.prev_input = w.ego_input;
        let prev_progress = w.progress;
        advance(w, cmd)?;
        let outcome = w.outcome();
        self.stats.steps = w.steps;
        self.stats.sv_collisions = w.sv_collision_total;
        let ms = self.mpc.stats();
        self.stats.mpc_solves = ms.solves;
        self.stats.mpc_failures = ms.failures;
        self.stats.outcome = outcome;
        self.prev_progress = prev_progress;
        self.fill_signals(outcome, !mpc_ok, iters);
        if let Some(w) = &self.world {
            observation::write(w, &self.target, self.cfg.observation, obs);
        }
        Ok(Step {
            signals: self.signals,
            outcome,
        })
    }

    fn fill_signals(&mut self, outcome: Option<Outcome>, mpc_failed: bool, iters: u32) {
        let Some(w) = &self.world else { return };
        // The target lane relative to the lane of the body centre (the observation's).
        let centre_lane = (w.route_lat_centre / LANE_WIDTH).round() as i32;
        let facts = StepFacts {
            target: &self.target,
            action: self.action,
            prev_input: self.prev_input,
            prev_progress: self.prev_progress,
            changing_lane: self.changing_lane,
            lane_change_side: (self.target_lane - centre_lane).clamp(-1, 1),
            outcome,
            mpc_failed,
            mpc_iterations: iters,
        };
        signals::fill(&mut self.signals, w, &facts);
    }
}

/// Bumper gap (m) a lane change needs in the target lane at equal speeds, ahead and
/// behind.
pub const GAP_MIN: f64 = 3.0;
/// Seconds of closing speed a lane change needs on top of [`GAP_MIN`].
pub const GAP_TIME: f64 = 1.5;

/// Whether the lane `side` lanes left of the ego's (−1 right, 1 left) has room for it:
/// the gap to the vehicle ahead there and to the one behind each at least
/// [`GAP_MIN`] plus [`GAP_TIME`] seconds of the speed at which it closes.
pub fn gap_accepted(w: &World, side: i32) -> bool {
    let lane = match side {
        0 => return true,
        s if s > 0 => 1,
        _ => 2,
    };
    let around = observation::lane_neighbours(w);
    [0, 1].into_iter().all(|k| {
        around[observation::lane_slot_index(lane, k)]
            .is_none_or(|n| n.gap >= GAP_MIN + GAP_TIME * n.closing.max(0.0))
    })
}

/// Pure pursuit on the reference: steer toward the first reference point at least
/// max(5 m, 0.8 s · v) away; speed via a proportional law on the reference speed.
fn pure_pursuit(w: &World, reference: &[[f64; 4]]) -> [f64; 2] {
    let rear = Vec2::new(w.ego.x, w.ego.y);
    let ld = (0.8 * w.ego.v).max(5.0);
    let pt = reference
        .iter()
        .find(|r| (Vec2::new(r[0], r[1]) - rear).norm() >= ld)
        .or(reference.last())
        .map(|r| Vec2::new(r[0], r[1]))
        .unwrap_or(rear + heading_vec(w.ego.psi) * ld);
    let l = to_local(pt - rear, w.ego.psi);
    let dist = l.norm().max(1e-3);
    let alpha = l.y.atan2(l.x);
    let steer = (2.0 * w.limits.wheelbase * alpha.sin() / dist).atan();
    let v_ref = reference
        .get(4)
        .or(reference.last())
        .map(|r| r[3])
        .unwrap_or(0.0);
    let accel = 1.5 * (v_ref - w.ego.v);
    [accel, steer]
}

/// A simple built-in driver: keep the lane at the speed limit, slow down behind a
/// slower or close vehicle ahead, and wait before an occupied intersection. Used by the
/// demo clips and smoke tests.
pub fn lane_keeping_driver(signals: &Signals) -> Action {
    let v = signals.get(Signal::EgoSpeed);
    let limit = signals.get(Signal::SpeedLimit).max(1.0);
    let gap = signals.get(Signal::FrontGap);
    let fv = signals.get(Signal::FrontSpeed);
    let mut speed = 4;
    if gap < 1.5 * v + 8.0 {
        speed = ((fv / limit) * 4.0).floor().clamp(0.0, 4.0) as usize;
        if gap < 6.0 {
            speed = 0;
        }
    }
    let dj = signals.get(Signal::DistanceToJunction);
    if dj > 0.5 && dj < 25.0 && signals.get(Signal::JunctionOccupied) > 0.5 {
        return Action {
            waypoint: 0,
            speed: 0,
            lane_change: 1,
        };
    }
    Action {
        waypoint: 4,
        speed,
        lane_change: 1,
    }
}

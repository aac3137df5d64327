//! The simulator bridge: the loop (agents, sandbox, registry, PPO) runs unchanged on a
//! simulator that lives in another process. The ego is still OGR's: the policy's
//! decision is decoded and tracked by OGR's MPC (`ogr_sim::Env::step_with`), and the
//! command goes to the outside simulator through its adapter; the states it answers
//! overwrite OGR's world (`ogr_sim::world::external`), so the observation, the signals
//! and the outcome are computed by the same code as in-process. The protocol (JSON
//! lines), the catalogues and the task mapping: docs/SIMULATORS.md.
//!
//! [`Simulation`] is the seam: the engine's environments and trials hold one, and it
//! is OGR's own simulator unless the run's [`SimulatorName`] names another.

pub mod adapter;
pub mod catalogue;
pub mod highway_env;
pub mod metadrive;
pub mod protocol;
pub mod python;

use adapter::{error, Adapter};
use ogr_sim::action::SPEED_FRACTIONS;
use ogr_sim::scenario::spec::RoadSpec;
use ogr_sim::scenario::LANE_WIDTH;
use ogr_sim::world::World;
use ogr_sim::{Action, Env as SimEnv, EnvConfig, Scenario, Signals, SimError, Step, Task};
use protocol::{Command, Hello, Reset, StateReply, WireMap, WireVehicle, PROTOCOL};
use serde::{Deserialize, Serialize};
use std::sync::Mutex;
use std::time::{Duration, Instant};

/// Adapters no environment holds, kept for the next one (starting one imports the
/// simulator: seconds). Each reset reseeds the simulator, so a reused adapter answers
/// as a fresh one would.
static IDLE: Mutex<Vec<Bridge>> = Mutex::new(Vec::new());

/// Most idle adapters kept.
const IDLE_MAX: usize = 16;

/// Which simulator a run drives.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "kebab-case")]
pub enum SimulatorName {
    /// OGR's own, in-process.
    #[default]
    Ogr,
    /// highway-env, the ego driven by OGR's MPC through its ContinuousAction.
    HighwayEnv,
    /// highway-env, the ego driven by its DiscreteMetaAction (its own controllers).
    HighwayEnvMeta,
    /// MetaDrive (Bullet physics), the ego driven by OGR's MPC through its steering and
    /// throttle.
    #[value(name = "metadrive")]
    #[serde(rename = "metadrive")]
    MetaDrive,
}

impl SimulatorName {
    /// Every simulator.
    pub const ALL: [SimulatorName; 4] = [
        SimulatorName::Ogr,
        SimulatorName::HighwayEnv,
        SimulatorName::HighwayEnvMeta,
        SimulatorName::MetaDrive,
    ];

    /// The name the command line and `config.toml` use.
    pub fn name(self) -> &'static str {
        match self {
            SimulatorName::Ogr => "ogr",
            SimulatorName::HighwayEnv => "highway-env",
            SimulatorName::HighwayEnvMeta => "highway-env-meta",
            SimulatorName::MetaDrive => "metadrive",
        }
    }

    /// The executor on its side: OGR's MPC command, or highway-env's meta-actions.
    pub fn executor(self) -> Executor {
        match self {
            SimulatorName::HighwayEnvMeta => Executor::Meta,
            _ => Executor::Continuous,
        }
    }

    /// The task in its vocabulary (the reset request's `task`).
    fn task_config(self, task: &Task) -> serde_json::Value {
        match self {
            SimulatorName::MetaDrive => metadrive::task_config(task),
            _ => highway_env::task_config(task),
        }
    }

    /// Whether it is OGR's own.
    pub fn is_own(self) -> bool {
        self == SimulatorName::Ogr
    }
}

impl std::fmt::Display for SimulatorName {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// How long an adapter may take to answer one request (its first reset imports the
/// simulator).
pub const REPLY_TIMEOUT: Duration = Duration::from_secs(120);

/// The executor on the simulator's side.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Executor {
    /// OGR's MPC command as (acceleration, steering).
    Continuous,
    /// A discrete meta-action; the simulator's own controllers track it.
    Meta,
}

impl Executor {
    fn name(self) -> &'static str {
        match self {
            Executor::Continuous => "continuous",
            Executor::Meta => "meta",
        }
    }
}

/// Wall time spent per step, summed (for the bridge's cost beside the simulator's).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct BridgeTimes {
    /// Steps taken.
    pub steps: u64,
    /// Request to parsed reply, as OGR sees it.
    pub round_trip: Duration,
    /// The simulator's own step, as the adapter timed it.
    pub simulator: Duration,
}

/// A connection to an outside simulator for one environment.
#[derive(Debug)]
pub struct Bridge {
    simulator: SimulatorName,
    /// Started by [`Bridge::start`], so handed back to the idle pool when dropped.
    pooled: bool,
    broken: bool,
    adapter: Adapter,
    hello: Hello,
    executor: Executor,
    map: WireMap,
    last_meta_lane: Option<usize>,
    times: BridgeTimes,
    terminated: bool,
}

impl Bridge {
    /// Starts `simulator`'s adapter for `spec`'s road and greets it.
    pub fn start(
        simulator: SimulatorName,
        spec: &ogr_sim::ScenarioSpec,
    ) -> Result<Bridge, SimError> {
        let name = simulator.name();
        let idle = IDLE.lock().ok().and_then(|mut pool| {
            let i = pool.iter().position(|b| b.simulator == simulator)?;
            Some(pool.swap_remove(i))
        });
        if let Some(mut b) = idle {
            b.map = map_of(name, spec, &b.hello)?;
            return Ok(b);
        }
        let python = match simulator {
            SimulatorName::Ogr => return Err(error(name, "OGR's simulator needs no bridge")),
            SimulatorName::HighwayEnv | SimulatorName::HighwayEnvMeta => highway_env::ADAPTER,
            SimulatorName::MetaDrive => metadrive::ADAPTER,
        };
        let program = python.python().map_err(|m| error(name, m))?;
        let adapter = Adapter::spawn(name, &program, &python.args(), REPLY_TIMEOUT)?;
        let mut b = Self::connect(adapter, simulator, spec)?;
        b.pooled = true;
        Ok(b)
    }

    /// Hands the adapter back for the next environment (unless a request failed).
    fn release(self) {
        if self.broken || !self.pooled {
            return;
        }
        if let Ok(mut pool) = IDLE.lock() {
            if pool.len() < IDLE_MAX {
                pool.push(self);
            }
        }
    }

    /// Greets a started adapter of `simulator` and checks it can drive `spec`'s road
    /// with the simulator's executor.
    pub fn connect(
        mut adapter: Adapter,
        simulator: SimulatorName,
        spec: &ogr_sim::ScenarioSpec,
    ) -> Result<Bridge, SimError> {
        let name = adapter.simulator().to_string();
        let executor = simulator.executor();
        let hello: Hello =
            adapter.request(&serde_json::json!({"op": "hello", "protocol": PROTOCOL}))?;
        if hello.protocol != PROTOCOL {
            return Err(error(
                &name,
                format!(
                    "its adapter speaks protocol {}, OGR speaks {PROTOCOL}",
                    hello.protocol
                ),
            ));
        }
        if !hello.executors.iter().any(|e| e == executor.name()) {
            return Err(error(
                &name,
                format!(
                    "its adapter offers executors {:?}, not `{}`",
                    hello.executors,
                    executor.name()
                ),
            ));
        }
        let map = map_of(&name, spec, &hello)?;
        Ok(Bridge {
            simulator,
            pooled: false,
            broken: false,
            adapter,
            hello,
            executor,
            map,
            last_meta_lane: None,
            times: BridgeTimes::default(),
            terminated: false,
        })
    }

    /// What the adapter said of itself.
    pub fn hello(&self) -> &Hello {
        &self.hello
    }

    /// Step times summed since the last call.
    pub fn take_times(&mut self) -> BridgeTimes {
        std::mem::take(&mut self.times)
    }

    /// Whether the simulator itself ended the last episode (its own termination).
    pub fn terminated(&self) -> bool {
        self.terminated
    }

    /// Starts the simulator's episode where OGR's scenario put the ego in `world`, and
    /// overwrites `world` with the states it answers.
    pub fn reset(&mut self, seed: u64, task: Task, world: &mut World) -> Result<(), SimError> {
        let ego = world.ego_pose();
        let request = Reset {
            op: "reset",
            seed,
            task_name: task.to_string(),
            task: self.simulator.task_config(&task),
            map: self.map.clone(),
            ego: WireVehicle {
                x: ego.pos.x,
                y: ego.pos.y,
                heading: ego.psi,
                speed: world.ego.v,
                accel: 0.0,
            },
            executor: self.executor.name(),
            dt: world.dt,
            wheelbase: world.limits.wheelbase,
        };
        let reply: StateReply = self.request(&request)?;
        self.last_meta_lane = None;
        self.terminated = false;
        world.set_external(&reply.external_state())
    }

    /// One step: the executor's command for `action` (the MPC's `cmd`, or the
    /// meta-action `action` maps to) goes to the simulator; `world` takes the states
    /// after it.
    pub fn advance(
        &mut self,
        world: &mut World,
        action: Action,
        cmd: [f64; 2],
    ) -> Result<(), SimError> {
        let t0 = Instant::now();
        let (request, limited) = match self.executor {
            Executor::Continuous => {
                let [a, d] = world.limit_input(cmd[0], cmd[1]);
                (
                    Command::Continuous {
                        op: "step",
                        accel: a,
                        steer: d,
                    },
                    [a, d],
                )
            }
            Executor::Meta => (
                Command::Meta {
                    op: "step",
                    meta: self.meta_action(world, action),
                },
                world.ego_input,
            ),
        };
        let reply: StateReply = self.request(&request)?;
        self.times.round_trip += t0.elapsed();
        self.times.simulator += Duration::from_secs_f64(reply.step_s.unwrap_or(0.0).max(0.0));
        self.times.steps += 1;
        self.terminated = reply.terminated;
        let input = match self.executor {
            Executor::Continuous => [reply.ego.accel, limited[1]],
            Executor::Meta => [reply.ego.accel, reply.ego_steering.unwrap_or(limited[1])],
        };
        world.advance_external(input, &reply.external_state())
    }

    /// A request; a failure marks the adapter broken (it is not reused).
    fn request<T: serde::de::DeserializeOwned>(
        &mut self,
        request: &impl Serialize,
    ) -> Result<T, SimError> {
        let reply = self.adapter.request(request);
        self.broken |= reply.is_err();
        reply
    }

    /// highway-env's meta-action for OGR's action: a lane change once per command (its
    /// lane changes are relative to the lane it targets, so a held command is not
    /// repeated), else FASTER / SLOWER / IDLE toward the A2 reference speed (its target
    /// speeds are OGR's five A2 fractions of the limit).
    fn meta_action(&mut self, world: &World, action: Action) -> &'static str {
        let lane = action.lane_change;
        if lane != 1 && self.last_meta_lane != Some(lane) {
            self.last_meta_lane = Some(lane);
            return if lane == 0 { "LANE_LEFT" } else { "LANE_RIGHT" };
        }
        if lane == 1 {
            self.last_meta_lane = None;
        }
        let limit = self.map.speed_limit_mps.max(1e-6);
        let n = SPEED_FRACTIONS.len() - 1;
        let current = ((world.ego.v / limit) * n as f64)
            .round()
            .clamp(0.0, n as f64) as usize;
        match action.speed.cmp(&current) {
            std::cmp::Ordering::Greater => "FASTER",
            std::cmp::Ordering::Less => "SLOWER",
            std::cmp::Ordering::Equal => "IDLE",
        }
    }
}

/// The road `spec` describes, as the adapter builds it; an error for a road family
/// or map kind the bridge or the adapter does not build.
fn map_of(name: &str, spec: &ogr_sim::ScenarioSpec, hello: &Hello) -> Result<WireMap, SimError> {
    let RoadSpec::Straight(road, _) = &spec.road else {
        return Err(error(
            name,
            format!(
                "scenario `{}` is of the {} family; the bridge builds straight roads \
                 (the overtaking family) only",
                spec.name,
                spec.kind()
            ),
        ));
    };
    if !hello.maps.iter().any(|m| m == "straight") {
        return Err(error(
            name,
            format!("its adapter builds maps {:?}, not `straight`", hello.maps),
        ));
    }
    Ok(WireMap {
        kind: "straight".into(),
        lanes: road.lanes,
        lane_width: LANE_WIDTH,
        length_m: road.length_m,
        speed_limit_mps: road.speed_limit_mps,
    })
}

/// OGR's decoding, MPC, signals and observation over a world that is OGR's own or an
/// outside simulator's: what the engine's environments and trials step. Reading
/// methods reach the inner [`SimEnv`] through `Deref`; `reset` and `step` are its own.
#[derive(Debug)]
pub struct Simulation {
    env: SimEnv,
    bridge: Option<Bridge>,
}

impl Drop for Simulation {
    fn drop(&mut self) {
        if let Some(b) = self.bridge.take() {
            b.release();
        }
    }
}

impl From<SimEnv> for Simulation {
    fn from(env: SimEnv) -> Simulation {
        Simulation { env, bridge: None }
    }
}

impl std::ops::Deref for Simulation {
    type Target = SimEnv;
    fn deref(&self) -> &SimEnv {
        &self.env
    }
}

impl Simulation {
    /// `simulator` on `scenario` (or `cfg.scenario`'s file) with `cfg`.
    pub fn new(
        simulator: SimulatorName,
        scenario: Scenario,
        cfg: EnvConfig,
    ) -> Result<Simulation, SimError> {
        let env = SimEnv::new(scenario, cfg)?;
        let bridge = match simulator {
            SimulatorName::Ogr => None,
            other => Some(Bridge::start(other, env.spec())?),
        };
        Ok(Simulation { env, bridge })
    }

    /// OGR's simulator stepped through `bridge`.
    pub fn bridged(env: SimEnv, bridge: Bridge) -> Simulation {
        Simulation {
            env,
            bridge: Some(bridge),
        }
    }

    /// The bridge, when the world is an outside simulator's.
    pub fn bridge_mut(&mut self) -> Option<&mut Bridge> {
        self.bridge.as_mut()
    }

    /// [`SimEnv::reset`], on the outside simulator when there is one.
    pub fn reset(&mut self, seed: u64, task: Task, obs: &mut [f32]) -> Result<Signals, SimError> {
        match &mut self.bridge {
            None => self.env.reset(seed, task, obs),
            Some(b) => self
                .env
                .reset_with(seed, task, obs, |w| b.reset(seed, task, w)),
        }
    }

    /// [`SimEnv::step`], on the outside simulator when there is one.
    pub fn step(&mut self, action: Action, obs: &mut [f32]) -> Result<Step, SimError> {
        match &mut self.bridge {
            None => self.env.step(action, obs),
            Some(b) => self
                .env
                .step_with(action, obs, |w, cmd| b.advance(w, action, cmd)),
        }
    }
}

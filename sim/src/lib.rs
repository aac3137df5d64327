//! ogr-sim: a fast, deterministic 2D driving world for OGR.
//!
//! The paper's three scenarios (multi-lane overtaking, on-ramp merging, an unsignalized
//! four-way intersection) on lane graphs with IDM/MOBIL traffic of mixed driving styles,
//! an ego vehicle under a kinematic bicycle model driven by an MPC (a dense active-set QP,
//! clarabel as its fallback), the paper's multi-discrete action and observation matrix,
//! a catalogue of named reward signals, oriented-box collisions and bird's-eye-view
//! rendering. It knows nothing of rewards, sandboxes or policies: the engine maps
//! [`signals`] to registry variables.
//!
//! Every random draw comes from a `ChaCha8Rng` seeded by `reset`, so the same seed, task
//! and actions give bit-identical trajectories.
//!
//! ```
//! use ogr_sim::action::Action;
//! use ogr_sim::env::{Env, EnvConfig};
//! use ogr_sim::observation::OBS_LEN;
//! use ogr_sim::scenario::{Scenario, Task};
//! use ogr_sim::signals::Signal;
//!
//! let scenario: Scenario = "overtaking".parse()?;
//! let task: Task = "high/mode2".parse()?;
//! let mut env = Env::new(scenario, EnvConfig::default())?;
//! let mut obs = [0.0f32; OBS_LEN];
//! env.reset(7, task, &mut obs)?;
//! for _ in 0..20 {
//!     // A1 = farthest waypoint, A2 = speed limit, A3 = keep lane.
//!     let step = env.step(Action::from_indices([4, 4, 1])?, &mut obs)?;
//!     assert!(step.signals.get(Signal::EgoSpeed) >= 0.0);
//!     if step.outcome.is_some() {
//!         break;
//!     }
//! }
//! # Ok::<(), ogr_sim::SimError>(())
//! ```
//!
//! Module map (highway-env's vocabulary):
//! [`geometry`] plain 2D helpers; [`road`] lanes, lane graph, waypoints, A* routes;
//! [`vehicle`] bicycle kinematics, [`vehicle::idm`], [`vehicle::mobil`], driving
//! [`vehicle::style`]; [`traffic`] surrounding vehicles and intersection yielding;
//! [`scenario`] builders and the task set; [`collision`] oriented boxes (parry2d-f64);
//! [`world`] one episode's state and step; [`action`] the multi-discrete action and its
//! decoding; [`mpc`] the MPC (dense active-set or clarabel QP); [`observation`] the
//! matrix O_k; [`signals`] the catalogue; [`env`](mod@env) reset/step; [`render`] PNG
//! frames and GIF clips; [`clock`] wall and thread-CPU clocks for timing figures;
//! [`bench`](mod@bench) figures.

#![warn(missing_docs)]

pub mod action;
pub mod bench;
pub mod clock;
pub mod collision;
pub mod env;
pub mod error;
mod font;
pub mod geometry;
pub mod mpc;
pub mod observation;
pub mod render;
pub mod road;
pub mod scenario;
pub mod signals;
pub mod traffic;
pub mod vehicle;
pub mod world;

pub use action::{Action, ACTION_DIMS, ACTION_NAMES};
pub use env::{Env, EnvConfig, Step};
pub use error::SimError;
pub use observation::OBS_LEN;
pub use scenario::{Scenario, ScenarioSpec, Task};
pub use signals::{catalogue, catalogue_markdown, Signal, SignalKind, SignalSpec, Signals};
pub use world::Outcome;

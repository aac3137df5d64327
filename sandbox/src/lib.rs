//! # ogr-sandbox
//!
//! The reward sandbox of OGR: generated reward code is untrusted text from a model,
//! and this crate is what stands between it and the host.
//!
//! * [`registry`] — the typed observation registry (`observation_registry.toml`):
//!   every variable a reward may read, with type, unit, range and meaning; validated
//!   with every problem reported at once.
//! * [`frame`] — a step's values in registry order, filled from host signals.
//! * [`program`] — [`RewardProgram`]: a Rhai script or WebAssembly module compiled once
//!   against the registry, evaluated every step into named components.
//! * [`review`] — review requests for variables a script wants but the registry lacks.
//! * [`cases`] — unit tests of rewards in isolation.
//! * [`trial`] — the recorded frames a script is judged on when it is checked, and
//!   its mean cost per evaluation on them.
//! * [`compiled`] — Rhai rewards compiled to WebAssembly (the fast path
//!   [`RewardProgram`] picks when a script lowers), and the cache of their native code.
//!
//! ```
//! use ogr_sandbox::{Frame, Limits, Registry, RewardProgram, ScriptSource, SignalCatalogue, SignalInfo, VarType};
//!
//! let signals = SignalCatalogue::new([SignalInfo::new("ego_speed", VarType::Float, "m/s")]);
//! let registry = Registry::parse(r#"
//!     [[variable]]
//!     name = "ego_speed"
//!     type = "float"
//!     unit = "m/s"
//!     range = [0.0, 40.0]
//!     description = "Speed of the ego vehicle."
//!     source = "ego_speed"
//! "#, "registry.toml", &signals).unwrap();
//!
//! let script = ScriptSource::rhai("example.rhai", "fn reward(obs) { #{ progress: obs.ego_speed / 40.0, time: -0.01 } }");
//! let mut program = RewardProgram::compile(&script, &registry, &Limits::default()).unwrap();
//!
//! let mut frame = Frame::defaults(&registry);
//! frame.set(registry.index_of("ego_speed").unwrap(), 20.0);
//! let total = program.evaluate(&frame).unwrap();
//! assert_eq!(program.components(), ["progress", "time"]);
//! assert!((total - 0.49).abs() < 1e-12);
//! ```
//!
//! The sandbox knows neither the simulator nor the policy: the host passes in its
//! [`SignalCatalogue`] and each step's signal values.

#![warn(missing_docs)]

pub mod analysis;
pub mod bench;
pub mod cases;
pub mod compiled;
pub mod error;
mod fn_bodies;
pub mod frame;
pub mod limits;
mod lowered;
pub mod program;
pub mod registry;
mod registry_file;
pub mod review;
mod rhai_engine;
pub mod rhai_runtime;
pub mod script_log;
pub mod source_text;
pub mod trial;
pub mod utc;
mod wasm_bound;
mod wasm_clock;
mod wasm_limits;
mod wasm_page;
mod wasm_rewrite;
pub mod wasm_runtime;

pub use analysis::ObsRead;
pub use error::{CompileError, EvalError, EvalErrorKind, RegistryError, RegistryErrors};
pub use frame::{Frame, FrameBuilder};
pub use limits::Limits;
pub use program::{
    check, check_and_compile, check_and_compile_on, check_on, PrepareError, RewardProgram,
    ScriptCheck, ScriptKind, ScriptSource,
};
pub use registry::{Registry, SignalCatalogue, SignalInfo, VarIndex, VarType, Variable};
pub use review::{ReviewRequest, ReviewStatus, ReviewStore};
pub use script_log::ScriptLog;
pub use trial::{Cost, CostUnit, FrameSite, Trial, TrialFrame};

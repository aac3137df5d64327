//! # ogr-engine
//!
//! The agents of OGR (paper section IV) and what they stand on:
//!
//! * [`vlm`] — the one VLM interface ([`Vlm`], [`VlmRequest`], [`VlmResponse`]).
//! * [`backend`] — the embedded [`backend::Heuristic`] expert (the default, no network),
//!   the OpenAI-compatible HTTP client, and record / replay.
//! * [`prompts`] — one minijinja template per role, embedded, overridable.
//! * [`context`] — what each role reads; [`parse`] — what it writes, checked.
//! * [`agents`] — the seven roles with the parse-and-repair loop.
//! * [`memory`] — the SQLite memory module; [`contexts`] — role contexts built from it.
//! * [`demo`] — one round per role on a sample context.
//! * [`glue`] — the simulator's signals as the sandbox's catalogue.
//! * [`train_config`] — a run's configuration and presets; [`run_dir`] — its files.
//! * [`baselines`] — the expert reward, fixed curricula and plan of the baselines.
//! * [`audit`] — the outcome-ordering check of a reward on recorded reference episodes.
//! * [`driving_env`] — the per-step glue: signals → frame → reward program → policy.
//! * [`stage_loop`] — the OGR loop (orchestrate, generate, train, test, reflect), resume.
//! * [`trial`] — in-training tests and the evaluation table; [`report`] — `report.md`.
//! * [`experiment`] — the paper's Tables I–V as runs of the loop.
//!
//! ```
//! use ogr_engine::{agents::{Agents, Call}, backend::Heuristic, context::*, prompts::Prompts};
//! use ogr_sim::Scenario;
//!
//! let prompts = Prompts::embedded();
//! let agents = Agents::new(&Heuristic, &prompts);
//! let ctx = OrchestratorContext {
//!     scenario: ScenarioInfo::new(Scenario::Overtaking, ScenarioInfo::default_text(Scenario::Overtaking)),
//!     stage: 1,
//!     history: vec![],
//!     dialogue: vec![],
//! };
//! let plan = agents.orchestrate(&ctx, Call::text(1, 0, 7)).unwrap();
//! assert!(plan.value.curriculum_objective.contains("easiest"));
//! ```

#![warn(missing_docs)]

pub mod agents;
pub mod audit;
pub mod backend;
pub mod baselines;
pub mod context;
pub mod contexts;
pub mod demo;
pub mod driving_env;
pub mod experiment;
pub mod glue;
pub mod memory;
pub mod parse;
pub mod prompts;
pub mod report;
pub mod run_dir;
pub mod stage_loop;
pub mod train_config;
pub mod trial;
pub mod vlm;

#[cfg(test)]
mod tests;

pub use vlm::{
    CallKey, Message, Part, Role, Sampling, Speaker, Usage, Vlm, VlmError, VlmRequest, VlmResponse,
};

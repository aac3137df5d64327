//! # ogr-agents
//!
//! The agents of OGR (paper section IV) and what they talk through. It knows nothing
//! of SQLite, runs or policies: a context goes in, a checked answer and every exchange
//! it took come out, and the caller (the training loop in `ogr-engine`) stores them.
//!
//! * [`vlm`] — the one VLM interface ([`Vlm`], [`VlmRequest`], [`VlmResponse`]).
//! * [`backend`] — the embedded [`backend::Heuristic`] expert (the default, no network),
//!   the OpenAI-compatible HTTP client, and record / replay.
//! * [`prompts`] — one minijinja template per role, embedded, overridable.
//! * [`branch_choice`] — the reflection's stated rule: target-test merit, the
//!   behaviour score within the noise.
//! * [`behaviour`] — what a test clip shows of the ego's driving, as numbers.
//! * [`context`] — what each role reads; [`parse`] — what it writes, checked;
//!   [`tasks`] — task weights, curricula and per-task metrics, which both speak of.
//! * [`agents`] — the seven roles with the parse-and-repair loop; [`budget`] — prompt
//!   characters and reply tokens per role, and what is cut first to fit.
//! * [`demo`] — one round per role on a sample context.
//! * [`glue`] — the simulator's signals as the sandbox's catalogue.
//! * `loopback` (feature `loopback`, and in this crate's tests) — OpenAI-compatible
//!   servers on loopback that validate like vLLM, Ollama, llama.cpp and OpenAI;
//!   `scripted`, a backend that answers with fixed replies (both test doubles).
//!
//! ```
//! use ogr_agents::{agents::{Agents, Call}, backend::Heuristic, context::*, prompts::Prompts};
//! use ogr_sim::Scenario;
//!
//! let prompts = Prompts::embedded();
//! let agents = Agents::new(&Heuristic, &prompts);
//! let ctx = OrchestratorContext {
//!     scenario: ScenarioInfo::with_default_text(Scenario::Overtaking),
//!     stage: 1,
//!     history: vec![],
//!     components: vec![],
//!     clips: vec![],
//!     dialogue: vec![],
//! };
//! let plan = agents.orchestrate(&ctx, Scenario::Overtaking, Call::text(1, 0, 7)).unwrap();
//! assert!(plan.value.curriculum_objective.contains("easiest"));
//! ```

#![warn(missing_docs)]

pub mod agents;
pub mod backend;
pub mod behaviour;
pub mod branch_choice;
pub mod budget;
pub mod context;
pub mod demo;
pub mod glue;
#[cfg(any(test, feature = "loopback"))]
pub mod loopback;
pub mod parse;
pub mod prompts;
#[cfg(any(test, feature = "loopback"))]
pub mod scripted;
pub mod tasks;
pub mod vlm;

#[cfg(test)]
mod tests;

pub use vlm::{
    CallKey, ImageNeed, Message, Part, Role, Sampling, Speaker, Usage, Vlm, VlmError, VlmRequest,
    VlmResponse,
};

//! Backends behind [`crate::vlm::Vlm`]: the embedded heuristic expert, record/replay,
//! and (see `openai`) an OpenAI-compatible HTTP client, with `reply` (how its answers
//! are read) and `probe` (a short check of a backend before a run).

pub mod heuristic;
pub mod openai;
pub mod probe;
pub mod replay;
pub mod reply;
pub mod retry;

pub use heuristic::Heuristic;
pub use openai::{OpenAi, OpenAiConfig, Structured};
pub use replay::{Record, Replay};

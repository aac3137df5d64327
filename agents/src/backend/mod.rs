//! Backends behind [`crate::vlm::Vlm`]: the embedded heuristic expert, record/replay,
//! and (see `openai`) an OpenAI-compatible HTTP client.

pub mod heuristic;
pub mod openai;
pub mod replay;

pub use heuristic::Heuristic;
pub use openai::{OpenAi, OpenAiConfig};
pub use replay::{Record, Replay};

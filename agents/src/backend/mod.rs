//! Backends behind [`crate::vlm::Vlm`]: the embedded heuristic expert, record/replay,
//! and (see `openai`) an OpenAI-compatible HTTP client, with `reply` (how its answers
//! are read), `retry` (its waits), `images` (what a server accepts of a request's
//! images), `server_info` (the context size a server reports) and `probe` (a short check of a backend before a run).

pub mod heuristic;
pub mod images;
pub mod openai;
pub mod probe;
pub mod replay;
pub mod reply;
pub mod retry;
pub mod server_info;

pub use heuristic::Heuristic;
pub use openai::{OpenAi, OpenAiConfig, Structured};
pub use replay::{Record, Replay};

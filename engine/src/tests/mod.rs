//! Tests over the whole crate (one test binary keeps link time down).

mod contexts;
mod fixtures;
mod heuristic;
mod memory;
mod openai;
mod parse;
mod prompts;
mod repair;
mod replay;

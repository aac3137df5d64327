//! Tests over the whole crate (one test binary keeps link time down).

mod budget;
mod fixtures;
mod heuristic;
mod images;
mod openai;
mod parse;
mod plan_contract;
mod prompts;
mod registry_truth;
mod repair;
mod replay;
mod server_faults;
mod servers;
mod tasks;

//! Tests over the whole crate (one test binary keeps link time down).

mod audit_judge;
mod behaviour_summary;
mod fixtures;
mod memory;
mod reward_trial;
mod run_view;
mod trial_reward;

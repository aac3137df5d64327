//! # ogr-engine
//!
//! The OGR training loop (`ogr train`): it joins the simulator, the sandbox, the
//! learners and the agents of `ogr-agents`, and keeps everything in one SQLite memory.
//!
//! * [`train_config`] — a run's configuration and presets; [`run_dir`] — its files.
//! * [`trained`] — a run's or checkpoint's policy with what it was trained with.
//! * [`audit`] — the outcome-ordering check of a reward on recorded reference episodes.
//! * [`driving_env`] — the per-step glue: signals → frame → reward program → policy.
//! * [`memory`] — the SQLite memory module, one file per table group;
//!   [`run_view`] — each role's context built from it.
//! * [`baselines`] — the expert reward, fixed curricula and plan of the baselines.
//! * [`stage_loop`] — the OGR loop (orchestrate, generate, dispatch the branches, reflect), resume;
//!   [`branch`] — a branch as a job (files in, files out) and the worker a job runs
//!   (train, regenerate the curriculum, test, clips), with no stage loop in it;
//!   [`agent_calls`] — the agents of a run and the records their calls leave;
//!   [`seeds`] — every seed and call key; [`summary`] — what a stage reports;
//!   [`observer`] — progress reports; [`files`] — a run's files, with errors naming them.
//! * [`trial`] — in-training tests, the target test, clip choice and the evaluation table;
//!   [`behaviour_summary`] — what a clip shows of the ego's driving, from its steps.
//! * [`scalars`] — each branch's `metrics.csv` and TensorBoard event file, per update.
//! * [`report`] — `report.md` of a run: its story, clips, figures and learning curves.
//! * [`experiment`] — the paper's Tables I–V as runs of the loop.
//! * [`suggest`] — "did you mean …?" for a misspelt field or variable name.
//! * [`vlm_usage`] — calls, repairs, fallbacks, prompt sizes and tokens per stage and role.
//! * [`glue`] — the simulator's signals as the sandbox's catalogue (from `ogr-agents`,
//!   which needs it too; every registry the loop loads goes through it).

#![warn(missing_docs)]

pub mod agent_calls;
pub mod audit;
pub mod baselines;
pub mod behaviour_summary;
pub mod branch;
pub mod bridge;
pub mod driving_env;
pub mod executor;
pub mod experiment;
pub mod files;
pub mod memory;
pub mod observer;
pub mod own_reward;
pub mod report;
pub mod reward_file;
pub mod run_dir;
pub mod run_story;
pub mod run_view;
pub mod scalars;
pub mod seeds;
pub mod stage_loop;
pub mod suggest;
pub mod summary;
pub mod train_config;
pub mod trained;
pub mod trial;
pub mod vlm_backend;
pub mod vlm_usage;

pub use ogr_agents::glue;

#[cfg(test)]
mod tests;

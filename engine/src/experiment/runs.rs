//! One run of an experiment: trained (or resumed) unless complete, its memory opened
//! once, and the evaluations the tables read — the run's own final evaluation when it
//! is the one asked for, so a freshly trained run is not evaluated twice.

use crate::bridge::Simulation;
use crate::memory::{Memory, RunId};
use crate::run_dir::RunDir;
use crate::stage_loop::{self, TrainError, TrainOptions};
use crate::train_config::{Method, Target, TrainConfig};
use crate::trial::{self, Driver, EvalTable};
use ogr_policy::Learner;
use std::path::{Path, PathBuf};

/// The directory name of a method's run with one seed (`ogr-s7`); Table I's runs, which
/// Table II and Table V read again, are named by it.
pub fn run_name(method: Method, seed: u64) -> String {
    format!("{}-s{seed}", method.name())
}

/// A completed run of an experiment.
pub struct TrainedRun {
    rd: RunDir,
    memory: Memory,
    run: RunId,
    /// The final evaluation this process computed when it trained the run.
    fresh: Option<EvalTable>,
}

impl TrainedRun {
    /// Trains `cfg` in `dir` unless a completed run is there (a run stopped before its
    /// last stage is resumed).
    pub fn ensure(
        dir: &Path,
        cfg: &TrainConfig,
        opts: &TrainOptions<'_>,
    ) -> Result<TrainedRun, TrainError> {
        let rd = RunDir::new(dir);
        let mut fresh = None;
        if rd.memory().exists() {
            let memory = Memory::open(&rd.memory())?;
            let run = stage_loop::the_run(&memory, dir)?;
            if memory.last_completed_stage(run)? >= cfg.schedule.stages() {
                opts.observer
                    .note(&format!("{}: already trained, evaluating", dir.display()));
                return Ok(TrainedRun {
                    rd,
                    memory,
                    run,
                    fresh,
                });
            }
            drop(memory);
            opts.observer.note(&format!("{}: resuming", dir.display()));
            fresh = Some(stage_loop::resume(dir, opts)?.final_eval);
        } else {
            opts.observer.note(&format!(
                "{}: training {} on {} (seed {})",
                dir.display(),
                cfg.method.name(),
                cfg.scenario,
                cfg.seed
            ));
            fresh = Some(stage_loop::start(dir, cfg.clone(), opts)?.final_eval);
        }
        Ok(TrainedRun {
            fresh,
            ..TrainedRun::open(dir)?
        })
    }

    /// The run in `dir` as it is, trained no further.
    pub fn open(dir: &Path) -> Result<TrainedRun, TrainError> {
        let rd = RunDir::new(dir);
        let memory = Memory::open(&rd.memory())?;
        let run = stage_loop::the_run(&memory, dir)?;
        Ok(TrainedRun {
            rd,
            memory,
            run,
            fresh: None,
        })
    }

    /// The policy the run ended with.
    pub fn final_policy(&self) -> Result<PathBuf, TrainError> {
        Ok(self.rd.best_policy(&self.memory, self.run)?)
    }

    /// The final policy evaluated on `target` with `episodes` per density, `cfg`'s seed
    /// and executor. The run's own final evaluation answers when it is that evaluation
    /// — computed by this process, or recorded in the memory for the same checkpoint,
    /// target and episode count — else the policy is evaluated again.
    pub fn final_table(
        &self,
        cfg: &TrainConfig,
        target: &Target,
        episodes: u32,
    ) -> Result<EvalTable, TrainError> {
        let recorded_cfg = stage_loop::read_config(self.rd.root())?;
        let same_trial = recorded_cfg.target()? == *target
            && recorded_cfg.seed == cfg.seed
            && recorded_cfg.decision_interval == cfg.decision_interval
            && recorded_cfg.sim_config() == cfg.sim_config()
            && recorded_cfg.simulator == cfg.simulator;
        if same_trial {
            if let Some(t) = self.fresh.as_ref().filter(|t| all_rows_of(t, episodes)) {
                return Ok(t.clone());
            }
            let checkpoint = self.rd.relative(&self.final_policy()?);
            if let Some((recorded, rows)) = self.memory.final_evaluation(self.run, "final")? {
                let table = EvalTable {
                    target: target.name(),
                    rows,
                    times: Default::default(),
                };
                if recorded == checkpoint && all_rows_of(&table, episodes) {
                    return Ok(table);
                }
            }
        }
        evaluate(&self.final_policy()?, cfg, target, episodes)
    }

    /// The policy the run held after each completed stage, in stage order: the chosen
    /// branch's checkpoint, or — where the stage chose none (it kept the policy it
    /// started from, or every branch failed) — the one held before it (`true` in the
    /// third place).
    pub fn stage_policies(&self) -> Result<Vec<(u32, PathBuf, bool)>, TrainError> {
        let mut out = Vec::new();
        let mut held = self.rd.initial_policy();
        for s in self.memory.stage_statuses(self.run)? {
            if s.completed.is_none() {
                continue;
            }
            let chosen = match s.chosen_branch {
                Some(b) => self.memory.policy_path(self.run, s.stage, b)?,
                None => None,
            };
            let kept = chosen.is_none();
            if let Some(p) = chosen {
                held = self.rd.root().join(p);
            }
            out.push((s.stage, held.clone(), kept));
        }
        Ok(out)
    }
}

/// Whether every row of `t` counts `episodes` episodes.
fn all_rows_of(t: &EvalTable, episodes: u32) -> bool {
    !t.rows.is_empty() && t.rows.iter().all(|m| m.episodes == episodes)
}

/// Evaluates the policy at `policy` on `target`.
pub fn evaluate(
    policy: &Path,
    cfg: &TrainConfig,
    target: &Target,
    episodes: u32,
) -> Result<EvalTable, TrainError> {
    let mut p = Learner::load(policy)?;
    evaluate_driver(&mut Driver::Policy(&mut p), cfg, target, episodes)
}

/// Evaluates `driver` on `target` with `cfg`'s executor, decision rate and seeds.
pub fn evaluate_driver(
    driver: &mut Driver<'_>,
    cfg: &TrainConfig,
    target: &Target,
    episodes: u32,
) -> Result<EvalTable, TrainError> {
    let mut sim = Simulation::new(cfg.simulator, target.scenario, cfg.sim_config())?;
    Ok(trial::evaluate(
        driver,
        &mut sim,
        target,
        episodes,
        cfg.seed,
        cfg.decision_interval,
    )?)
}

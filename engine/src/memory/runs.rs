//! The `runs` and `stages` tables: a run's identity, each stage's plan, picked and
//! chosen branch, the registry it read, and the stage history the orchestrator reads.

use super::{now, BranchId, Memory, MemoryError, RunId};
use ogr_agents::context::StageRecord;
use ogr_agents::glue::RegistryRecord;
use rusqlite::params;

impl Memory {
    /// Starts a run.
    pub fn start_run(
        &self,
        name: &str,
        scenario: &str,
        seed: u64,
        config: &str,
    ) -> Result<RunId, MemoryError> {
        let c = self.conn();
        c.execute(
            "INSERT INTO runs (name, scenario, seed, config, started) VALUES (?1, ?2, ?3, ?4, ?5)",
            params![name, scenario, seed as i64, config, now()],
        )
        .map_err(|e| self.err(e))?;
        Ok(RunId(c.last_insert_rowid()))
    }

    /// The runs, oldest first: (id, name, scenario).
    pub fn runs(&self) -> Result<Vec<(RunId, String, String)>, MemoryError> {
        self.rows("SELECT id, name, scenario FROM runs ORDER BY id", [], |r| {
            Ok((RunId(r.get(0)?), r.get(1)?, r.get(2)?))
        })
    }

    /// Records a stage's plan (creating the stage row on first use).
    pub fn record_plan(
        &self,
        run: RunId,
        stage: u32,
        reward_objective: &str,
        curriculum_objective: &str,
    ) -> Result<(), MemoryError> {
        self.execute(
            "INSERT INTO stages (run_id, stage, reward_objective, curriculum_objective, started) VALUES (?1, ?2, ?3, ?4, ?5)
             ON CONFLICT(run_id, stage) DO UPDATE SET reward_objective = excluded.reward_objective, curriculum_objective = excluded.curriculum_objective",
            params![run.0, stage, reward_objective, curriculum_objective, now()],
        )
    }

    /// Records which registry stage `stage` read (creating the stage row on first use).
    pub fn record_stage_registry(
        &self,
        run: RunId,
        stage: u32,
        registry: &RegistryRecord,
    ) -> Result<(), MemoryError> {
        self.execute(
            "INSERT INTO stages (run_id, stage, registry_source, registry_sha256, started) VALUES (?1, ?2, ?3, ?4, ?5)
             ON CONFLICT(run_id, stage) DO UPDATE SET registry_source = excluded.registry_source, registry_sha256 = excluded.registry_sha256",
            params![run.0, stage, registry.source, registry.sha256, now()],
        )
    }

    /// The registry each stage read, in stage order (stages that recorded none, as
    /// before schema v7, are left out).
    pub fn stage_registries(&self, run: RunId) -> Result<Vec<(u32, RegistryRecord)>, MemoryError> {
        self.rows(
            "SELECT stage, registry_source, registry_sha256 FROM stages
             WHERE run_id = ?1 AND registry_source IS NOT NULL AND registry_sha256 IS NOT NULL ORDER BY stage",
            params![run.0],
            |r| {
                Ok((
                    r.get(0)?,
                    RegistryRecord {
                        source: r.get(1)?,
                        sha256: r.get(2)?,
                    },
                ))
            },
        )
    }

    /// Records the reflection agent's choice for a stage.
    pub fn record_choice(&self, run: RunId, stage: u32, branch: u32) -> Result<(), MemoryError> {
        self.execute(
            "INSERT INTO stages (run_id, stage, chosen_branch, started) VALUES (?1, ?2, ?3, ?4)
             ON CONFLICT(run_id, stage) DO UPDATE SET chosen_branch = excluded.chosen_branch",
            params![run.0, stage, branch, now()],
        )
    }

    /// Records the reflection's pick for a stage, whether or not its policy is handed
    /// on (a stage that keeps the policy it started from still picked a branch: the
    /// attempt the next stage plans from).
    pub fn record_pick(&self, run: RunId, stage: u32, branch: u32) -> Result<(), MemoryError> {
        self.execute(
            "INSERT INTO stages (run_id, stage, picked_branch, started) VALUES (?1, ?2, ?3, ?4)
             ON CONFLICT(run_id, stage) DO UPDATE SET picked_branch = excluded.picked_branch",
            params![run.0, stage, branch, now()],
        )
    }

    /// The stage history for the orchestrator: each stage's plan, chosen and picked
    /// branch, and the attempt's (the chosen branch, else the pick) curriculum, test
    /// metrics and mean score.
    pub fn stage_history(&self, run: RunId) -> Result<Vec<StageRecord>, MemoryError> {
        type StageRow = (
            u32,
            Option<String>,
            Option<String>,
            Option<u32>,
            Option<u32>,
        );
        let stages: Vec<StageRow> = self.rows(
            "SELECT stage, reward_objective, curriculum_objective, chosen_branch, picked_branch FROM stages WHERE run_id = ?1 ORDER BY stage",
            params![run.0],
            |r| Ok((r.get(0)?, r.get(1)?, r.get(2)?, r.get(3)?, r.get(4)?)),
        )?;
        let mut out = Vec::new();
        for (stage, ro, co, chosen, picked) in stages {
            // A file from before v4 has no picks: its chosen branch is its attempt.
            let picked = picked.or(chosen);
            let (curriculum, evals, target) = match picked {
                Some(b) => (
                    self.curriculum(run, stage, b)?,
                    self.evaluations(run, stage, b)?,
                    self.target_test(run, stage, Some(b))?,
                ),
                None => (Vec::new(), Vec::new(), Vec::new()),
            };
            let mean_score = evals.iter().rev().find_map(|(_, s)| *s);
            out.push(StageRecord {
                stage,
                chosen_branch: chosen,
                picked_branch: picked,
                reward_objective: ro.unwrap_or_default(),
                curriculum_objective: co.unwrap_or_default(),
                curriculum,
                metrics: evals.into_iter().map(|(m, _)| m).chain(target).collect(),
                mean_score,
            });
        }
        Ok(out)
    }

    /// The branch chosen in the latest stage before `stage` that handed one on: the
    /// policy the next stage trains (the parent), if any.
    pub fn parent_of(&self, run: RunId, stage: u32) -> Result<Option<BranchId>, MemoryError> {
        self.latest_before(run, stage, |s| s.chosen_branch)
    }

    /// The latest attempt before `stage`: the branch picked in the latest earlier stage
    /// that picked one, whether its policy was handed on or the stage kept the policy it
    /// started from. Its reward, curriculum, metrics and clips are what the next stage
    /// plans from; the policy it trains is [`Memory::parent_of`]'s.
    pub fn attempt_before(&self, run: RunId, stage: u32) -> Result<Option<BranchId>, MemoryError> {
        self.latest_before(run, stage, |s| s.picked_branch)
    }

    /// The latest stage before `stage` for which `branch_of` names a branch, as a
    /// [`BranchId`].
    fn latest_before(
        &self,
        run: RunId,
        stage: u32,
        branch_of: fn(&StageRecord) -> Option<u32>,
    ) -> Result<Option<BranchId>, MemoryError> {
        Ok(self
            .stage_history(run)?
            .iter()
            .filter(|s| s.stage < stage)
            .filter_map(|s| {
                branch_of(s).map(|branch| BranchId {
                    stage: s.stage,
                    branch,
                })
            })
            .next_back())
    }
}

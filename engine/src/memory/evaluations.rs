//! The `evaluations` and `target_tests` tables: each branch's in-training test (on its
//! curriculum's hardest task, with the mean clip score) and the target tests (one row
//! per target task, of a branch or of the policy a stage started from), and the
//! `final_evaluations` a finished run ends with.

use super::{scope_at, Memory, MemoryError, RunId};
use crate::trial::{outcome_letters, TrialEpisode};
use ogr_agents::tasks::{Scope, TaskMetrics};
use rusqlite::types::ToSql;
use rusqlite::{params, params_from_iter, Row};

/// The columns [`metrics_of`] reads, in its order.
const METRICS: &str = "task, episodes, success_rate, collision_rate, timeout_rate, off_road_rate";

/// The metrics in a row that starts with the [`METRICS`] columns (`mean_return` 0: a
/// target test and a final evaluation do not record returns).
fn metrics_of(r: &Row<'_>) -> rusqlite::Result<TaskMetrics> {
    Ok(TaskMetrics {
        task: scope_at(r, 0)?,
        episodes: r.get(1)?,
        success_rate: r.get(2)?,
        collision_rate: r.get(3)?,
        timeout_rate: r.get(4)?,
        off_road_rate: r.get(5)?,
        mean_return: 0.0,
    })
}

/// A row's run, stage and branch, then the values of the [`METRICS`] columns of `m`.
fn metric_values<'a>(
    run: &'a i64,
    stage: &'a u32,
    branch: &'a dyn ToSql,
    task: &'a dyn ToSql,
    m: &'a TaskMetrics,
) -> Vec<&'a dyn ToSql> {
    vec![
        run,
        stage,
        branch,
        task,
        &m.episodes,
        &m.success_rate,
        &m.collision_rate,
        &m.timeout_rate,
        &m.off_road_rate,
    ]
}

impl Memory {
    /// Records a branch's in-training test result.
    pub fn record_evaluation(
        &self,
        run: RunId,
        stage: u32,
        branch: u32,
        m: &TaskMetrics,
        mean_score: Option<f64>,
    ) -> Result<(), MemoryError> {
        let task = m.task.to_string();
        self.execute(
            &format!(
                "INSERT INTO evaluations (run_id, stage, branch, {METRICS}, mean_return, mean_score)
                 VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8, ?9, ?10, ?11)"
            ),
            params_from_iter(
                metric_values(&run.0, &stage, &branch, &task, m)
                    .into_iter()
                    .chain([&m.mean_return as &dyn ToSql, &mean_score]),
            ),
        )
    }

    /// A branch's test results (latest last) with their mean scores.
    pub fn evaluations(
        &self,
        run: RunId,
        stage: u32,
        branch: u32,
    ) -> Result<Vec<(TaskMetrics, Option<f64>)>, MemoryError> {
        self.rows(
            &format!(
                "SELECT {METRICS}, mean_return, mean_score
                 FROM evaluations WHERE run_id = ?1 AND stage = ?2 AND branch = ?3 ORDER BY id"
            ),
            params![run.0, stage, branch],
            |r| {
                let metrics = TaskMetrics {
                    mean_return: r.get(6)?,
                    ..metrics_of(r)?
                };
                Ok((metrics, r.get(7)?))
            },
        )
    }

    /// Records a target test, one row per task: of `branch`, or with `None` of the
    /// policy stage `stage` started from; each row with the outcomes of `episodes` on
    /// its task (none recorded when `episodes` is empty).
    pub fn record_target_test(
        &self,
        run: RunId,
        stage: u32,
        branch: Option<u32>,
        rows: &[TaskMetrics],
        episodes: &[TrialEpisode],
    ) -> Result<(), MemoryError> {
        let mut c = self.conn();
        let tx = c.transaction().map_err(|e| self.err(e))?;
        for m in rows {
            let of_task: Vec<TrialEpisode> = episodes
                .iter()
                .filter(|e| Scope::Task(e.task) == m.task)
                .cloned()
                .collect();
            let outcomes = (!episodes.is_empty()).then(|| outcome_letters(&of_task));
            let task = m.task.to_string();
            tx.execute(
                &format!(
                    "INSERT INTO target_tests (run_id, stage, branch, {METRICS}, outcomes)
                     VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8, ?9, ?10)"
                ),
                params_from_iter(
                    metric_values(&run.0, &stage, &branch, &task, m)
                        .into_iter()
                        .chain([&outcomes as &dyn ToSql]),
                ),
            )
            .map_err(|e| self.err(e))?;
        }
        tx.commit().map_err(|e| self.err(e))
    }

    /// The outcomes of the target test of `branch` at `stage` (with `None`: of the
    /// policy the stage started from), one letter per episode, task by task in the
    /// order recorded and in play order within a task: the same episodes in the same
    /// order for every policy of the stage. Empty when none were recorded (for any row).
    pub fn target_outcomes(
        &self,
        run: RunId,
        stage: u32,
        branch: Option<u32>,
    ) -> Result<String, MemoryError> {
        let rows: Vec<Option<String>> = self.rows(
            "SELECT outcomes FROM target_tests WHERE run_id = ?1 AND stage = ?2 AND branch IS ?3 ORDER BY id",
            params![run.0, stage, branch],
            |r| r.get(0),
        )?;
        Ok(rows
            .into_iter()
            .collect::<Option<Vec<String>>>()
            .map(|v| v.concat())
            .unwrap_or_default())
    }

    /// The target test of `branch` at `stage` (with `None`: of the policy the stage
    /// started from), one row per task in the order recorded; empty when none was run.
    pub fn target_test(
        &self,
        run: RunId,
        stage: u32,
        branch: Option<u32>,
    ) -> Result<Vec<TaskMetrics>, MemoryError> {
        self.rows(
            &format!(
                "SELECT {METRICS} FROM target_tests WHERE run_id = ?1 AND stage = ?2 AND branch IS ?3 ORDER BY id"
            ),
            params![run.0, stage, branch],
            metrics_of,
        )
    }

    /// Records the evaluation a run ends with, replacing any earlier one of the run
    /// (a finished run evaluated again): for each table, which policy it is
    /// (`"final"`, `"untrained"`), that policy's checkpoint relative to the run
    /// directory, and its rows (one per density).
    pub fn record_final_evaluation(
        &self,
        run: RunId,
        tables: &[(&str, &str, &[TaskMetrics])],
    ) -> Result<(), MemoryError> {
        let mut c = self.conn();
        let tx = c.transaction().map_err(|e| self.err(e))?;
        tx.execute(
            "DELETE FROM final_evaluations WHERE run_id = ?1",
            params![run.0],
        )
        .map_err(|e| self.err(e))?;
        for (policy, checkpoint, rows) in tables {
            for m in *rows {
                tx.execute(
                    "INSERT INTO final_evaluations (run_id, policy, checkpoint, density, episodes,
                     success_rate, collision_rate, timeout_rate, off_road_rate)
                     VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8, ?9)",
                    params![
                        run.0,
                        policy,
                        checkpoint,
                        m.task.to_string(),
                        m.episodes,
                        m.success_rate,
                        m.collision_rate,
                        m.timeout_rate,
                        m.off_road_rate
                    ],
                )
                .map_err(|e| self.err(e))?;
            }
        }
        tx.commit().map_err(|e| self.err(e))
    }

    /// The final evaluation of `policy` (`"final"`, `"untrained"`): its checkpoint and
    /// its rows in the order recorded; `None` when the run has not ended with one.
    pub fn final_evaluation(
        &self,
        run: RunId,
        policy: &str,
    ) -> Result<Option<(String, Vec<TaskMetrics>)>, MemoryError> {
        let rows: Vec<(String, TaskMetrics)> = self.rows(
            "SELECT checkpoint, density, episodes, success_rate, collision_rate, timeout_rate,
             off_road_rate FROM final_evaluations WHERE run_id = ?1 AND policy = ?2 ORDER BY id",
            params![run.0, policy],
            |r| {
                Ok((
                    r.get(0)?,
                    TaskMetrics {
                        task: scope_at(r, 1)?,
                        episodes: r.get(2)?,
                        success_rate: r.get(3)?,
                        collision_rate: r.get(4)?,
                        timeout_rate: r.get(5)?,
                        off_road_rate: r.get(6)?,
                        mean_return: 0.0,
                    },
                ))
            },
        )?;
        let Some(checkpoint) = rows.first().map(|r| r.0.clone()) else {
            return Ok(None);
        };
        Ok(Some((checkpoint, rows.into_iter().map(|r| r.1).collect())))
    }
}

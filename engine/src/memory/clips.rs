//! The `clips` table: each branch's test clips and their key frames, and the frames the
//! next round's agents are shown.

use super::{outcome_at, parsed_at, Memory, MemoryError, RunId};
use ogr_sim::{Outcome, Task};
use rusqlite::params;

/// A stored test clip.
#[derive(Debug, Clone, PartialEq)]
pub struct ClipRecord {
    /// Stage.
    pub stage: u32,
    /// Branch.
    pub branch: u32,
    /// Task tested.
    pub task: Task,
    /// How its episode ended.
    pub outcome: Outcome,
    /// The clip file (e.g. a GIF).
    pub path: String,
    /// Sampled frame files (PNGs) for the agents.
    pub frames: Vec<String>,
}

impl Memory {
    /// Records a test clip.
    pub fn record_clip(&self, run: RunId, clip: &ClipRecord) -> Result<(), MemoryError> {
        self.execute(
            "INSERT INTO clips (run_id, stage, branch, task, outcome, path, frames) VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7)",
            params![run.0, clip.stage, clip.branch, clip.task.to_string(), clip.outcome.name(), clip.path, serde_json::to_string(&clip.frames).unwrap_or_default()],
        )
    }

    /// A branch's clips, in recording order.
    pub fn clips(
        &self,
        run: RunId,
        stage: u32,
        branch: u32,
    ) -> Result<Vec<ClipRecord>, MemoryError> {
        let rows = self.rows(
            "SELECT task, outcome, path, frames FROM clips WHERE run_id = ?1 AND stage = ?2 AND branch = ?3 ORDER BY id",
            params![run.0, stage, branch],
            |r| {
                Ok((
                    parsed_at::<Task>(r, 0)?,
                    outcome_at(r, 1)?,
                    r.get::<_, String>(2)?,
                    r.get::<_, String>(3)?,
                ))
            },
        )?;
        rows.into_iter()
            .map(|(task, outcome, path, frames)| {
                Ok(ClipRecord {
                    stage,
                    branch,
                    task,
                    outcome,
                    path,
                    frames: serde_json::from_str(&frames)
                        .map_err(|e| self.corrupt("clip frames", e))?,
                })
            })
            .collect()
    }

    /// Every `k`-th frame path over a branch's clips, at most `max` of them: the images
    /// the next round's agents are shown.
    pub fn sampled_frames(
        &self,
        run: RunId,
        stage: u32,
        branch: u32,
        max: usize,
    ) -> Result<Vec<String>, MemoryError> {
        let all: Vec<String> = self
            .clips(run, stage, branch)?
            .into_iter()
            .flat_map(|c| c.frames)
            .collect();
        if all.len() <= max || max == 0 {
            return Ok(if max == 0 { Vec::new() } else { all });
        }
        Ok((0..max).map(|i| all[i * all.len() / max].clone()).collect())
    }
}

//! The `episodes` and `episode_components` tables: every training episode with its
//! per-component reward sums, and what the analysts read of them (metrics per task,
//! component trajectories).

use super::{scope_at, Memory, MemoryError, RunId};
use ogr_agents::context::ComponentTrajectory;
use ogr_agents::tasks::{Scope, TaskMetrics};
use ogr_sim::Outcome;
use rusqlite::params;
use std::collections::{BTreeMap, HashMap};

/// One training episode's summary.
#[derive(Debug, Clone, PartialEq)]
pub struct EpisodeSummary {
    /// Stage.
    pub stage: u32,
    /// Branch.
    pub branch: u32,
    /// Episode number within the branch.
    pub episode: u32,
    /// Task, `density/second`.
    pub task: String,
    /// "success", "collision", "off_road" or "timeout".
    pub outcome: String,
    /// Episode return (sum of the total reward).
    pub ret: f64,
    /// Steps.
    pub length: u32,
    /// Per-component reward sums.
    pub components: Vec<(String, f64)>,
}

impl Memory {
    /// Records one episode and its component sums in one transaction.
    pub fn record_episode(&self, run: RunId, e: &EpisodeSummary) -> Result<i64, MemoryError> {
        Ok(self.record_episodes(run, std::slice::from_ref(e))?[0])
    }

    /// Number of episodes recorded for a branch.
    pub fn episode_count(&self, run: RunId, stage: u32, branch: u32) -> Result<u32, MemoryError> {
        self.conn()
            .query_row(
                "SELECT COUNT(*) FROM episodes WHERE run_id = ?1 AND stage = ?2 AND branch = ?3",
                params![run.0, stage, branch],
                |r| r.get(0),
            )
            .map_err(|e| self.err(e))
    }

    /// Records episodes and their component sums in one transaction (one per rollout,
    /// not one per episode); returns their row ids.
    pub fn record_episodes(
        &self,
        run: RunId,
        episodes: &[EpisodeSummary],
    ) -> Result<Vec<i64>, MemoryError> {
        let mut c = self.conn();
        let tx = c.transaction().map_err(|x| self.err(x))?;
        let mut ids = Vec::with_capacity(episodes.len());
        {
            let mut ep = tx
                .prepare_cached(
                    "INSERT INTO episodes (run_id, stage, branch, episode, task, outcome, return, length, components) VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8, ?9)",
                )
                .map_err(|x| self.err(x))?;
            let mut comp = tx
                .prepare_cached(
                    "INSERT INTO episode_components (episode_id, component, total) VALUES (?1, ?2, ?3)",
                )
                .map_err(|x| self.err(x))?;
            for e in episodes {
                ep.execute(params![
                    run.0,
                    e.stage,
                    e.branch,
                    e.episode,
                    e.task,
                    e.outcome,
                    e.ret,
                    e.length,
                    e.components.len() as i64
                ])
                .map_err(|x| self.err(x))?;
                let id = tx.last_insert_rowid();
                ids.push(id);
                for (name, total) in &e.components {
                    comp.execute(params![id, name, total])
                        .map_err(|x| self.err(x))?;
                }
            }
        }
        tx.commit().map_err(|x| self.err(x))?;
        Ok(ids)
    }

    /// SR / CR / TOR per task over a branch's training episodes (the last `last_n`, or
    /// all when `None`), tasks in first-seen order.
    pub fn task_metrics(
        &self,
        run: RunId,
        stage: u32,
        branch: u32,
        last_n: Option<u32>,
    ) -> Result<Vec<TaskMetrics>, MemoryError> {
        let rows = self.rows(
            "SELECT task, outcome, return FROM (SELECT id, task, outcome, return FROM episodes
               WHERE run_id = ?1 AND stage = ?2 AND branch = ?3 ORDER BY id DESC LIMIT ?4) ORDER BY id",
            params![run.0, stage, branch, last_n.map_or(-1, i64::from)],
            |r| {
                Ok((
                    scope_at(r, 0)?,
                    r.get::<_, String>(1)?,
                    r.get::<_, f64>(2)?,
                ))
            },
        )?;
        let mut order: Vec<Scope> = Vec::new();
        let mut tallies: HashMap<Scope, Tally> = HashMap::new();
        for (task, outcome, ret) in rows {
            if !tallies.contains_key(&task) {
                order.push(task);
            }
            tallies
                .entry(task)
                .or_default()
                .add(Outcome::from_name(&outcome), ret);
        }
        Ok(order.into_iter().map(|t| tallies[&t].metrics(t)).collect())
    }

    /// Per-component mean, min and max of the per-episode sums over a branch's last
    /// `last_n` episodes, with a trend of `windows` window means (oldest first).
    pub fn component_trajectories(
        &self,
        run: RunId,
        stage: u32,
        branch: u32,
        last_n: u32,
        windows: usize,
    ) -> Result<Vec<ComponentTrajectory>, MemoryError> {
        let rows = self.rows(
            "SELECT e.id, ec.component, ec.total FROM episode_components ec JOIN
               (SELECT id FROM episodes WHERE run_id = ?1 AND stage = ?2 AND branch = ?3 ORDER BY id DESC LIMIT ?4) e
               ON ec.episode_id = e.id ORDER BY e.id, ec.rowid",
            params![run.0, stage, branch, last_n],
            |r| {
                Ok((
                    r.get::<_, i64>(0)?,
                    r.get::<_, String>(1)?,
                    r.get::<_, f64>(2)?,
                ))
            },
        )?;
        let mut order: Vec<String> = Vec::new();
        let mut series: BTreeMap<String, Vec<f64>> = BTreeMap::new();
        for (_, name, total) in rows {
            if !series.contains_key(&name) {
                order.push(name.clone());
            }
            series.entry(name).or_default().push(total);
        }
        Ok(order
            .into_iter()
            .map(|name| {
                let v = &series[&name];
                let n = v.len();
                let mean = v.iter().sum::<f64>() / n as f64;
                let windows = windows.clamp(1, n);
                let trend = (0..windows)
                    .map(|w| {
                        let (a, b) = (w * n / windows, (w + 1) * n / windows);
                        v[a..b].iter().sum::<f64>() / (b - a).max(1) as f64
                    })
                    .collect();
                ComponentTrajectory {
                    name,
                    mean,
                    min: v.iter().copied().fold(f64::INFINITY, f64::min),
                    max: v.iter().copied().fold(f64::NEG_INFINITY, f64::max),
                    episodes: n as u32,
                    trend,
                }
            })
            .collect())
    }
}

/// Episodes of one task counted by outcome, with their summed return.
#[derive(Debug, Default, Clone, Copy)]
struct Tally {
    episodes: u32,
    success: u32,
    collision: u32,
    timeout: u32,
    off_road: u32,
    returns: f64,
}

impl Tally {
    /// Counts one episode (`None`: an outcome this build does not know, counted only
    /// as an episode).
    fn add(&mut self, outcome: Option<Outcome>, ret: f64) {
        self.episodes += 1;
        match outcome {
            Some(Outcome::Success) => self.success += 1,
            Some(Outcome::Collision) => self.collision += 1,
            Some(Outcome::Timeout) => self.timeout += 1,
            Some(Outcome::OffRoad) => self.off_road += 1,
            None => {}
        }
        self.returns += ret;
    }

    /// The rates of `task` (training's: a collision is a collision, off-road apart).
    fn metrics(&self, task: Scope) -> TaskMetrics {
        let n = f64::from(self.episodes);
        TaskMetrics {
            task,
            episodes: self.episodes,
            success_rate: f64::from(self.success) / n,
            collision_rate: f64::from(self.collision) / n,
            timeout_rate: f64::from(self.timeout) / n,
            off_road_rate: f64::from(self.off_road) / n,
            mean_return: self.returns / n,
        }
    }
}

//! The memory module (paper IV-B): every prompt, reply, parsed artefact, episode
//! summary, metric, clip path and review request of a run, in one SQLite file, written
//! as it happens (WAL mode, one transaction per write), and the queries the context
//! builders use to fill the next prompts.
//!
//! A file left by a process killed mid-write opens consistent: SQLite's journal rolls
//! back the half-done transaction, so an episode is either there with all of its
//! component sums or not there at all.

use ogr_agents::agents::{Exchange, GeneratedReward, ReviewDraft};
use ogr_agents::context::{ComponentTrajectory, StageRecord, Turn};
use ogr_agents::tasks::{Curriculum, TaskMetrics, TaskWeight};
use ogr_agents::{Part, Role};
use rusqlite::{params, Connection, OptionalExtension, TransactionBehavior};
use std::collections::BTreeMap;
use std::path::Path;
use std::sync::{Mutex, MutexGuard};

mod lifecycle;
pub use lifecycle::{Fault, StageStatus};

/// The schema version this code writes; older files are migrated on open.
pub const SCHEMA_VERSION: i64 = 3;

const MIGRATIONS: &[&str] = &[
    // v1
    r#"
    CREATE TABLE runs (
        id INTEGER PRIMARY KEY, name TEXT NOT NULL, scenario TEXT NOT NULL,
        seed INTEGER NOT NULL, config TEXT NOT NULL, started TEXT NOT NULL);
    CREATE TABLE stages (
        run_id INTEGER NOT NULL REFERENCES runs(id), stage INTEGER NOT NULL,
        reward_objective TEXT, curriculum_objective TEXT, chosen_branch INTEGER,
        started TEXT NOT NULL, PRIMARY KEY (run_id, stage));
    CREATE TABLE branches (
        run_id INTEGER NOT NULL REFERENCES runs(id), stage INTEGER NOT NULL, branch INTEGER NOT NULL,
        seed INTEGER NOT NULL, parent_stage INTEGER, parent_branch INTEGER, policy_path TEXT,
        PRIMARY KEY (run_id, stage, branch));
    CREATE TABLE agent_calls (
        id INTEGER PRIMARY KEY, run_id INTEGER NOT NULL REFERENCES runs(id),
        stage INTEGER NOT NULL, branch INTEGER NOT NULL, item INTEGER NOT NULL, attempt INTEGER NOT NULL,
        role TEXT NOT NULL, backend TEXT NOT NULL, system TEXT NOT NULL,
        prompt TEXT NOT NULL, messages TEXT NOT NULL, images INTEGER NOT NULL,
        image_refs TEXT NOT NULL, temperature REAL NOT NULL, seed INTEGER NOT NULL,
        response TEXT, error TEXT, problem TEXT, parsed TEXT,
        latency_ms REAL, prompt_tokens INTEGER, completion_tokens INTEGER, created TEXT NOT NULL);
    CREATE INDEX agent_calls_role ON agent_calls(run_id, role, stage);
    CREATE TABLE reward_scripts (
        run_id INTEGER NOT NULL REFERENCES runs(id), stage INTEGER NOT NULL, branch INTEGER NOT NULL,
        origin TEXT NOT NULL, hash TEXT NOT NULL, script TEXT NOT NULL, components TEXT NOT NULL,
        PRIMARY KEY (run_id, stage, branch));
    CREATE TABLE curricula (
        run_id INTEGER NOT NULL REFERENCES runs(id), stage INTEGER NOT NULL, branch INTEGER NOT NULL,
        seq INTEGER NOT NULL, tasks TEXT NOT NULL, PRIMARY KEY (run_id, stage, branch, seq));
    CREATE TABLE episodes (
        id INTEGER PRIMARY KEY, run_id INTEGER NOT NULL REFERENCES runs(id),
        stage INTEGER NOT NULL, branch INTEGER NOT NULL, episode INTEGER NOT NULL,
        task TEXT NOT NULL, outcome TEXT NOT NULL, return REAL NOT NULL, length INTEGER NOT NULL,
        components INTEGER NOT NULL);
    CREATE INDEX episodes_branch ON episodes(run_id, stage, branch);
    CREATE TABLE episode_components (
        episode_id INTEGER NOT NULL REFERENCES episodes(id), component TEXT NOT NULL, total REAL NOT NULL,
        PRIMARY KEY (episode_id, component));
    CREATE TABLE evaluations (
        id INTEGER PRIMARY KEY, run_id INTEGER NOT NULL REFERENCES runs(id),
        stage INTEGER NOT NULL, branch INTEGER NOT NULL, task TEXT NOT NULL, episodes INTEGER NOT NULL,
        success_rate REAL NOT NULL, collision_rate REAL NOT NULL, timeout_rate REAL NOT NULL,
        off_road_rate REAL NOT NULL, mean_return REAL NOT NULL, mean_score REAL);
    CREATE TABLE clips (
        id INTEGER PRIMARY KEY, run_id INTEGER NOT NULL REFERENCES runs(id),
        stage INTEGER NOT NULL, branch INTEGER NOT NULL, task TEXT NOT NULL, outcome TEXT NOT NULL,
        path TEXT NOT NULL, frames TEXT NOT NULL);
    CREATE TABLE review_requests (
        run_id INTEGER NOT NULL REFERENCES runs(id), stage INTEGER NOT NULL, branch INTEGER NOT NULL,
        variable TEXT NOT NULL, proposal TEXT NOT NULL, compute TEXT, origin TEXT NOT NULL,
        request_id TEXT, PRIMARY KEY (run_id, stage, branch, variable));
    "#,
    // v2: the stage loop's lifecycle (completed stages, failed branches, faults).
    r#"
    ALTER TABLE stages ADD COLUMN completed TEXT;
    ALTER TABLE stages ADD COLUMN choice_note TEXT;
    ALTER TABLE branches ADD COLUMN failure TEXT;
    CREATE TABLE faults (
        id INTEGER PRIMARY KEY, run_id INTEGER NOT NULL REFERENCES runs(id),
        stage INTEGER NOT NULL, branch INTEGER, kind TEXT NOT NULL, message TEXT NOT NULL,
        created TEXT NOT NULL);
    "#,
    // v3: target tests (one row per target task; branch NULL: the policy the stage
    // started from).
    r#"
    CREATE TABLE target_tests (
        id INTEGER PRIMARY KEY, run_id INTEGER NOT NULL REFERENCES runs(id),
        stage INTEGER NOT NULL, branch INTEGER, task TEXT NOT NULL, episodes INTEGER NOT NULL,
        success_rate REAL NOT NULL, collision_rate REAL NOT NULL, timeout_rate REAL NOT NULL,
        off_road_rate REAL NOT NULL);
    "#,
];

/// The schema's migrations, oldest first (for tests that build an older file).
#[cfg(test)]
pub(crate) fn migrations() -> &'static [&'static str] {
    MIGRATIONS
}

/// A memory store failure.
#[derive(Debug, thiserror::Error)]
pub enum MemoryError {
    /// SQLite reported an error.
    #[error("memory {path}: {source}")]
    Sqlite {
        /// The database file.
        path: String,
        /// SQLite's error.
        #[source]
        source: rusqlite::Error,
    },
    /// The file was written by a newer version.
    #[error("memory {path}: schema version {found} is newer than this build's {SCHEMA_VERSION}")]
    TooNew {
        /// The database file.
        path: String,
        /// Its version.
        found: i64,
    },
    /// A stored JSON column does not parse.
    #[error("memory {path}: corrupt {what}: {message}")]
    Corrupt {
        /// The database file.
        path: String,
        /// The column.
        what: &'static str,
        /// The parse error.
        message: String,
    },
}

/// A run's id.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct RunId(pub i64);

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

/// A stored test clip.
#[derive(Debug, Clone, PartialEq)]
pub struct ClipRecord {
    /// Stage.
    pub stage: u32,
    /// Branch.
    pub branch: u32,
    /// Task tested.
    pub task: String,
    /// Outcome.
    pub outcome: String,
    /// The clip file (e.g. a GIF).
    pub path: String,
    /// Sampled frame files (PNGs) for the agents.
    pub frames: Vec<String>,
}

/// A review request a generator raised, as the memory keeps it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ReviewRow {
    /// Stage.
    pub stage: u32,
    /// Branch.
    pub branch: u32,
    /// The variable asked for.
    pub variable: String,
    /// The review store's request id, once filed.
    pub request_id: Option<String>,
}

/// The memory store.
pub struct Memory {
    conn: Mutex<Connection>,
    path: String,
}

impl std::fmt::Debug for Memory {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Memory")
            .field("path", &self.path)
            .finish_non_exhaustive()
    }
}

fn now() -> String {
    ogr_sandbox::review::utc_now()
}

impl Memory {
    /// Opens (creating if needed) the store at `path`, in WAL mode, migrating it to
    /// [`SCHEMA_VERSION`].
    pub fn open(path: &Path) -> Result<Self, MemoryError> {
        let p = path.display().to_string();
        let sql = |source| MemoryError::Sqlite {
            path: p.clone(),
            source,
        };
        let mut conn = Connection::open(path).map_err(sql)?;
        conn.busy_timeout(std::time::Duration::from_secs(5))
            .map_err(sql)?;
        conn.pragma_update(None, "journal_mode", "WAL")
            .map_err(sql)?;
        conn.pragma_update(None, "synchronous", "NORMAL")
            .map_err(sql)?;
        conn.pragma_update(None, "foreign_keys", true)
            .map_err(sql)?;
        // One IMMEDIATE transaction takes the write lock before reading the version, so
        // two processes opening a new file at once do not both migrate it.
        let tx = conn
            .transaction_with_behavior(TransactionBehavior::Immediate)
            .map_err(sql)?;
        let version: i64 = tx
            .query_row("PRAGMA user_version", [], |r| r.get(0))
            .map_err(sql)?;
        if version > SCHEMA_VERSION {
            return Err(MemoryError::TooNew {
                path: p,
                found: version,
            });
        }
        for (i, m) in MIGRATIONS.iter().enumerate().skip(version as usize) {
            tx.execute_batch(m).map_err(sql)?;
            tx.pragma_update(None, "user_version", (i + 1) as i64)
                .map_err(sql)?;
        }
        tx.commit().map_err(sql)?;
        Ok(Self {
            conn: Mutex::new(conn),
            path: p,
        })
    }

    /// The file's path.
    pub fn path(&self) -> &str {
        &self.path
    }

    fn conn(&self) -> MutexGuard<'_, Connection> {
        self.conn.lock().unwrap_or_else(|e| e.into_inner())
    }

    fn err(&self, source: rusqlite::Error) -> MemoryError {
        MemoryError::Sqlite {
            path: self.path.clone(),
            source,
        }
    }

    fn corrupt(&self, what: &'static str, e: serde_json::Error) -> MemoryError {
        MemoryError::Corrupt {
            path: self.path.clone(),
            what,
            message: e.to_string(),
        }
    }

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
        let c = self.conn();
        let mut st = c
            .prepare("SELECT id, name, scenario FROM runs ORDER BY id")
            .map_err(|e| self.err(e))?;
        let rows = st
            .query_map([], |r| Ok((RunId(r.get(0)?), r.get(1)?, r.get(2)?)))
            .map_err(|e| self.err(e))?
            .collect::<Result<Vec<_>, _>>()
            .map_err(|e| self.err(e))?;
        Ok(rows)
    }

    /// Records a stage's plan (creating the stage row on first use).
    pub fn record_plan(
        &self,
        run: RunId,
        stage: u32,
        reward_objective: &str,
        curriculum_objective: &str,
    ) -> Result<(), MemoryError> {
        self.conn()
            .execute(
                "INSERT INTO stages (run_id, stage, reward_objective, curriculum_objective, started) VALUES (?1, ?2, ?3, ?4, ?5)
                 ON CONFLICT(run_id, stage) DO UPDATE SET reward_objective = excluded.reward_objective, curriculum_objective = excluded.curriculum_objective",
                params![run.0, stage, reward_objective, curriculum_objective, now()],
            )
            .map_err(|e| self.err(e))?;
        Ok(())
    }

    /// Records the reflection agent's choice for a stage.
    pub fn record_choice(&self, run: RunId, stage: u32, branch: u32) -> Result<(), MemoryError> {
        self.conn()
            .execute(
                "INSERT INTO stages (run_id, stage, chosen_branch, started) VALUES (?1, ?2, ?3, ?4)
                 ON CONFLICT(run_id, stage) DO UPDATE SET chosen_branch = excluded.chosen_branch",
                params![run.0, stage, branch, now()],
            )
            .map_err(|e| self.err(e))?;
        Ok(())
    }

    /// Records a branch: its sampling seed, the branch it starts from, and (once
    /// trained) its policy checkpoint.
    pub fn record_branch(
        &self,
        run: RunId,
        stage: u32,
        branch: u32,
        seed: u64,
        parent: Option<(u32, u32)>,
        policy_path: Option<&str>,
    ) -> Result<(), MemoryError> {
        self.conn()
            .execute(
                "INSERT INTO branches (run_id, stage, branch, seed, parent_stage, parent_branch, policy_path) VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7)
                 ON CONFLICT(run_id, stage, branch) DO UPDATE SET seed = excluded.seed, parent_stage = excluded.parent_stage,
                   parent_branch = excluded.parent_branch, policy_path = COALESCE(excluded.policy_path, policy_path)",
                params![run.0, stage, branch, seed as i64, parent.map(|p| p.0), parent.map(|p| p.1), policy_path],
            )
            .map_err(|e| self.err(e))?;
        Ok(())
    }

    /// A branch's policy checkpoint path, when recorded.
    pub fn policy_path(
        &self,
        run: RunId,
        stage: u32,
        branch: u32,
    ) -> Result<Option<String>, MemoryError> {
        self.branch_text(run, stage, branch, "policy_path")
    }

    /// One nullable text column of a branch's row (None when the row or value is absent).
    fn branch_text(
        &self,
        run: RunId,
        stage: u32,
        branch: u32,
        column: &'static str,
    ) -> Result<Option<String>, MemoryError> {
        Ok(self
            .conn()
            .query_row(
                &format!("SELECT {column} FROM branches WHERE run_id = ?1 AND stage = ?2 AND branch = ?3"),
                params![run.0, stage, branch],
                |r| r.get::<_, Option<String>>(0),
            )
            .optional()
            .map_err(|e| self.err(e))?
            .flatten())
    }

    /// Records one agent call: the rendered prompt, images (as references: `image_refs`
    /// names the frame files shown, in order), the reply or error, the parsed output,
    /// latency and tokens. Returns the call's row id.
    pub fn record_call(
        &self,
        run: RunId,
        exchange: &Exchange,
        parsed: Option<&serde_json::Value>,
        image_refs: &[String],
    ) -> Result<i64, MemoryError> {
        let req = &exchange.request;
        let messages: Vec<serde_json::Value> = req
            .messages
            .iter()
            .map(|m| {
                let parts: Vec<serde_json::Value> = m
                    .parts
                    .iter()
                    .map(|p| match p {
                        Part::Text(t) => serde_json::json!({"text": t}),
                        Part::Png(b) => serde_json::json!({"png_bytes": b.len()}),
                    })
                    .collect();
                serde_json::json!({"role": m.role, "parts": parts})
            })
            .collect();
        let (response, error, latency, pt, ct) = match &exchange.reply {
            Ok(r) => (
                Some(r.text.clone()),
                None,
                Some(r.latency.as_secs_f64() * 1000.0),
                r.usage.prompt_tokens.map(|x| x as i64),
                r.usage.completion_tokens.map(|x| x as i64),
            ),
            Err(e) => (None, Some(e.to_string()), None, None, None),
        };
        let c = self.conn();
        c.execute(
            "INSERT INTO agent_calls (run_id, stage, branch, item, attempt, role, backend, system, prompt, messages, images, image_refs,
                 temperature, seed, response, error, problem, parsed, latency_ms, prompt_tokens, completion_tokens, created)
             VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8, ?9, ?10, ?11, ?12, ?13, ?14, ?15, ?16, ?17, ?18, ?19, ?20, ?21, ?22)",
            params![
                run.0,
                req.key.stage,
                req.key.branch,
                req.key.item,
                req.key.attempt,
                req.role.name(),
                exchange.backend,
                req.system,
                req.last_user_text(),
                serde_json::Value::Array(messages).to_string(),
                req.image_count() as i64,
                serde_json::to_string(image_refs).unwrap_or_default(),
                req.sampling.temperature,
                req.sampling.seed as i64,
                response,
                error,
                exchange.problem,
                parsed.map(|v| v.to_string()),
                latency,
                pt,
                ct,
                now()
            ],
        )
        .map_err(|e| self.err(e))?;
        Ok(c.last_insert_rowid())
    }

    /// Records every exchange of an answer or error; `parsed` goes with the last.
    pub fn record_exchanges(
        &self,
        run: RunId,
        exchanges: &[Exchange],
        parsed: Option<&serde_json::Value>,
    ) -> Result<(), MemoryError> {
        for (i, x) in exchanges.iter().enumerate() {
            let last = i + 1 == exchanges.len();
            self.record_call(
                run,
                x,
                if last && x.problem.is_none() {
                    parsed
                } else {
                    None
                },
                &[],
            )?;
        }
        Ok(())
    }

    /// Records a branch's reward script.
    pub fn record_reward(
        &self,
        run: RunId,
        stage: u32,
        branch: u32,
        reward: &GeneratedReward,
    ) -> Result<(), MemoryError> {
        self.conn()
            .execute(
                "INSERT OR REPLACE INTO reward_scripts (run_id, stage, branch, origin, hash, script, components) VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7)",
                params![run.0, stage, branch, reward.origin, reward.hash, reward.script, serde_json::to_string(&reward.components).unwrap_or_default()],
            )
            .map_err(|e| self.err(e))?;
        Ok(())
    }

    /// The reward script of a branch.
    pub fn reward_script(
        &self,
        run: RunId,
        stage: u32,
        branch: u32,
    ) -> Result<Option<String>, MemoryError> {
        self.conn()
            .query_row(
                "SELECT script FROM reward_scripts WHERE run_id = ?1 AND stage = ?2 AND branch = ?3",
                params![run.0, stage, branch],
                |r| r.get(0),
            )
            .optional()
            .map_err(|e| self.err(e))
    }

    /// The reward components of a branch's script.
    pub fn reward_components(
        &self,
        run: RunId,
        stage: u32,
        branch: u32,
    ) -> Result<Vec<String>, MemoryError> {
        let text: Option<String> = self
            .conn()
            .query_row(
                "SELECT components FROM reward_scripts WHERE run_id = ?1 AND stage = ?2 AND branch = ?3",
                params![run.0, stage, branch],
                |r| r.get(0),
            )
            .optional()
            .map_err(|e| self.err(e))?;
        match text {
            None => Ok(Vec::new()),
            Some(t) => serde_json::from_str(&t).map_err(|e| self.corrupt("reward components", e)),
        }
    }

    /// Records the `seq`-th curriculum of a branch (regenerated every
    /// `curriculum_every` episodes).
    pub fn record_curriculum(
        &self,
        run: RunId,
        stage: u32,
        branch: u32,
        seq: u32,
        curriculum: &Curriculum,
    ) -> Result<(), MemoryError> {
        self.conn()
            .execute(
                "INSERT OR REPLACE INTO curricula (run_id, stage, branch, seq, tasks) VALUES (?1, ?2, ?3, ?4, ?5)",
                params![run.0, stage, branch, seq, serde_json::to_string(&curriculum.tasks).unwrap_or_default()],
            )
            .map_err(|e| self.err(e))?;
        Ok(())
    }

    /// The latest curriculum of a branch (empty if none).
    pub fn curriculum(
        &self,
        run: RunId,
        stage: u32,
        branch: u32,
    ) -> Result<Vec<TaskWeight>, MemoryError> {
        let text: Option<String> = self
            .conn()
            .query_row(
                "SELECT tasks FROM curricula WHERE run_id = ?1 AND stage = ?2 AND branch = ?3 ORDER BY seq DESC LIMIT 1",
                params![run.0, stage, branch],
                |r| r.get(0),
            )
            .optional()
            .map_err(|e| self.err(e))?;
        match text {
            None => Ok(Vec::new()),
            Some(t) => serde_json::from_str(&t).map_err(|e| self.corrupt("curriculum", e)),
        }
    }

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

    /// SR / CR / TOR per task over a branch's training episodes (the last `last_n`, or
    /// all when `None`), tasks in first-seen order.
    pub fn task_metrics(
        &self,
        run: RunId,
        stage: u32,
        branch: u32,
        last_n: Option<u32>,
    ) -> Result<Vec<TaskMetrics>, MemoryError> {
        let c = self.conn();
        let mut st = c
            .prepare(
                "SELECT task, outcome, return FROM (SELECT id, task, outcome, return FROM episodes
                   WHERE run_id = ?1 AND stage = ?2 AND branch = ?3 ORDER BY id DESC LIMIT ?4) ORDER BY id",
            )
            .map_err(|e| self.err(e))?;
        let rows = st
            .query_map(
                params![run.0, stage, branch, last_n.map_or(-1, i64::from)],
                |r| {
                    Ok((
                        r.get::<_, String>(0)?,
                        r.get::<_, String>(1)?,
                        r.get::<_, f64>(2)?,
                    ))
                },
            )
            .map_err(|e| self.err(e))?
            .collect::<Result<Vec<_>, _>>()
            .map_err(|e| self.err(e))?;
        let mut order: Vec<String> = Vec::new();
        let mut acc: BTreeMap<String, [f64; 6]> = BTreeMap::new();
        for (task, outcome, ret) in rows {
            if !acc.contains_key(&task) {
                order.push(task.clone());
            }
            let a = acc.entry(task).or_default();
            a[0] += 1.0;
            match outcome.as_str() {
                "success" => a[1] += 1.0,
                "collision" => a[2] += 1.0,
                "timeout" => a[3] += 1.0,
                "off_road" => a[4] += 1.0,
                _ => {}
            }
            a[5] += ret;
        }
        Ok(order
            .into_iter()
            .map(|t| {
                let a = acc[&t];
                TaskMetrics {
                    task: t,
                    episodes: a[0] as u32,
                    success_rate: a[1] / a[0],
                    collision_rate: a[2] / a[0],
                    timeout_rate: a[3] / a[0],
                    off_road_rate: a[4] / a[0],
                    mean_return: a[5] / a[0],
                }
            })
            .collect())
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
        let c = self.conn();
        let mut st = c
            .prepare(
                "SELECT e.id, ec.component, ec.total FROM episode_components ec JOIN
                   (SELECT id FROM episodes WHERE run_id = ?1 AND stage = ?2 AND branch = ?3 ORDER BY id DESC LIMIT ?4) e
                   ON ec.episode_id = e.id ORDER BY e.id, ec.rowid",
            )
            .map_err(|e| self.err(e))?;
        let rows = st
            .query_map(params![run.0, stage, branch, last_n], |r| {
                Ok((
                    r.get::<_, i64>(0)?,
                    r.get::<_, String>(1)?,
                    r.get::<_, f64>(2)?,
                ))
            })
            .map_err(|e| self.err(e))?
            .collect::<Result<Vec<_>, _>>()
            .map_err(|e| self.err(e))?;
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

    /// Records a branch's in-training test result.
    pub fn record_evaluation(
        &self,
        run: RunId,
        stage: u32,
        branch: u32,
        m: &TaskMetrics,
        mean_score: Option<f64>,
    ) -> Result<(), MemoryError> {
        self.conn()
            .execute(
                "INSERT INTO evaluations (run_id, stage, branch, task, episodes, success_rate, collision_rate, timeout_rate, off_road_rate, mean_return, mean_score)
                 VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8, ?9, ?10, ?11)",
                params![run.0, stage, branch, m.task, m.episodes, m.success_rate, m.collision_rate, m.timeout_rate, m.off_road_rate, m.mean_return, mean_score],
            )
            .map_err(|e| self.err(e))?;
        Ok(())
    }

    /// Records a target test, one row per task: of `branch`, or with `None` of the
    /// policy stage `stage` started from.
    pub fn record_target_test(
        &self,
        run: RunId,
        stage: u32,
        branch: Option<u32>,
        rows: &[TaskMetrics],
    ) -> Result<(), MemoryError> {
        let mut c = self.conn();
        let tx = c.transaction().map_err(|e| self.err(e))?;
        for m in rows {
            tx.execute(
                "INSERT INTO target_tests (run_id, stage, branch, task, episodes, success_rate, collision_rate, timeout_rate, off_road_rate)
                 VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8, ?9)",
                params![run.0, stage, branch, m.task, m.episodes, m.success_rate, m.collision_rate, m.timeout_rate, m.off_road_rate],
            )
            .map_err(|e| self.err(e))?;
        }
        tx.commit().map_err(|e| self.err(e))
    }

    /// The target test of `branch` at `stage` (with `None`: of the policy the stage
    /// started from), one row per task in the order recorded; empty when none was run.
    pub fn target_test(
        &self,
        run: RunId,
        stage: u32,
        branch: Option<u32>,
    ) -> Result<Vec<TaskMetrics>, MemoryError> {
        let c = self.conn();
        let mut st = c
            .prepare(
                "SELECT task, episodes, success_rate, collision_rate, timeout_rate, off_road_rate
                 FROM target_tests WHERE run_id = ?1 AND stage = ?2 AND branch IS ?3 ORDER BY id",
            )
            .map_err(|e| self.err(e))?;
        let rows = st
            .query_map(params![run.0, stage, branch], |r| {
                Ok(TaskMetrics {
                    task: r.get(0)?,
                    episodes: r.get(1)?,
                    success_rate: r.get(2)?,
                    collision_rate: r.get(3)?,
                    timeout_rate: r.get(4)?,
                    off_road_rate: r.get(5)?,
                    mean_return: 0.0,
                })
            })
            .map_err(|e| self.err(e))?
            .collect::<Result<Vec<_>, _>>()
            .map_err(|e| self.err(e))?;
        Ok(rows)
    }

    /// A branch's test results (latest last) with their mean scores.
    pub fn evaluations(
        &self,
        run: RunId,
        stage: u32,
        branch: u32,
    ) -> Result<Vec<(TaskMetrics, Option<f64>)>, MemoryError> {
        let c = self.conn();
        let mut st = c
            .prepare(
                "SELECT task, episodes, success_rate, collision_rate, timeout_rate, off_road_rate, mean_return, mean_score
                 FROM evaluations WHERE run_id = ?1 AND stage = ?2 AND branch = ?3 ORDER BY id",
            )
            .map_err(|e| self.err(e))?;
        let rows = st
            .query_map(params![run.0, stage, branch], |r| {
                Ok((
                    TaskMetrics {
                        task: r.get(0)?,
                        episodes: r.get(1)?,
                        success_rate: r.get(2)?,
                        collision_rate: r.get(3)?,
                        timeout_rate: r.get(4)?,
                        off_road_rate: r.get(5)?,
                        mean_return: r.get(6)?,
                    },
                    r.get(7)?,
                ))
            })
            .map_err(|e| self.err(e))?
            .collect::<Result<Vec<_>, _>>()
            .map_err(|e| self.err(e))?;
        Ok(rows)
    }

    /// Records a test clip.
    pub fn record_clip(&self, run: RunId, clip: &ClipRecord) -> Result<(), MemoryError> {
        self.conn()
            .execute(
                "INSERT INTO clips (run_id, stage, branch, task, outcome, path, frames) VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7)",
                params![run.0, clip.stage, clip.branch, clip.task, clip.outcome, clip.path, serde_json::to_string(&clip.frames).unwrap_or_default()],
            )
            .map_err(|e| self.err(e))?;
        Ok(())
    }

    /// A branch's clips, in recording order.
    pub fn clips(
        &self,
        run: RunId,
        stage: u32,
        branch: u32,
    ) -> Result<Vec<ClipRecord>, MemoryError> {
        let c = self.conn();
        let mut st = c
            .prepare("SELECT task, outcome, path, frames FROM clips WHERE run_id = ?1 AND stage = ?2 AND branch = ?3 ORDER BY id")
            .map_err(|e| self.err(e))?;
        let rows = st
            .query_map(params![run.0, stage, branch], |r| {
                Ok((
                    r.get::<_, String>(0)?,
                    r.get::<_, String>(1)?,
                    r.get::<_, String>(2)?,
                    r.get::<_, String>(3)?,
                ))
            })
            .map_err(|e| self.err(e))?
            .collect::<Result<Vec<_>, _>>()
            .map_err(|e| self.err(e))?;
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

    /// Records a review request a generator raised (`request_id` once filed in the
    /// review store).
    pub fn record_review(
        &self,
        run: RunId,
        stage: u32,
        branch: u32,
        draft: &ReviewDraft,
        request_id: Option<&str>,
    ) -> Result<(), MemoryError> {
        self.conn()
            .execute(
                "INSERT OR REPLACE INTO review_requests (run_id, stage, branch, variable, proposal, compute, origin, request_id)
                 VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8)",
                params![
                    run.0,
                    stage,
                    branch,
                    draft.variable,
                    serde_json::to_string(&draft.proposal).unwrap_or_default(),
                    draft.compute,
                    draft.origin,
                    request_id
                ],
            )
            .map_err(|e| self.err(e))?;
        Ok(())
    }

    /// The variables asked for in a run, by stage, branch and name.
    pub fn reviews(&self, run: RunId) -> Result<Vec<ReviewRow>, MemoryError> {
        let c = self.conn();
        let mut st = c
            .prepare("SELECT stage, branch, variable, request_id FROM review_requests WHERE run_id = ?1 ORDER BY stage, branch, variable")
            .map_err(|e| self.err(e))?;
        let rows = st
            .query_map(params![run.0], |r| {
                Ok(ReviewRow {
                    stage: r.get(0)?,
                    branch: r.get(1)?,
                    variable: r.get(2)?,
                    request_id: r.get(3)?,
                })
            })
            .map_err(|e| self.err(e))?
            .collect::<Result<Vec<_>, _>>()
            .map_err(|e| self.err(e))?;
        Ok(rows)
    }

    /// The previous round's dialogue of `role`: the calls of the latest stage before
    /// `stage` on `branch`, as (prompt, reply) turns in order (failed calls left out).
    pub fn previous_dialogue(
        &self,
        run: RunId,
        role: Role,
        stage: u32,
        branch: u32,
    ) -> Result<Vec<Turn>, MemoryError> {
        let c = self.conn();
        let prev: Option<u32> = c
            .query_row(
                "SELECT MAX(stage) FROM agent_calls WHERE run_id = ?1 AND role = ?2 AND stage < ?3 AND branch = ?4",
                params![run.0, role.name(), stage, branch],
                |r| r.get(0),
            )
            .map_err(|e| self.err(e))?;
        let Some(prev) = prev else {
            return Ok(Vec::new());
        };
        let mut st = c
            .prepare(
                "SELECT prompt, response FROM agent_calls WHERE run_id = ?1 AND role = ?2 AND stage = ?3 AND branch = ?4
                   AND response IS NOT NULL ORDER BY id",
            )
            .map_err(|e| self.err(e))?;
        let rows = st
            .query_map(params![run.0, role.name(), prev, branch], |r| {
                Ok(Turn {
                    prompt: r.get(0)?,
                    reply: r.get(1)?,
                })
            })
            .map_err(|e| self.err(e))?
            .collect::<Result<Vec<_>, _>>()
            .map_err(|e| self.err(e))?;
        Ok(rows)
    }

    /// Number of agent calls recorded in a run for `role`.
    pub fn call_count(&self, run: RunId, role: Role) -> Result<u32, MemoryError> {
        self.conn()
            .query_row(
                "SELECT COUNT(*) FROM agent_calls WHERE run_id = ?1 AND role = ?2",
                params![run.0, role.name()],
                |r| r.get(0),
            )
            .map_err(|e| self.err(e))
    }

    /// The stage history for the orchestrator: each stage's plan, chosen branch, its
    /// curriculum, test metrics and mean score.
    pub fn stage_history(&self, run: RunId) -> Result<Vec<StageRecord>, MemoryError> {
        type StageRow = (u32, Option<String>, Option<String>, Option<u32>);
        let stages: Vec<StageRow> = {
            let c = self.conn();
            let mut st = c
                .prepare("SELECT stage, reward_objective, curriculum_objective, chosen_branch FROM stages WHERE run_id = ?1 ORDER BY stage")
                .map_err(|e| self.err(e))?;
            let rows = st
                .query_map(params![run.0], |r| {
                    Ok((r.get(0)?, r.get(1)?, r.get(2)?, r.get(3)?))
                })
                .map_err(|e| self.err(e))?
                .collect::<Result<Vec<_>, _>>()
                .map_err(|e| self.err(e))?;
            rows
        };
        let mut out = Vec::new();
        for (stage, ro, co, chosen) in stages {
            let (curriculum, evals, target) = match chosen {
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
                reward_objective: ro.unwrap_or_default(),
                curriculum_objective: co.unwrap_or_default(),
                curriculum,
                metrics: evals.into_iter().map(|(m, _)| m).chain(target).collect(),
                mean_score,
            });
        }
        Ok(out)
    }

    /// `PRAGMA integrity_check` plus the engine's own invariant (every episode has all
    /// its component rows). Returns the problems found (empty when consistent).
    pub fn check_consistency(&self) -> Result<Vec<String>, MemoryError> {
        let c = self.conn();
        let integrity: String = c
            .query_row("PRAGMA integrity_check", [], |r| r.get(0))
            .map_err(|e| self.err(e))?;
        let mut problems = Vec::new();
        if integrity != "ok" {
            problems.push(integrity);
        }
        let bad: i64 = c
            .query_row(
                "SELECT COUNT(*) FROM episodes e WHERE e.components != (SELECT COUNT(*) FROM episode_components ec WHERE ec.episode_id = e.id)",
                [],
                |r| r.get(0),
            )
            .map_err(|e| self.err(e))?;
        if bad > 0 {
            problems.push(format!("{bad} episode(s) lack component rows"));
        }
        Ok(problems)
    }
}

//! The memory module (paper IV-B): every prompt, reply, parsed artefact, episode
//! summary, metric, clip path and review request of a run, in one SQLite file, written
//! as it happens (WAL mode, one transaction per write), and the queries the context
//! builders use to fill the next prompts.
//!
//! One file per group of tables: `schema` (the migrations), `runs` (runs and stages),
//! `branches`, `calls` (agent calls), `rewards`, `curricula`, `episodes` (episodes and
//! their component sums), `evaluations` (branch tests and target tests), `clips`,
//! `reviews`, and `lifecycle` (completed stages, failed branches, faults, discarding a
//! half-done stage).
//!
//! A file left by a process killed mid-write opens consistent: SQLite's journal rolls
//! back the half-done transaction, so an episode is either there with all of its
//! component sums or not there at all.

use ogr_agents::tasks::Scope;
use rusqlite::types::FromSql;
use rusqlite::{params, Connection, OptionalExtension, Params, Row, TransactionBehavior};
use serde::de::DeserializeOwned;
use std::path::Path;
use std::sync::{Mutex, MutexGuard};

mod branches;
mod calls;
mod clips;
mod curricula;
mod episodes;
mod evaluations;
mod import;
mod lifecycle;
mod reviews;
mod rewards;
mod runs;
mod schema;

pub use calls::CallSize;
pub use clips::ClipRecord;
pub use episodes::EpisodeSummary;
pub use lifecycle::{Fault, StageStatus};
pub use reviews::ReviewRow;
#[cfg(test)]
pub(crate) use schema::migrations;
pub use schema::SCHEMA_VERSION;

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

/// A branch of a run: its stage and its index within the stage.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct BranchId {
    /// Stage (1-based).
    pub stage: u32,
    /// Branch index within the stage.
    pub branch: u32,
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

/// Column `i` of `r`, a text written by `T`'s `Display`, read back with its `FromStr`
/// (a text it refuses is a conversion error naming the column).
fn parsed_at<T>(r: &Row<'_>, i: usize) -> rusqlite::Result<T>
where
    T: std::str::FromStr,
    T::Err: std::error::Error + Send + Sync + 'static,
{
    r.get::<_, String>(i)?.parse().map_err(|e: T::Err| {
        rusqlite::Error::FromSqlConversionFailure(i, rusqlite::types::Type::Text, Box::new(e))
    })
}

/// Column `i` of `r` read as a [`Scope`] (what a metrics row counts).
fn scope_at(r: &Row<'_>, i: usize) -> rusqlite::Result<Scope> {
    parsed_at(r, i)
}

/// Column `i` of `r` read as an outcome (`Outcome::name`).
fn outcome_at(r: &Row<'_>, i: usize) -> rusqlite::Result<ogr_sim::Outcome> {
    let name = r.get::<_, String>(i)?;
    ogr_sim::Outcome::from_name(&name).ok_or_else(|| {
        rusqlite::Error::FromSqlConversionFailure(
            i,
            rusqlite::types::Type::Text,
            format!("unknown outcome `{name}`").into(),
        )
    })
}

fn now() -> String {
    ogr_sandbox::utc::utc_now()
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
        for (i, m) in schema::MIGRATIONS.iter().enumerate().skip(version as usize) {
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

    /// Runs one write statement.
    fn execute(&self, sql: &str, params: impl Params) -> Result<(), MemoryError> {
        self.conn().execute(sql, params).map_err(|e| self.err(e))?;
        Ok(())
    }

    /// Every row of a query, each read by `map`.
    fn rows<T>(
        &self,
        sql: &str,
        params: impl Params,
        map: impl FnMut(&Row<'_>) -> rusqlite::Result<T>,
    ) -> Result<Vec<T>, MemoryError> {
        let c = self.conn();
        let mut st = c.prepare(sql).map_err(|e| self.err(e))?;
        let rows = st
            .query_map(params, map)
            .map_err(|e| self.err(e))?
            .collect::<Result<Vec<_>, _>>()
            .map_err(|e| self.err(e));
        rows
    }

    /// The one value of `sql` (a `SELECT` of one column whose `WHERE` is `run_id = ?1
    /// AND stage = ?2 AND branch = ?3`) for `branch`; None when no row matches.
    fn branch_value<T: FromSql>(
        &self,
        run: RunId,
        branch: BranchId,
        sql: &str,
    ) -> Result<Option<T>, MemoryError> {
        self.conn()
            .query_row(sql, params![run.0, branch.stage, branch.branch], |r| {
                r.get(0)
            })
            .optional()
            .map_err(|e| self.err(e))
    }

    /// The JSON column `sql` selects for `branch` (as [`Memory::branch_value`]),
    /// decoded; the empty value when no row matches (`what` names the column when it
    /// does not decode).
    fn branch_json<T: DeserializeOwned + Default>(
        &self,
        run: RunId,
        branch: BranchId,
        sql: &str,
        what: &'static str,
    ) -> Result<T, MemoryError> {
        match self.branch_value::<String>(run, branch, sql)? {
            None => Ok(T::default()),
            Some(t) => serde_json::from_str(&t).map_err(|e| self.corrupt(what, e)),
        }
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

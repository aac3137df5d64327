//! Importing a branch job's memory: a job (`branch::job`) writes what it records
//! (episodes with their component sums, agent calls, regenerated curricula, faults)
//! into a memory file of its own; the stage loop copies those rows into the run's
//! memory, row for row in the job's order, under the run's id.

use super::{Memory, MemoryError, RunId};
use rusqlite::params;
use std::path::Path;

/// The tables a branch job writes besides `episodes` and `episode_components` (every
/// column but `id` and `run_id` is copied as it is).
const COPIED: [&str; 3] = ["agent_calls", "curricula", "faults"];

impl Memory {
    /// Copies every row a branch job recorded in the memory file `job` into `run`;
    /// returns the number of episodes copied. One transaction: all or nothing.
    pub fn import_branch(&self, run: RunId, job: &Path) -> Result<u32, MemoryError> {
        // The job's file is opened (and migrated) as a memory first, so a file of
        // another schema version is refused before anything is copied.
        drop(Memory::open(job)?);
        let mut c = self.conn();
        c.execute(
            "ATTACH DATABASE ?1 AS job",
            params![job.display().to_string()],
        )
        .map_err(|e| self.err(e))?;
        let copied = (|| {
            let tx = c.transaction()?;
            let mut episodes = 0;
            {
                let mut read = tx.prepare(
                    "SELECT id, stage, branch, episode, task, outcome, return, length, components FROM job.episodes ORDER BY id",
                )?;
                let mut write = tx.prepare(
                    "INSERT INTO episodes (run_id, stage, branch, episode, task, outcome, return, length, components) VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8, ?9)",
                )?;
                let mut comps = tx.prepare(
                    "INSERT INTO episode_components (episode_id, component, total) SELECT ?1, component, total FROM job.episode_components WHERE episode_id = ?2 ORDER BY rowid",
                )?;
                let mut rows = read.query([])?;
                while let Some(r) = rows.next()? {
                    let old: i64 = r.get(0)?;
                    write.execute(params![
                        run.0,
                        r.get::<_, i64>(1)?,
                        r.get::<_, i64>(2)?,
                        r.get::<_, i64>(3)?,
                        r.get::<_, String>(4)?,
                        r.get::<_, String>(5)?,
                        r.get::<_, f64>(6)?,
                        r.get::<_, i64>(7)?,
                        r.get::<_, i64>(8)?,
                    ])?;
                    comps.execute(params![tx.last_insert_rowid(), old])?;
                    episodes += 1;
                }
            }
            for table in COPIED {
                let columns: Vec<String> = {
                    let mut st = tx.prepare(&format!("PRAGMA main.table_info({table})"))?;
                    let names = st.query_map([], |r| r.get::<_, String>(1))?;
                    names
                        .filter(|n| !matches!(n.as_deref(), Ok("id" | "run_id")))
                        .collect::<Result<_, _>>()?
                };
                let list = columns.join(", ");
                let order = if table == "curricula" { "rowid" } else { "id" };
                tx.execute(
                    &format!("INSERT INTO main.{table} (run_id, {list}) SELECT ?1, {list} FROM job.{table} ORDER BY {order}"),
                    params![run.0],
                )?;
            }
            tx.commit()?;
            Ok(episodes)
        })();
        let detached = c.execute("DETACH DATABASE job", []);
        let episodes = copied.map_err(|e| self.err(e))?;
        detached.map_err(|e| self.err(e))?;
        Ok(episodes)
    }
}

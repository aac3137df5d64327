//! Tasks as the agents and the loop both speak of them: a task's sampling weight, a
//! curriculum of such weights (what the curriculum generator writes and the training
//! environment draws from), and the success / collision / timeout rates on one task
//! (what the tests measure and the analysts read).

use ogr_sim::scenario::Density;
use ogr_sim::Task;
use serde::{Deserialize, Serialize};

/// A task and its sampling weight in a curriculum.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TaskWeight {
    /// The task; written as its name, `density/second` (`high/mode2`).
    #[serde(with = "task_name")]
    pub task: Task,
    /// Weight (normalised to sum 1 by the parser).
    pub weight: f64,
}

/// A validated curriculum: task weights over t_ij, normalised to sum 1.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Curriculum {
    /// Tasks and weights, in the order given, weights summing to 1.
    pub tasks: Vec<TaskWeight>,
}

impl Curriculum {
    /// The tasks as simulator values with their weights.
    pub fn weighted_tasks(&self) -> Vec<(Task, f64)> {
        self.tasks.iter().map(|tw| (tw.task, tw.weight)).collect()
    }

    /// The hardest task with positive weight (density first, then second level): the
    /// in-training test runs on it.
    pub fn hardest(&self) -> Option<Task> {
        self.weighted_tasks()
            .into_iter()
            .filter(|(_, w)| *w > 0.0)
            .map(|(t, _)| t)
            .max_by_key(|t| (t.density.index(), t.mode.index()))
    }

    /// The task for a uniform draw `u` in [0, 1) (inverse CDF over the weights).
    pub fn pick(&self, u: f64) -> Option<Task> {
        let tasks = self.weighted_tasks();
        let mut acc = 0.0;
        for (t, w) in &tasks {
            acc += w;
            if u < acc {
                return Some(*t);
            }
        }
        tasks.last().map(|(t, _)| *t)
    }
}

/// What a row of metrics counts: one task, every task of a density, a branch's whole
/// target test, or nothing yet. Written as its name: `high/mode2`, `high`, `target`,
/// and the empty string for a branch that played no test.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub enum Scope {
    /// One task.
    Task(Task),
    /// Every task of one density (a row of an evaluation table).
    Density(Density),
    /// A branch's target test, pooled over its tasks.
    Target,
    /// No test was played (a branch that failed before it).
    #[default]
    Untested,
}

impl std::fmt::Display for Scope {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Scope::Task(t) => write!(f, "{t}"),
            Scope::Density(d) => f.write_str(d.name()),
            Scope::Target => f.write_str("target"),
            Scope::Untested => Ok(()),
        }
    }
}

impl std::str::FromStr for Scope {
    type Err = ogr_sim::SimError;

    /// Reads what [`Scope`]'s `Display` writes.
    fn from_str(s: &str) -> Result<Scope, ogr_sim::SimError> {
        if s.is_empty() {
            return Ok(Scope::Untested);
        }
        if s == "target" {
            return Ok(Scope::Target);
        }
        if let Some(d) = Density::ALL.into_iter().find(|d| d.name() == s) {
            return Ok(Scope::Density(d));
        }
        s.parse().map(Scope::Task)
    }
}

impl From<Task> for Scope {
    fn from(t: Task) -> Scope {
        Scope::Task(t)
    }
}

impl Scope {
    /// How a sentence names it ("… on high/mode2", "… on the target test").
    pub fn in_words(self) -> String {
        match self {
            Scope::Target => "the target test".to_string(),
            other => other.to_string(),
        }
    }

    /// The task, when the row counts one.
    pub fn task(self) -> Option<Task> {
        match self {
            Scope::Task(t) => Some(t),
            _ => None,
        }
    }
}

impl Serialize for Scope {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.collect_str(self)
    }
}

impl<'de> Deserialize<'de> for Scope {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Scope, D::Error> {
        let text = String::deserialize(d)?;
        text.parse().map_err(serde::de::Error::custom)
    }
}

/// Success / collision / timeout rates on one task.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TaskMetrics {
    /// What the row counts (a task, `density/second`, for a test).
    pub task: Scope,
    /// Episodes counted.
    pub episodes: u32,
    /// Success rate SR in [0, 1].
    pub success_rate: f64,
    /// Collision rate CR in [0, 1].
    pub collision_rate: f64,
    /// Timeout rate TOR in [0, 1].
    pub timeout_rate: f64,
    /// Off-road rate in [0, 1].
    #[serde(default)]
    pub off_road_rate: f64,
    /// Mean episode return.
    #[serde(default)]
    pub mean_return: f64,
}

impl TaskMetrics {
    /// `rows` pooled as `task`, each rate weighted by its episodes (a row of 0
    /// episodes counts as one); `None` when `rows` is empty.
    pub fn pooled(task: Scope, rows: &[TaskMetrics]) -> Option<TaskMetrics> {
        if rows.is_empty() {
            return None;
        }
        let weight = |m: &TaskMetrics| f64::from(m.episodes.max(1));
        let n: f64 = rows.iter().map(weight).sum();
        let mean =
            |f: fn(&TaskMetrics) -> f64| rows.iter().map(|m| f(m) * weight(m)).sum::<f64>() / n;
        Some(TaskMetrics {
            task,
            episodes: rows.iter().map(|m| m.episodes).sum(),
            success_rate: mean(|m| m.success_rate),
            collision_rate: mean(|m| m.collision_rate),
            timeout_rate: mean(|m| m.timeout_rate),
            off_road_rate: mean(|m| m.off_road_rate),
            mean_return: mean(|m| m.mean_return),
        })
    }
}

/// A [`Task`] as its name in JSON: what a model writes and reads, and what the memory
/// keeps.
pub(crate) mod task_name {
    use ogr_sim::Task;
    use serde::{de::Error as _, Deserialize, Deserializer, Serializer};

    /// Writes the task's name.
    pub fn serialize<S: Serializer>(task: &Task, s: S) -> Result<S::Ok, S::Error> {
        s.collect_str(task)
    }

    /// Reads a task's name.
    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Task, D::Error> {
        let text = String::deserialize(d)?;
        text.parse().map_err(D::Error::custom)
    }
}

/// An [`ogr_sim::Outcome`] as its name in JSON (`success`, `collision`, `off_road`,
/// `timeout`).
pub(crate) mod outcome_name {
    use ogr_sim::Outcome;
    use serde::{de::Error as _, Deserialize, Deserializer, Serializer};

    /// Writes the outcome's name.
    pub fn serialize<S: Serializer>(o: &Outcome, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(o.name())
    }

    /// Reads an outcome's name.
    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Outcome, D::Error> {
        let text = String::deserialize(d)?;
        Outcome::from_name(&text).ok_or_else(|| {
            D::Error::custom(format!(
                "unknown outcome `{text}`; expected success, collision, off_road or timeout"
            ))
        })
    }
}

/// A list of [`Task`]s as their names in JSON.
pub(crate) mod task_names {
    use ogr_sim::Task;
    use serde::{de::Error as _, Deserialize, Deserializer, Serializer};

    /// Writes each task's name.
    pub fn serialize<S: Serializer>(tasks: &[Task], s: S) -> Result<S::Ok, S::Error> {
        s.collect_seq(tasks.iter().map(|t| t.to_string()))
    }

    /// Reads a list of task names.
    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Vec<Task>, D::Error> {
        Vec::<String>::deserialize(d)?
            .iter()
            .map(|t| t.parse().map_err(D::Error::custom))
            .collect()
    }
}

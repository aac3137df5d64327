//! What a run trains: a scenario (and an intersection movement), its task set, the
//! target test's order and the paper's expert curriculum.

use super::ConfigError;
use ogr_agents::context::ScenarioInfo;
use ogr_sim::scenario::{Density, TaskMode, Turn};
use ogr_sim::{Scenario, Task};

/// What is trained: a scenario, and for the intersection one movement (the paper trains
/// left, straight and right separately).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Target {
    /// The scenario.
    pub scenario: Scenario,
    /// The intersection movement, when the target is one.
    pub turn: Option<Turn>,
    /// A scenario file's task list and target tasks, when the run trains on one
    /// ([`TrainConfig::target`](super::TrainConfig::target)): the tasks are restricted to them.
    pub file: Option<(TaskSet, TaskSet)>,
}

/// A set of tasks of one family, one bit per task (density × second level).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct TaskSet(u16);

impl TaskSet {
    /// The set holding `tasks`.
    pub fn of(tasks: &[Task]) -> TaskSet {
        TaskSet(tasks.iter().fold(0, |bits, t| bits | Self::bit(t)))
    }

    /// Whether `task` is in the set.
    pub fn contains(self, task: &Task) -> bool {
        self.0 & Self::bit(task) != 0
    }

    fn bit(task: &Task) -> u16 {
        1 << (task.density.index() * 3 + task.mode.index())
    }
}

impl Target {
    /// Every target name `parse` accepts.
    pub const NAMES: [&'static str; 5] = [
        "overtaking",
        "merging",
        "intersection-left",
        "intersection-straight",
        "intersection-right",
    ];

    /// Parses `overtaking`, `merging` or `intersection-<left|straight|right>`.
    pub fn parse(name: &str) -> Result<Target, ConfigError> {
        let n = name.trim().to_ascii_lowercase();
        let (scenario, turn) = match n.as_str() {
            "overtaking" => (Scenario::Overtaking, None),
            "merging" => (Scenario::Merging, None),
            "intersection-left" => (Scenario::Intersection, Some(Turn::Left)),
            "intersection-straight" => (Scenario::Intersection, Some(Turn::Straight)),
            "intersection-right" => (Scenario::Intersection, Some(Turn::Right)),
            _ => return Err(ConfigError::UnknownScenario(name.to_string())),
        };
        Ok(Target {
            scenario,
            turn,
            file: None,
        })
    }

    /// The name `parse` reads back.
    pub fn name(&self) -> String {
        match self.turn {
            None => self.scenario.name().to_string(),
            Some(t) => format!("intersection-{}", t.name()),
        }
    }

    /// The task set t_ij of this target, easiest first (an intersection movement keeps
    /// only its own second level).
    pub fn tasks(&self) -> Vec<Task> {
        self.scenario
            .tasks()
            .into_iter()
            .filter(|t| match (self.turn, t.mode) {
                (Some(turn), TaskMode::Turn(m)) => m == turn,
                _ => true,
            })
            .filter(|t| self.file.is_none_or(|(tasks, _)| tasks.contains(t)))
            .collect()
    }

    /// The tasks of one density (the evaluation table's rows average over them).
    pub fn tasks_at(&self, density: Density) -> Vec<Task> {
        self.tasks()
            .into_iter()
            .filter(|t| t.density == density)
            .collect()
    }

    /// Every task, in the order the target test deals its episodes: the first task of
    /// each density, then the second of each, and so on, so that even a few episodes
    /// cover every density.
    pub fn test_tasks(&self) -> Vec<Task> {
        let mut tasks = self.tasks();
        tasks.sort_by_key(|t| (t.mode.index(), t.density.index()));
        tasks
    }

    /// The target task distribution of the baselines without a curriculum: the hardest
    /// density's tasks, equally weighted.
    pub fn target_tasks(&self) -> Vec<(Task, f64)> {
        let mut tasks = self.tasks_at(Density::High);
        if let Some((_, target)) = self.file {
            // A scenario file's own target tasks (those of this target's movement).
            let own: Vec<Task> = self
                .tasks()
                .into_iter()
                .filter(|t| target.contains(t))
                .collect();
            if !own.is_empty() {
                tasks = own;
            }
        }
        let w = 1.0 / tasks.len() as f64;
        tasks.into_iter().map(|t| (t, w)).collect()
    }

    /// The paper's expert curriculum: densities empty : low : medium : high = 1:2:2:5,
    /// second level (speed modes) 1:1:3; an intersection movement by density only.
    pub fn expert_curriculum(&self) -> Vec<(Task, f64)> {
        let density = [1.0, 2.0, 2.0, 5.0];
        let second = [1.0, 1.0, 3.0];
        let weights: Vec<(Task, f64)> = self
            .tasks()
            .into_iter()
            .map(|t| {
                let m = if self.turn.is_some() {
                    1.0
                } else {
                    second[t.mode.index()]
                };
                (t, density[t.density.index()] * m)
            })
            .collect();
        let total: f64 = weights.iter().map(|w| w.1).sum();
        weights.into_iter().map(|(t, w)| (t, w / total)).collect()
    }

    /// The scenario as the agents see it, restricted to this target's task set.
    pub fn info(&self, task_text: Option<&str>) -> ScenarioInfo {
        let text = match (task_text, self.turn) {
            (Some(t), _) => t.to_string(),
            (None, None) => ScenarioInfo::default_text(self.scenario).to_string(),
            (None, Some(turn)) => format!(
                "{} The movement to learn is: {}.",
                ScenarioInfo::default_text(self.scenario),
                turn.name()
            ),
        };
        let mut info = ScenarioInfo::new(self.scenario, text);
        info.tasks = self.tasks();
        if let Some(turn) = self.turn {
            info.level2 = vec![turn.name().to_string()];
        }
        info
    }
}

impl std::fmt::Display for Target {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.name())
    }
}

//! Scenario files: TOML read into a [`ScenarioSpec`], every problem reported at once
//! with file, line and field (the format: `docs/SCENARIOS.md`).
//!
//! A file has top-level `name`, `description`, `max_steps`, and the tables `[road]`,
//! `[ego]`, `[traffic]`, `[tasks]`, `[[vehicle]]` and `[[event]]`. Parsing never panics:
//! syntax errors, unknown fields (with the nearest known one), wrong types, values out
//! of range and fields that disagree (an ego lane the road lacks, an event naming no
//! vehicle) are all [`ScenarioProblem`]s.

mod reader;
mod road;
mod traffic;

use super::spec::ScenarioSpec;
use super::{Density, Scenario, SpeedMode, Task, TaskMode, Turn};
use reader::{Reader, Tbl};
use std::fmt;
use std::path::Path;
use toml::de::DeTable;

/// One problem in a scenario file.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{file}:{line}: {}{message}", place(.field))]
pub struct ScenarioProblem {
    /// The scenario file.
    pub file: String,
    /// 1-based line of the offending field or table (0: the file as a whole).
    pub line: u32,
    /// The dotted field path (`traffic.counts.low`); empty for the file as a whole.
    pub field: String,
    /// What is wrong.
    pub message: String,
}

fn place(field: &str) -> String {
    if field.is_empty() {
        String::new()
    } else {
        format!("field `{field}`: ")
    }
}

/// Every problem found in a scenario file, in line order.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub struct ScenarioErrors(pub Vec<ScenarioProblem>);

impl fmt::Display for ScenarioErrors {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let n = self.0.len();
        writeln!(
            f,
            "{n} problem{} in the scenario file:",
            if n == 1 { "" } else { "s" }
        )?;
        for e in &self.0 {
            writeln!(f, "  {e}")?;
        }
        Ok(())
    }
}

/// Reads and validates the scenario file at `path`.
pub fn load(path: &Path) -> Result<ScenarioSpec, ScenarioErrors> {
    let file = path.display().to_string();
    let text = std::fs::read_to_string(path).map_err(|e| {
        ScenarioErrors(vec![ScenarioProblem {
            file: file.clone(),
            line: 0,
            field: String::new(),
            message: format!("cannot read the scenario file: {e}"),
        }])
    })?;
    parse(&text, &file)
}

/// Validates scenario `text` (named `file` in messages), returning every problem found.
pub fn parse(text: &str, file: &str) -> Result<ScenarioSpec, ScenarioErrors> {
    let mut r = Reader::new(text, file);
    let (root, syntax) = DeTable::parse_recoverable(text);
    for e in &syntax {
        let line = e.span().map_or(0, |s| r.line(s.start));
        r.problem(line, "", format!("not valid TOML: {}", e.message().trim()));
    }
    let spec = if syntax.is_empty() {
        let top = Tbl {
            table: root.get_ref(),
            path: "",
            line: 1,
        };
        read(&mut r, &top)
    } else {
        None
    };
    let mut problems = r.problems;
    problems.sort_by_key(|p| p.line);
    match spec {
        Some(spec) if problems.is_empty() => Ok(spec),
        _ => {
            if problems.is_empty() {
                // Unreachable by construction (a `None` records why), kept as a guard.
                problems.push(ScenarioProblem {
                    file: file.into(),
                    line: 0,
                    field: String::new(),
                    message: "the scenario is incomplete".into(),
                });
            }
            Err(ScenarioErrors(problems))
        }
    }
}

const TOP: [&str; 9] = [
    "name",
    "description",
    "max_steps",
    "road",
    "ego",
    "traffic",
    "tasks",
    "vehicle",
    "event",
];

/// The whole file; `None` when any part failed (its problems are recorded).
fn read(r: &mut Reader, top: &Tbl) -> Option<ScenarioSpec> {
    r.only(top, &TOP);
    let name = r.string(top, "name");
    if let Some((n, line)) = &name {
        if n.is_empty()
            || !n
                .chars()
                .all(|c| c.is_ascii_alphanumeric() || "-_".contains(c))
        {
            r.problem(*line, "name", "use ASCII letters, digits, `-` and `_` only");
        }
    }
    let description = r.string(top, "description");
    let max_steps = r.int(top, "max_steps", 1, 100_000);
    let (road, shape) = road::read(r, top);
    let traffic = shape.and_then(|shape| traffic::read_traffic(r, top, &shape));
    let (vehicles, all_names) = shape
        .map(|shape| traffic::read_vehicles(r, top, &shape))
        .unwrap_or_default();
    let events = traffic::read_events(r, top, &vehicles, &all_names);
    let tasks = shape.and_then(|shape| read_tasks(r, top, shape.kind));
    let spec = ScenarioSpec {
        name: name?.0,
        description: description?.0,
        max_steps: max_steps?,
        road: road?,
        traffic: traffic?,
        vehicles,
        events: events?,
        tasks: tasks.as_ref()?.0.clone(),
        target_tasks: tasks?.1,
    };
    Some(spec)
}

/// `[tasks]`: densities × (speed modes | movements), and the target tasks.
fn read_tasks(r: &mut Reader, top: &Tbl, kind: Scenario) -> Option<(Vec<Task>, Vec<Task>)> {
    let t = r.table(top, "tasks", "tasks", true)?;
    let second_key = if kind == Scenario::Intersection {
        "movements"
    } else {
        "modes"
    };
    r.only(&t, &["densities", second_key, "target"]);
    let mut bad_levels = false;
    let densities: Option<Vec<Density>> = r.strings(&t, "densities").map(|ds| {
        ds.iter()
            .filter_map(|(d, line)| {
                let names = Density::ALL.map(Density::name);
                let got = r.choice_of(d, *line, "tasks.densities", &names);
                bad_levels |= got.is_none();
                got.map(|i| Density::ALL[i])
            })
            .collect()
    });
    let field = format!("tasks.{second_key}");
    let seconds: Option<Vec<TaskMode>> = r.strings(&t, second_key).map(|ms| {
        ms.iter()
            .filter_map(|(m, line)| {
                let got = if kind == Scenario::Intersection {
                    let names = Turn::ALL.map(Turn::name);
                    r.choice_of(m, *line, &field, &names)
                        .map(|i| TaskMode::Turn(Turn::ALL[i]))
                } else {
                    let names = SpeedMode::ALL.map(SpeedMode::name);
                    r.choice_of(m, *line, &field, &names)
                        .map(|i| TaskMode::Speed(SpeedMode::ALL[i]))
                };
                bad_levels |= got.is_none();
                got
            })
            .collect()
    });
    let (densities, seconds) = (densities?, seconds?);
    let mut tasks = Vec::new();
    for &density in &densities {
        for &mode in &seconds {
            let task = Task { density, mode };
            if tasks.contains(&task) {
                r.problem(t.line, "tasks", format!("task `{task}` is listed twice"));
            }
            tasks.push(task);
        }
    }
    if tasks.is_empty() && !bad_levels {
        r.problem(
            t.line,
            "tasks",
            "no tasks: list at least one density and one level",
        );
    }
    let listed = r.strings(&t, "target")?;
    if listed.is_empty() {
        r.problem(t.line, "tasks.target", "list at least one target task");
    }
    let mut target = Vec::new();
    for (s, line) in listed {
        match s.parse::<Task>() {
            Ok(task) if tasks.contains(&task) => target.push(task),
            // With a level misspelt, the task set is incomplete: no second problem.
            Ok(_) if bad_levels => {}
            Ok(task) => r.problem(
                line,
                "tasks.target",
                format!("`{task}` is not one of the tasks"),
            ),
            Err(e) => r.problem(line, "tasks.target", e.to_string()),
        }
    }
    (!bad_levels).then_some((tasks, target))
}

#[cfg(test)]
mod tests;

//! `ogr scenario check FILE [--time]` and `ogr scenario show NAME`: scenario files
//! (`docs/SCENARIOS.md`).

use clap::Subcommand;
use ogr_sim::scenario::spec::{EventAction, RoadSpec, Trigger};
use ogr_sim::scenario::{builtin, file, Scenario, ScenarioSpec, TaskMode};
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Instant;

/// Scenario subcommands.
#[derive(Subcommand)]
pub enum ScenarioCommand {
    /// Validate a scenario file, printing every problem at once (file, line, field), or
    /// a summary of the scenario.
    Check {
        /// The scenario file.
        file: PathBuf,
        /// Also time loading it (parse + validate, from text in memory): the median of
        /// 200 loads.
        #[arg(long)]
        time: bool,
    },
    /// Print a built-in scenario's shipped file (overtaking, merging, intersection): a
    /// start for one's own.
    Show {
        /// The scenario.
        name: Scenario,
    },
}

/// Runs a scenario subcommand.
pub fn run(cmd: ScenarioCommand) -> anyhow::Result<ExitCode> {
    match cmd {
        ScenarioCommand::Check { file: path, time } => {
            let spec = match file::load(&path) {
                Ok(spec) => spec,
                Err(errors) => {
                    eprint!("{errors}");
                    return Ok(ExitCode::FAILURE);
                }
            };
            print!("{}", summary(&spec));
            println!("{}: valid", path.display());
            if time {
                let text = std::fs::read_to_string(&path)?;
                let name = path.display().to_string();
                let median = median_load_us(&text, &name, 200);
                println!("load (parse + validate): {median:.1} µs, median of 200");
            }
            Ok(ExitCode::SUCCESS)
        }
        ScenarioCommand::Show { name } => {
            print!("{}", builtin::text(name));
            Ok(ExitCode::SUCCESS)
        }
    }
}

/// The median time (µs) of `n` loads of `text`.
fn median_load_us(text: &str, name: &str, n: usize) -> f64 {
    let mut times: Vec<f64> = (0..n)
        .map(|_| {
            let t = Instant::now();
            let spec = file::parse(text, name);
            let us = t.elapsed().as_secs_f64() * 1e6;
            std::hint::black_box(spec).ok();
            us
        })
        .collect();
    times.sort_by(f64::total_cmp);
    times[n / 2]
}

/// What the scenario is, in a few lines.
fn summary(spec: &ScenarioSpec) -> String {
    let road = match &spec.road {
        RoadSpec::Straight(r, e) => format!(
            "straight road, {} lanes, {} m, {} m/s; ego in lane {} at {} m, goal {} m ahead",
            r.lanes, r.length_m, r.speed_limit_mps, e.lane, e.start_m, e.goal_distance_m
        ),
        RoadSpec::OnRamp(r, e) => format!(
            "on-ramp, 2 main lanes, {} m, {} m/s (ramp {} m/s), merge zone {}–{} m; goal at {} m",
            r.length_m,
            r.speed_limit_mps,
            r.ramp_speed_limit_mps,
            r.merge_start_m,
            r.merge_end_m,
            e.goal_station_m
        ),
        RoadSpec::Intersection(r, e) => format!(
            "four-way intersection, arms of {} m, {} m/s; goal {} m into the exit",
            r.arm_end_m - r.junction_half_m,
            r.speed_limit_mps,
            e.goal_on_exit_m
        ),
    };
    let counts = spec.traffic.counts;
    let mut out = format!(
        "scenario `{}` ({} family): {road}\n  traffic: {} / {} / {} / {} vehicles (empty / low / medium / high); {} steps at most\n",
        spec.name,
        spec.kind(),
        counts[0],
        counts[1],
        counts[2],
        counts[3],
        spec.max_steps
    );
    let names = |ts: &[ogr_sim::Task]| {
        ts.iter()
            .map(|t| t.to_string())
            .collect::<Vec<_>>()
            .join(", ")
    };
    out += &format!(
        "  tasks: {}\n  target: {}\n",
        names(&spec.tasks),
        names(&spec.target_tasks)
    );
    for v in &spec.vehicles {
        out += &format!(
            "  vehicle `{}`: lane {}, {} m, {} m/s, {}\n",
            v.name,
            v.lane,
            v.s_m,
            v.speed_mps,
            v.style.name()
        );
    }
    for e in &spec.events {
        let when = match e.trigger {
            Trigger::Time(t) => format!("at {t} s"),
            Trigger::EgoWithin(d) => format!("when the ego is within {d} m"),
        };
        let what = match e.action {
            EventAction::Brake {
                decel_mps2,
                to_speed_mps,
            } => format!("brakes at {decel_mps2} m/s² to {to_speed_mps} m/s"),
            EventAction::ChangeLane { left } => {
                format!(
                    "changes lane to the {}",
                    if left { "left" } else { "right" }
                )
            }
            EventAction::CutIn => "cuts into the ego's lane".to_string(),
        };
        out += &format!(
            "  event: `{}` {what} {when}\n",
            spec.vehicles[e.vehicle].name
        );
    }
    out
}

/// The `ogr train` target name of a scenario file's family: `overtaking`, `merging`,
/// or for an intersection `intersection-<movement of its first target task>`.
pub fn file_target(spec: &ogr_sim::ScenarioSpec) -> String {
    match (spec.kind(), spec.target_tasks.first().map(|t| t.mode)) {
        (Scenario::Intersection, Some(TaskMode::Turn(t))) => format!("intersection-{}", t.name()),
        (kind, _) => kind.name().to_string(),
    }
}

/// The scenario file at `path`, validated; its problems, all of them, as the error.
pub fn load_scenario_file(path: Option<&std::path::Path>) -> anyhow::Result<ogr_sim::ScenarioSpec> {
    let path = path.ok_or_else(|| anyhow::anyhow!("no scenario file given"))?;
    ogr_sim::scenario::file::load(path).map_err(|e| anyhow::anyhow!("{}", e.to_string().trim_end()))
}

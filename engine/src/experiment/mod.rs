//! The paper's evaluation (section V) as runs of the same loop: Table I (OGR against the
//! baselines), Table II (OGR after each stage), Table III (other scenarios), Table IV
//! (learning algorithms) and Table V (executor time per control step).
//!
//! Every experiment writes its runs under `OUT/<experiment>/<run>/` (each a complete run
//! directory with its `config.toml`) and a markdown table `OUT/<experiment>.md` holding
//! the exact command and the mean ± standard deviation over seeds. A run directory that
//! already holds a completed run is evaluated again, not retrained, so an interrupted
//! experiment continues where it stopped.

mod runs;

use crate::bridge::Simulation;
use crate::stage_loop::{self, TrainError, TrainOptions};
use crate::train_config::{Method, Preset, Target, TrainConfig};
use crate::trial::{self, Driver, EvalTable};
use ogr_policy::{Algorithm, Learner};
use runs::{evaluate, evaluate_driver};
pub use runs::{run_name, TrainedRun};
use std::fmt::Write as _;
use std::path::PathBuf;

/// Which experiment.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Experiment {
    /// Table I: every method on one scenario.
    Table1,
    /// Table II: OGR's policy after each stage.
    Evolution,
    /// Table III: OGR on merging and the three intersection movements.
    Generalization,
    /// Table IV: vanilla PPO-style training and OGR with DQN, SAC and PPO.
    Compat,
    /// Table V: executor time per control step per scenario.
    Timing,
}

impl Experiment {
    /// The name the command line reads.
    pub fn name(self) -> &'static str {
        match self {
            Experiment::Table1 => "table1",
            Experiment::Evolution => "evolution",
            Experiment::Generalization => "generalization",
            Experiment::Compat => "compat",
            Experiment::Timing => "timing",
        }
    }
}

/// What an experiment is run with.
pub struct ExperimentSettings {
    /// The size of every run.
    pub preset: Preset,
    /// Seeds per configuration (seeds `seed`, `seed + 1`, …).
    pub seeds: u32,
    /// The first seed.
    pub seed: u64,
    /// Evaluation episodes per density (the paper: 100).
    pub eval_episodes: u32,
    /// The scenario of Table I, II and IV.
    pub scenario: Target,
    /// Where results go.
    pub out: PathBuf,
    /// The command line that started it (recorded beside the tables).
    pub command: String,
    /// Table I's methods, in Table I's order (empty: every method, the gap-check row and
    /// the rule row; the rule row is always there).
    pub methods: Vec<Method>,
}

/// Mean and standard deviation over seeds of SR / CR / TOR per density.
#[derive(Debug, Clone, PartialEq)]
pub struct Row {
    /// Row label (method, stage, scenario, …).
    pub label: String,
    /// The densities of the cells, in order (those the evaluation tables have).
    pub densities: Vec<String>,
    /// Per density: (SR, CR, TOR) as (mean, std) in percent.
    pub cells: Vec<[(f64, f64); 3]>,
}

fn mean_std(v: &[f64]) -> (f64, f64) {
    let n = v.len().max(1) as f64;
    let m = v.iter().sum::<f64>() / n;
    let var = v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / n;
    (m, var.sqrt())
}

/// Aggregates evaluation tables of several seeds into a row.
pub fn row(label: &str, tables: &[EvalTable]) -> Row {
    let densities = tables.first().map_or(0, |t| t.rows.len());
    let cells = (0..densities)
        .map(|d| {
            let pick = |f: fn(&ogr_agents::tasks::TaskMetrics) -> f64| {
                mean_std(
                    &tables
                        .iter()
                        .map(|t| 100.0 * f(&t.rows[d]))
                        .collect::<Vec<_>>(),
                )
            };
            [
                pick(|m| m.success_rate),
                pick(|m| m.collision_rate),
                pick(|m| m.timeout_rate),
            ]
        })
        .collect();
    Row {
        label: label.to_string(),
        densities: tables
            .first()
            .map(|t| t.rows.iter().map(|m| m.task.to_string()).collect())
            .unwrap_or_default(),
        cells,
    }
}

/// Rows as a markdown table shaped like the paper's: SR / CR / TOR per density (the
/// first row's densities head the columns).
pub fn markdown(first: &str, rows: &[Row], seeds: u32) -> String {
    let densities = rows.first().map_or(&[][..], |r| &r.densities[..]);
    let mut s = format!("| {first} |");
    for d in densities {
        let _ = write!(s, " {d} SR % | {d} CR % | {d} TOR % |");
    }
    s.push_str("\n|---|");
    s.push_str(&"---:|".repeat(3 * densities.len()));
    s.push('\n');
    for r in rows {
        let _ = write!(s, "| {} |", r.label);
        for c in &r.cells {
            for (m, sd) in c {
                if seeds > 1 {
                    let _ = write!(s, " {m:.1} ± {sd:.1} |");
                } else {
                    let _ = write!(s, " {m:.1} |");
                }
            }
        }
        s.push('\n');
    }
    s
}

/// Mean and standard error of the per-seed differences `a[i] − b[i]`.
fn paired(a: &[f64], b: &[f64]) -> (f64, f64) {
    let d: Vec<f64> = a.iter().zip(b).map(|(x, y)| x - y).collect();
    let n = d.len().max(1) as f64;
    let m = d.iter().sum::<f64>() / n;
    let var = if d.len() > 1 {
        d.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (n - 1.0)
    } else {
        0.0
    };
    (m, (var / n).sqrt())
}

/// Table I's differences of OGR from each other method, paired by seed (the same
/// seed's runs play the same evaluation episodes): SR and CR per density in points, as
/// mean ± standard error. Empty without OGR or without another method.
pub fn differences_from_ogr(per_method: &[(Method, Vec<EvalTable>)]) -> String {
    let Some((_, ogr)) = per_method.iter().find(|(m, _)| *m == Method::Ogr) else {
        return String::new();
    };
    let others: Vec<&(Method, Vec<EvalTable>)> = per_method
        .iter()
        .filter(|(m, _)| *m != Method::Ogr)
        .collect();
    if others.is_empty() || ogr.is_empty() {
        return String::new();
    }
    let densities = ogr[0].rows.len();
    let mut s = format!(
        "\nOGR minus each method, paired by seed over {} seed(s), in points (mean ± standard error):\n\n| OGR minus |",
        ogr.len()
    );
    for r in &ogr[0].rows {
        let _ = write!(s, " {} ΔSR | {} ΔCR |", r.task, r.task);
    }
    s.push_str("\n|---|");
    s.push_str(&"---:|".repeat(2 * densities));
    s.push('\n');
    for (m, tables) in others {
        let n = tables.len().min(ogr.len());
        let _ = write!(s, "| {} |", m.name());
        for d in 0..densities {
            let pick =
                |t: &[EvalTable], f: fn(&ogr_agents::tasks::TaskMetrics) -> f64| -> Vec<f64> {
                    t[..n].iter().map(|e| 100.0 * f(&e.rows[d])).collect()
                };
            let (sr, sr_se) = paired(
                &pick(ogr, |x| x.success_rate),
                &pick(tables, |x| x.success_rate),
            );
            let (cr, cr_se) = paired(
                &pick(ogr, |x| x.collision_rate),
                &pick(tables, |x| x.collision_rate),
            );
            let _ = write!(s, " {sr:+.1} ± {sr_se:.1} | {cr:+.1} ± {cr_se:.1} |");
        }
        s.push('\n');
    }
    s
}

/// A run's configuration in an experiment.
fn config(
    settings: &ExperimentSettings,
    method: Method,
    scenario: &Target,
    algorithm: Algorithm,
    seed: u64,
) -> TrainConfig {
    let mut c = TrainConfig::preset(settings.preset);
    c.method = method;
    c.scenario = scenario.name();
    c.algorithm = algorithm;
    c.seed = seed;
    c.eval_episodes = settings.eval_episodes;
    if matches!(method, Method::VanillaPpo | Method::CurriculumPpo) {
        // One branch: there is nothing to choose between.
        c.branches = 1;
    }
    c
}

fn write(settings: &ExperimentSettings, e: Experiment, body: &str) -> Result<PathBuf, TrainError> {
    std::fs::create_dir_all(&settings.out).map_err(|source| TrainError::Io {
        path: settings.out.display().to_string(),
        source,
    })?;
    let path = settings.out.join(format!("{}.md", e.name()));
    let text = format!(
        "# {}\n\nCommand: `{}`\n\nPreset `{}`, {} seed(s) from {}, {} evaluation episodes per density; run directories (each with its `config.toml`) under `{}/`.\n\n{body}",
        e.name(),
        settings.command,
        settings.preset.name(),
        settings.seeds,
        settings.seed,
        settings.eval_episodes,
        settings.out.join(e.name()).display()
    );
    std::fs::write(&path, text).map_err(|source| TrainError::Io {
        path: path.display().to_string(),
        source,
    })?;
    Ok(path)
}

/// Table I's row of OGR trained and evaluated with the executor's lane-change gap check.
pub const GAP_CHECK_ROW: &str = "ogr + lane-change gap check (executor option)";

/// Table I's reference row: the simulator's lane-keeping rule, not a learned policy.
pub const RULE_ROW: &str = "lane-keeping rule (reference, not learned)";

/// Runs `experiment`; returns the markdown file written and its table.
pub fn run(
    experiment: Experiment,
    settings: &ExperimentSettings,
    opts: &TrainOptions<'_>,
) -> Result<(PathBuf, String), TrainError> {
    let base = settings.out.join(experiment.name());
    let seeds: Vec<u64> = (0..settings.seeds)
        .map(|k| settings.seed + u64::from(k))
        .collect();
    let main = settings.scenario;
    let body = match experiment {
        Experiment::Table1 => {
            let mut rows = Vec::new();
            let chosen: Vec<Method> = Method::ALL
                .into_iter()
                .filter(|m| settings.methods.is_empty() || settings.methods.contains(m))
                .collect();
            let mut per_method: Vec<(Method, Vec<EvalTable>)> = Vec::new();
            for method in chosen {
                let mut finals = Vec::new();
                let mut firsts = Vec::new();
                for &seed in &seeds {
                    let cfg = config(settings, method, &settings.scenario, Algorithm::Ppo, seed);
                    let dir = base.join(run_name(method, seed));
                    let tr = TrainedRun::ensure(&dir, &cfg, opts)?;
                    finals.push(tr.final_table(&cfg, &main, settings.eval_episodes)?);
                    if method == Method::AutoReward {
                        if let Some((_, p, _)) = tr.stage_policies()?.first() {
                            firsts.push(evaluate(p, &cfg, &main, settings.eval_episodes)?);
                        }
                    }
                }
                if method == Method::AutoReward {
                    rows.push(row("auto-reward (iteration 0)", &firsts));
                    let last = TrainConfig::preset(settings.preset).schedule.stages() - 1;
                    rows.push(row(&format!("auto-reward (iteration {last})"), &finals));
                } else {
                    rows.push(row(method.name(), &finals));
                }
                per_method.push((method, finals));
            }
            // OGR with the executor's lane-change gap check: a change of the executor, not
            // of the method, so it is its own row and off in every other (run with the
            // whole table, not with a `--methods` selection).
            let mut gap = Vec::new();
            let gap_seeds: &[u64] = if settings.methods.is_empty() {
                &seeds
            } else {
                &[]
            };
            for &seed in gap_seeds {
                let mut cfg = config(
                    settings,
                    Method::Ogr,
                    &settings.scenario,
                    Algorithm::Ppo,
                    seed,
                );
                cfg.lane_change_gap_check = true;
                let dir = base.join(format!("{}-gap-check-s{seed}", Method::Ogr.name()));
                let tr = TrainedRun::ensure(&dir, &cfg, opts)?;
                gap.push(tr.final_table(&cfg, &main, settings.eval_episodes)?);
            }
            if !gap.is_empty() {
                rows.push(row(GAP_CHECK_ROW, &gap));
            }
            // Not a method: the simulator's lane-keeping rule on the same episodes, as a
            // measure of what the executor achieves without any learning.
            let mut rule = Vec::new();
            for &seed in &seeds {
                let cfg = config(
                    settings,
                    Method::VanillaPpo,
                    &settings.scenario,
                    Algorithm::Ppo,
                    seed,
                );
                rule.push(evaluate_driver(
                    &mut Driver::LaneKeepingRule,
                    &cfg,
                    &main,
                    settings.eval_episodes,
                )?);
            }
            rows.push(row(RULE_ROW, &rule));
            let mut md = markdown("method", &rows, settings.seeds);
            md.push_str(&differences_from_ogr(&per_method));
            md
        }
        Experiment::Evolution => {
            let mut per_stage: Vec<(u32, Vec<EvalTable>, u32)> = Vec::new();
            for &seed in &seeds {
                let cfg = config(
                    settings,
                    Method::Ogr,
                    &settings.scenario,
                    Algorithm::Ppo,
                    seed,
                );
                let dir = settings
                    .out
                    .join(Experiment::Table1.name())
                    .join(run_name(Method::Ogr, seed));
                let tr = TrainedRun::ensure(&dir, &cfg, opts)?;
                for (i, (stage, p, kept)) in tr.stage_policies()?.into_iter().enumerate() {
                    if per_stage.len() <= i {
                        per_stage.push((stage, Vec::new(), 0));
                    }
                    per_stage[i]
                        .1
                        .push(evaluate(&p, &cfg, &main, settings.eval_episodes)?);
                    per_stage[i].2 += u32::from(kept);
                }
            }
            let rows: Vec<Row> = per_stage
                .iter()
                .map(|(stage, t, kept)| {
                    let label = match (*kept, seeds.len()) {
                        (0, _) => format!("stage {stage}"),
                        (_, 1) => format!("stage {stage} (policy of the stage before kept)"),
                        (k, n) => format!("stage {stage} (policy before kept in {k} of {n} seeds)"),
                    };
                    row(&label, t)
                })
                .collect();
            markdown("OGR after", &rows, settings.seeds)
        }
        Experiment::Generalization => {
            let mut rows = Vec::new();
            for name in [
                "merging",
                "intersection-left",
                "intersection-straight",
                "intersection-right",
            ] {
                let target = Target::parse(name)?;
                let mut tables = Vec::new();
                for &seed in &seeds {
                    let cfg = config(settings, Method::Ogr, &target, Algorithm::Ppo, seed);
                    let tr = TrainedRun::ensure(&base.join(format!("{name}-s{seed}")), &cfg, opts)?;
                    tables.push(tr.final_table(&cfg, &target, settings.eval_episodes)?);
                }
                rows.push(row(name, &tables));
            }
            markdown("scenario (OGR)", &rows, settings.seeds)
        }
        Experiment::Compat => {
            let mut rows = Vec::new();
            for algorithm in [Algorithm::Dqn, Algorithm::Sac, Algorithm::Ppo] {
                for method in [Method::VanillaPpo, Method::Ogr] {
                    let mut tables = Vec::new();
                    for &seed in &seeds {
                        let cfg = config(settings, method, &settings.scenario, algorithm, seed);
                        let dir = base.join(format!("{}-{algorithm}-s{seed}", method.name()));
                        let tr = TrainedRun::ensure(&dir, &cfg, opts)?;
                        tables.push(tr.final_table(&cfg, &main, settings.eval_episodes)?);
                    }
                    let label = match method {
                        Method::VanillaPpo => format!("vanilla {algorithm}"),
                        _ => format!("OGR {algorithm}"),
                    };
                    rows.push(row(&label, &tables));
                }
            }
            markdown("algorithm", &rows, settings.seeds)
        }
        Experiment::Timing => {
            let mut s = String::from(
                "| scenario | control steps | mean ms | max ms | min ms |\n|---|---:|---:|---:|---:|\n",
            );
            for name in Target::NAMES {
                let target = Target::parse(name)?;
                let cfg = config(
                    settings,
                    Method::Ogr,
                    &target,
                    Algorithm::Ppo,
                    settings.seed,
                );
                // An OGR policy of this scenario when an experiment trained one, else a
                // fresh one of the same size: inference costs the same either way.
                let trained = [
                    settings
                        .out
                        .join(Experiment::Table1.name())
                        .join(run_name(Method::Ogr, settings.seed)),
                    settings
                        .out
                        .join(Experiment::Generalization.name())
                        .join(format!("{name}-s{}", settings.seed)),
                ]
                .into_iter()
                .filter(|d| stage_loop::read_config(d).is_ok_and(|c| c.scenario == name))
                .find_map(|d| TrainedRun::open(&d).and_then(|r| r.final_policy()).ok());
                let mut policy = match trained {
                    Some(p) => Learner::load(&p)?,
                    None => cfg.new_policy()?,
                };
                let mut sim = Simulation::new(cfg.simulator, target.scenario, cfg.sim_config())?;
                let t = trial::evaluate(
                    &mut Driver::Policy(&mut policy),
                    &mut sim,
                    &target,
                    settings.eval_episodes,
                    settings.seed,
                    cfg.decision_interval,
                )?
                .times;
                let ms = |d: std::time::Duration| d.as_secs_f64() * 1e3;
                let _ = writeln!(
                    s,
                    "| {name} | {} | {:.3} | {:.3} | {:.3} |",
                    t.count,
                    ms(t.mean()),
                    ms(t.max),
                    ms(t.min.unwrap_or_default())
                );
            }
            s.push_str("\nA control step is one simulation step with its MPC solve, plus one policy inference (greedy, batch of one) on the steps where the policy decides (every `decision_interval` steps); the paper, whose executor decides at every control step, reports 25 ms on average.\n");
            s
        }
    };
    let path = write(settings, experiment, &body)?;
    Ok((path, body))
}

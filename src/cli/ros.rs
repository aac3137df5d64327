//! `ogr ros drive` and `ogr ros lab`: a trained policy driving through a ROS 1 master
//! (ogr-ros), and the lab that plays our scenario as motion capture. docs/DEPLOYMENT.md.

use super::eval::Trained;
use anyhow::{bail, Context as _};
use clap::{Args, Subcommand};
use ogr_engine::trial;
use ogr_ros::config::RosConfig;
use ogr_sim::scenario::Density;
use ogr_sim::world::Outcome;
use ogr_sim::Task;
use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::atomic::AtomicBool;
use std::sync::Arc;

/// `ogr ros` subcommands.
#[derive(Subcommand)]
pub enum RosCommand {
    /// Drive one vehicle from motion-capture poses: subscribe, observe, decide, pure
    /// pursuit, publish cmd_vel; zero command on stale poses, a lost body, shutdown.
    Drive(DriveArgs),
    /// Play the scenario as a motion-capture lab: publish every vehicle's pose, move the
    /// ego by cmd_vel; print SR / CR / TOR.
    Lab(LabArgs),
}

/// `ogr ros drive` arguments.
#[derive(Args)]
pub struct DriveArgs {
    /// A run directory (its final policy) or a checkpoint directory.
    path: PathBuf,
    /// The node's configuration (topics, bodies, scale, timeouts): docs/DEPLOYMENT.md.
    #[arg(long)]
    config: PathBuf,
}

/// `ogr ros lab` arguments.
#[derive(Args)]
pub struct LabArgs {
    /// The run (or checkpoint) whose scenario the lab plays.
    path: PathBuf,
    /// The same configuration file as the drive node's.
    #[arg(long)]
    config: PathBuf,
    /// Episodes, spread over the density's tasks as `ogr eval` spreads them.
    #[arg(long, default_value_t = 10, value_parser = super::at_least_one, allow_negative_numbers = true)]
    episodes: u32,
    /// The density (`empty`, `low`, `medium`, `high`).
    #[arg(long, default_value = "low")]
    density: String,
    /// Seed of the evaluation episodes (`ogr eval --seed`).
    #[arg(long, value_parser = super::seed, allow_negative_numbers = true, default_value_t = 7)]
    seed: u64,
    /// Stop publishing poses this many simulated seconds into the first episode and
    /// report how long the drive node takes to command zero (then end).
    #[arg(long)]
    freeze_after: Option<f64>,
    /// With --freeze-after: silence only the surrounding vehicle nearest the ego (a lost
    /// rigid body).
    #[arg(long, requires = "freeze_after")]
    freeze_nearest: bool,
    /// Also play the same episodes in process (`ogr eval`'s loop) and print both tables.
    #[arg(long)]
    compare: bool,
}

/// Runs `ogr ros`.
pub fn run(cmd: RosCommand) -> anyhow::Result<ExitCode> {
    super::interrupt::hold();
    let shutdown = Arc::new(AtomicBool::new(false));
    super::interrupt::flag_on_signal(shutdown.clone());
    match cmd {
        RosCommand::Drive(a) => drive(&a, &shutdown),
        RosCommand::Lab(a) => lab(&a, &shutdown),
    }
}

fn load_config(path: &std::path::Path) -> anyhow::Result<RosConfig> {
    RosConfig::load(path).context("--config")
}

fn drive(a: &DriveArgs, shutdown: &AtomicBool) -> anyhow::Result<ExitCode> {
    let cfg = load_config(&a.config)?;
    let mut trained = Trained::open(&a.path)?;
    let target = trained.target(None)?;
    let sim_cfg = trained.sim_config()?;
    let dt = sim_cfg.mpc.dt;
    let interval = trained.decision_interval(None);
    let mut env = ogr_sim::Env::new(target.scenario, sim_cfg)?;
    let mut log = |s: &str| eprintln!("{s}");
    let report = ogr_ros::drive::drive(
        &cfg,
        &mut trained.policy,
        &mut env,
        interval,
        dt,
        shutdown,
        &mut log,
    )?;
    let mut l = report.latencies.clone();
    l.sort_by(f64::total_cmp);
    let q = |p: f64| {
        l.get(((l.len() as f64 - 1.0) * p).round() as usize)
            .map_or(0.0, |v| v * 1e3)
    };
    if l.is_empty() {
        println!("pose-to-command latency: no command answered a pose (controller = \"mpc\" commands once per step)");
    } else {
        println!(
            "pose-to-command latency over {} commands: p50 {:.3} ms, p99 {:.3} ms, max {:.3} ms",
            l.len(),
            q(0.5),
            q(0.99),
            q(1.0)
        );
    }
    for s in &report.stops {
        println!(
            "safety stop: {} ({:.3} s after its last pose)",
            s.reason, s.after_last_pose
        );
    }
    let agree = report
        .episodes
        .iter()
        .filter(|e| e.verdict == e.lab)
        .count();
    println!(
        "episodes: {} (the drive node's own verdict agrees with the lab's on {agree}; the lab, the referee, often ends an episode before the drive node's next step sees it)",
        report.episodes.len()
    );
    Ok(ExitCode::SUCCESS)
}

/// The (task, seed) list `ogr eval` plays for this density's row.
fn episode_list(
    target: &ogr_engine::train_config::Target,
    d: Density,
    n: u32,
    seed: u64,
) -> Vec<(Task, u64)> {
    let tasks = target.tasks_at(d);
    (0..n)
        .filter(|_| !tasks.is_empty())
        .map(|i| {
            (
                tasks[i as usize % tasks.len()],
                trial::eval_seed(seed, d.index(), i),
            )
        })
        .collect()
}

fn table_row(name: &str, outcomes: &[Option<Outcome>]) -> String {
    let n = outcomes.len().max(1) as f64;
    let share = |f: &dyn Fn(Outcome) -> bool| {
        100.0 * outcomes.iter().flatten().filter(|o| f(**o)).count() as f64 / n
    };
    format!(
        "| {name} | {:.1} | {:.1} | {:.1} | {} |",
        share(&|o| o == Outcome::Success),
        share(&|o| o.metric() == "collision"),
        share(&|o| o == Outcome::Timeout),
        outcomes.len()
    )
}

fn lab(a: &LabArgs, shutdown: &AtomicBool) -> anyhow::Result<ExitCode> {
    let cfg = load_config(&a.config)?;
    let Some(density) = Density::ALL.into_iter().find(|d| d.name() == a.density) else {
        bail!(
            "--density {}: not one of empty, low, medium, high",
            a.density
        );
    };
    let mut trained = Trained::open(&a.path)?;
    let target = trained.target(None)?;
    let sim_cfg = trained.sim_config()?;
    let dt = sim_cfg.mpc.dt;
    let episodes = episode_list(&target, density, a.episodes, a.seed);
    if episodes.is_empty() {
        bail!("{} has no {} tasks", target.name(), density.name());
    }
    let mut env = ogr_sim::Env::new(target.scenario, sim_cfg.clone())?;
    let freeze = a.freeze_after.map(|after| ogr_ros::lab::Freeze {
        after,
        nearest_only: a.freeze_nearest,
    });
    let mut log = |s: &str| eprintln!("{s}");
    let report = ogr_ros::lab::run_lab(&cfg, &mut env, dt, &episodes, freeze, shutdown, &mut log)?;
    let (sent, dropped) = report.poses;
    println!(
        "{} — {} through ROS ({} poses published, {} dropped)\n",
        target.name(),
        trained.path.display(),
        sent - dropped,
        dropped
    );
    println!("| density | SR % | CR % | TOR % | episodes |\n|---|---:|---:|---:|---:|");
    let ros: Vec<Option<Outcome>> = report.episodes.iter().map(|e| e.outcome).collect();
    println!("{}", table_row(&format!("{} (ROS)", density.name()), &ros));
    let stopped = ros.iter().filter(|o| o.is_none()).count();
    if a.compare {
        let interval = trained.decision_interval(None);
        let mut sim: ogr_engine::bridge::Simulation =
            ogr_sim::Env::new(target.scenario, sim_cfg)?.into();
        let mut driver = trial::Driver::Policy(&mut trained.policy);
        let mut times = trial::DecisionTimes::default();
        let mut inproc = Vec::new();
        let mut same = 0;
        for (k, &(task, seed)) in episodes.iter().take(report.episodes.len()).enumerate() {
            let e = trial::play(
                &mut driver,
                &mut sim,
                task,
                seed,
                interval,
                None,
                &mut times,
            )?;
            same += usize::from(Some(e.outcome) == ros[k]);
            inproc.push(Some(e.outcome));
        }
        println!(
            "{}",
            table_row(&format!("{} (in process)", density.name()), &inproc)
        );
        println!(
            "\nsame outcome through ROS and in process: {same} of {}",
            inproc.len()
        );
    }
    if stopped > 0 {
        println!("\n{stopped} episode(s) ended by the lab (no outcome: a freeze or shutdown)");
    }
    if let Some(f) = a.freeze_after {
        match report.stop_after_freeze {
            Some(s) => println!(
                "freeze after {f} s: zero command received {:.3} s after the last pose",
                s
            ),
            None => println!("freeze after {f} s: NO zero command within 2 s"),
        }
    }
    Ok(ExitCode::SUCCESS)
}

//! `ogr export onnx`: a trained policy as `policy.onnx` (`ogr_policy::onnx`) with
//! `sample.json`, observations from evaluation episodes and the logits ogr's own policy
//! gives for them, so that any runtime can be checked against it
//! (`scripts/onnx_check.py`, docs/DEPLOYMENT.md).

use super::eval::Trained;
use anyhow::{bail, Context as _};
use clap::{Args, Subcommand};
use ogr_policy::{onnx, ActMode};
use ogr_sim::{Action, Task, ACTION_NAMES};
use serde_json::json;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

/// `ogr export` subcommands.
#[derive(Subcommand)]
pub enum ExportCommand {
    /// The policy's actor as ONNX (normaliser folded in, one output per action head),
    /// with sample observations and their logits.
    #[command(
        after_help = "Examples:\n  ogr export onnx runs/my-run --out deploy/\n  ogr export onnx runs/my-run/checkpoints/stage2/branch1 --out deploy/ --samples 200"
    )]
    Onnx(OnnxArgs),
}

/// `ogr export onnx` arguments.
#[derive(Args)]
pub struct OnnxArgs {
    /// A run directory (its final policy) or a checkpoint directory (PPO).
    path: PathBuf,
    /// The directory to write `policy.onnx` and `sample.json` into (made if missing).
    #[arg(long)]
    out: PathBuf,
    /// Evaluation episodes the sample observations come from (tasks spread over the
    /// scenario's task set, easiest first).
    #[arg(long, default_value_t = 2, value_parser = super::at_least_one, allow_negative_numbers = true)]
    episodes: u32,
    /// Observation rows in `sample.json`, spread evenly over the episodes' decisions.
    #[arg(long, default_value_t = 64, value_parser = super::at_least_one, allow_negative_numbers = true)]
    samples: u32,
    /// Seed of the first episode (the next ones count up).
    #[arg(long, value_parser = super::seed, allow_negative_numbers = true, default_value_t = 7)]
    seed: u64,
}

/// One evaluation episode the samples come from.
struct EpisodeInfo {
    task: String,
    seed: u64,
    outcome: String,
    decisions: usize,
}

/// Runs `ogr export`.
pub fn run(cmd: ExportCommand) -> anyhow::Result<ExitCode> {
    match cmd {
        ExportCommand::Onnx(a) => export_onnx(&a),
    }
}

fn export_onnx(args: &OnnxArgs) -> anyhow::Result<ExitCode> {
    let mut trained = Trained::open(&args.path)?;
    let model = onnx::export(&trained.policy, &ACTION_NAMES)
        .with_context(|| format!("exporting {}", trained.path.display()))?;
    if let ogr_policy::Learner::Ppo(ppo) = &trained.policy {
        if ppo.action_dims() != ogr_sim::ACTION_DIMS {
            bail!(
                "{}: the policy's action heads {:?} are not the simulator's {:?}",
                trained.path.display(),
                ppo.action_dims(),
                ogr_sim::ACTION_DIMS
            );
        }
    }
    let target = trained.target(None)?;
    let cfg = trained.sim_config()?;
    let interval = trained.decision_interval(None);
    let mut sim = ogr_sim::Env::new(target.scenario, cfg)?;
    let tasks = target.tasks();
    let mut rows = Vec::new();
    let mut episodes = Vec::new();
    for i in 0..args.episodes {
        let task = tasks[(i as usize * tasks.len() / args.episodes as usize) % tasks.len()];
        let seed = args.seed.wrapping_add(u64::from(i));
        let before = rows.len();
        let outcome = play(&mut trained, &mut sim, task, seed, interval, &mut rows)?;
        episodes.push(EpisodeInfo {
            task: task.to_string(),
            seed,
            outcome,
            decisions: rows.len() - before,
        });
    }
    let observations = spread(rows, args.samples as usize);
    let flat: Vec<f32> = observations.iter().flatten().copied().collect();
    let logits = onnx::logits(&trained.policy, &flat)?;
    let outputs: Vec<_> = ACTION_NAMES
        .iter()
        .zip(ogr_sim::ACTION_DIMS)
        .map(|(name, size)| json!({ "name": name, "size": size }))
        .collect();
    let episode_list: Vec<_> = episodes
        .iter()
        .map(|e| json!({ "task": e.task, "seed": e.seed, "outcome": e.outcome, "decisions": e.decisions }))
        .collect();
    let sample = json!({
        "model": "policy.onnx",
        "opset": onnx::OPSET,
        "input": onnx::INPUT,
        "observation_len": sim.observation_len(),
        "outputs": outputs,
        "source": trained.path.display().to_string(),
        "scenario": target.name(),
        "episodes": episode_list,
        "observations": observations,
        "logits": split_heads(&logits, observations.len()),
    });
    write_out(&args.out, &model, &sample)?;
    println!(
        "wrote {} ({} bytes, opset {}) and {} ({} observations of {} values from {} episodes)",
        args.out.join("policy.onnx").display(),
        model.len(),
        onnx::OPSET,
        args.out.join("sample.json").display(),
        observations.len(),
        sim.observation_len(),
        episodes.len()
    );
    Ok(ExitCode::SUCCESS)
}

/// Plays one greedy episode, appending the observation of every decision to `rows`;
/// returns the outcome's name.
fn play(
    trained: &mut Trained,
    sim: &mut ogr_sim::Env,
    task: Task,
    seed: u64,
    interval: usize,
    rows: &mut Vec<Vec<f32>>,
) -> anyhow::Result<String> {
    let mut obs = vec![0.0f32; sim.observation_len()];
    sim.reset(seed, task, &mut obs)?;
    let mut action = Action::CRUISE;
    for step in 0usize.. {
        if step.is_multiple_of(interval.max(1)) {
            rows.push(obs.clone());
            let a = trained.policy.act(&obs, ActMode::Greedy)?;
            let [w, s, l] = a[..] else {
                bail!("the policy has {} action heads, the simulator 3", a.len());
            };
            action = Action::from_indices([w, s, l])?;
        }
        if let Some(o) = sim.step(action, &mut obs)?.outcome {
            return Ok(o.name().to_string());
        }
    }
    unreachable!("an episode ends")
}

/// At most `n` of `rows`, evenly spaced, first and last included.
fn spread(rows: Vec<Vec<f32>>, n: usize) -> Vec<Vec<f32>> {
    if rows.len() <= n {
        return rows;
    }
    let last = rows.len() - 1;
    (0..n)
        .map(|k| rows[if n == 1 { 0 } else { k * last / (n - 1) }].clone())
        .collect()
}

/// The flat `(rows, Σ dims)` logits as one `(rows, dim)` matrix per named head.
fn split_heads(logits: &[f32], rows: usize) -> BTreeMap<String, Vec<Vec<f32>>> {
    let width = logits.len() / rows.max(1);
    let mut out = BTreeMap::new();
    let mut start = 0;
    for (name, size) in ACTION_NAMES.iter().zip(ogr_sim::ACTION_DIMS) {
        let head = logits
            .chunks(width)
            .map(|row| row[start..start + size].to_vec())
            .collect();
        out.insert(name.to_string(), head);
        start += size;
    }
    out
}

fn write_out(dir: &Path, model: &[u8], sample: &serde_json::Value) -> anyhow::Result<()> {
    if dir.exists() && !dir.is_dir() {
        bail!("--out {}: exists and is not a directory", dir.display());
    }
    std::fs::create_dir_all(dir).with_context(|| format!("creating --out {}", dir.display()))?;
    let onnx_path = dir.join("policy.onnx");
    std::fs::write(&onnx_path, model)
        .with_context(|| format!("writing {}", onnx_path.display()))?;
    let json = serde_json::to_string(sample)?;
    let json_path = dir.join("sample.json");
    std::fs::write(&json_path, json).with_context(|| format!("writing {}", json_path.display()))?;
    Ok(())
}

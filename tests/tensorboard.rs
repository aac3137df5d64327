//! The branch logs' event files read by TensorBoard itself: every branch of every stage
//! is its own run, with the scalars at the steps written. TensorBoard's reader runs in
//! the Python venv `scripts/python-venv.sh` makes (cached in `target/python-venv`).

use ogr_engine::memory::EpisodeSummary;
use ogr_engine::run_dir::RunDir;
use ogr_engine::scalars::{BranchLog, UpdateRecord};
use std::path::{Path, PathBuf};
use std::process::Command;

/// The venv's Python, made by `scripts/python-venv.sh` when it is not there yet.
fn venv_python() -> PathBuf {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let venv = std::env::var_os("OGR_PYTHON_VENV")
        .map_or_else(|| root.join("target/python-venv"), PathBuf::from);
    let script = root.join("scripts/python-venv.sh");
    let out = Command::new("bash")
        .arg(&script)
        .output()
        .unwrap_or_else(|e| panic!("cannot run {}: {e}", script.display()));
    assert!(
        out.status.success(),
        "scripts/python-venv.sh failed (run it by hand to see why; it needs python3 with venv and PyPI once):\n{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    venv.join("bin/python")
}

fn episode(outcome: &str, ret: f64) -> EpisodeSummary {
    EpisodeSummary {
        stage: 1,
        branch: 0,
        episode: 0,
        task: "low/0".into(),
        outcome: outcome.into(),
        ret,
        length: 20,
        components: vec![("progress".into(), ret)],
    }
}

#[test]
fn tensorboard_reads_every_branch_of_every_stage_as_a_run() {
    let tmp = tempfile::tempdir().unwrap();
    let rd = RunDir::new(tmp.path().join("run"));
    for (stage, branch) in [(1, 0), (1, 1), (2, 0)] {
        let mut log = BranchLog::create(&rd.logs(stage, branch), &["progress".into()], 0).unwrap();
        for k in 1..=3u64 {
            log.update(
                &UpdateRecord {
                    env_steps: 100 * k + u64::from(stage) * 1000,
                    stats: vec![("entropy", 2.0 - 0.25 * k as f64)],
                },
                &[episode(
                    if branch == 0 { "success" } else { "collision" },
                    k as f64,
                )],
            )
            .unwrap();
        }
    }
    // Stage 1 chose branch 1: its run's name says so.
    rd.mark_chosen_logs(1, Some(1)).unwrap();
    let reader = Path::new(env!("CARGO_MANIFEST_DIR")).join("scripts/read_tfevents.py");
    let out = Command::new(venv_python())
        .arg(&reader)
        .arg(tmp.path())
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let runs: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let names: Vec<&String> = runs.as_object().unwrap().keys().collect();
    assert_eq!(
        names,
        [
            "run/logs/stage1/branch0",
            "run/logs/stage1/branch1-chosen",
            "run/logs/stage2/branch0"
        ]
    );
    let b0 = &runs["run/logs/stage1/branch0"];
    assert_eq!(
        b0["train/entropy_loss"],
        serde_json::json!([[1100, -1.75], [1200, -1.5], [1300, -1.25]])
    );
    assert_eq!(
        b0["rollout/ep_rew_mean"],
        serde_json::json!([[1100, 1.0], [1200, 1.5], [1300, 2.0]])
    );
    assert_eq!(
        b0["rollout/success_rate"][2],
        serde_json::json!([1300, 1.0])
    );
    assert_eq!(
        runs["run/logs/stage1/branch1-chosen"]["rollout/collision_rate"][0],
        serde_json::json!([1100, 1.0])
    );
    assert_eq!(
        runs["run/logs/stage2/branch0"]["time/total_timesteps"][0],
        serde_json::json!([2100, 2100.0])
    );
}

//! `ogr export onnx` read back by onnxruntime itself: a paper-sized PPO policy (seeded,
//! its observation normaliser set from real simulator observations) exported by the
//! `ogr` binary and run in the venv `scripts/onnx-venv.sh` makes (cached in
//! `target/onnx-venv`); every logit matches ogr's own within 1e-5, and bad input is
//! refused with a message that names it.

use ogr_policy::normalize::RunningMeanStd;
use ogr_policy::{Learner, Ppo, PpoConfig};
use ogr_sim::{EnvConfig, Scenario, Task};
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// The venv's Python, made by `scripts/onnx-venv.sh` when it is not there yet.
fn onnx_python() -> PathBuf {
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("scripts/onnx-venv.sh");
    let out = Command::new("bash")
        .arg(&script)
        .output()
        .unwrap_or_else(|e| panic!("cannot run {}: {e}", script.display()));
    assert!(
        out.status.success(),
        "scripts/onnx-venv.sh failed (it needs python3 with venv and PyPI once):\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    PathBuf::from(String::from_utf8(out.stdout).unwrap().trim())
}

fn ogr(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_ogr"))
        .args(args)
        .output()
        .expect("run ogr")
}

fn check(python: &Path, dir: &Path) -> Output {
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("scripts/onnx_check.py");
    Command::new(python)
        .arg(script)
        .arg(dir)
        .output()
        .expect("run onnx_check.py")
}

fn text(o: &Output) -> String {
    format!(
        "{}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    )
}

/// A seeded paper-sized PPO checkpoint whose normaliser holds the moments of the
/// observations of a lane-keeping episode (non-zero means, unequal variances).
fn checkpoint(dir: &Path) {
    let mut sim = ogr_sim::Env::new(Scenario::Overtaking, EnvConfig::default()).unwrap();
    let n = sim.observation_len();
    let mut obs = vec![0.0f32; n];
    let task: Task = "low/mode0".parse().unwrap();
    let mut signals = sim.reset(3, task, &mut obs).unwrap();
    let mut rows = obs.clone();
    for _ in 0..200 {
        let step = sim
            .step(ogr_sim::env::lane_keeping_driver(&signals), &mut obs)
            .unwrap();
        rows.extend_from_slice(&obs);
        signals = step.signals;
        if step.outcome.is_some() {
            break;
        }
    }
    let mut rms = RunningMeanStd::new(n);
    rms.update(&rows);
    let config = PpoConfig {
        norm_obs: true,
        ..PpoConfig::paper()
    };
    Ppo::new(config, n, &ogr_sim::ACTION_DIMS, 11)
        .unwrap()
        .save(dir)
        .unwrap();
    let meta_path = dir.join("meta.json");
    let mut meta: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&meta_path).unwrap()).unwrap();
    meta["normalizer"]["obs"] = serde_json::to_value(&rms).unwrap();
    std::fs::write(&meta_path, meta.to_string()).unwrap();
    // The checkpoint still loads and validates: it is one `ogr` can use.
    Learner::load(dir).unwrap();
}

#[test]
fn onnxruntime_reproduces_every_logit_of_an_exported_policy() {
    let python = onnx_python();
    let tmp = tempfile::tempdir().unwrap();
    let ckpt = tmp.path().join("ckpt");
    checkpoint(&ckpt);
    let out = tmp.path().join("onnx");
    let o = ogr(&[
        "export",
        "onnx",
        ckpt.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--episodes",
        "3",
        "--samples",
        "120",
    ]);
    assert!(o.status.success(), "{}", text(&o));

    let sample: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("sample.json")).unwrap()).unwrap();
    assert_eq!(sample["observations"].as_array().unwrap().len(), 120);
    let speed = sample["logits"]["speed"].as_array().unwrap();
    assert_eq!(speed[0].as_array().unwrap().len(), 5);
    assert_ne!(
        speed[0], speed[119],
        "different observations, different logits"
    );

    let c = check(&python, &out);
    assert!(c.status.success(), "{}", text(&c));
    let report: serde_json::Value = serde_json::from_slice(&c.stdout).unwrap();
    eprintln!("onnxruntime against ogr: {report}");
    assert_eq!(report["rows"], 120);
    for head in ogr_sim::ACTION_NAMES {
        let d = report["max_abs_diff"][head].as_f64().unwrap();
        assert!(d <= 1e-5, "{head}: {d}");
    }

    // The checker can fail: logits off by 1e-4 are caught.
    let mut wrong = sample.clone();
    let v = wrong["logits"]["lane_change"][7][2].as_f64().unwrap();
    wrong["logits"]["lane_change"][7][2] = serde_json::json!(v + 1e-4);
    std::fs::write(out.join("sample.json"), wrong.to_string()).unwrap();
    let c = check(&python, &out);
    assert_eq!(c.status.code(), Some(1), "{}", text(&c));

    // The model declares its input's width: a wrong one is refused by name.
    let probe = format!(
        "import numpy as np, onnxruntime as ort\n\
         s = ort.InferenceSession('{}', providers=['CPUExecutionProvider'])\n\
         s.run(None, {{'observation': np.zeros((2, 7), np.float32)}})",
        out.join("policy.onnx").display()
    );
    let o = Command::new(&python).args(["-c", &probe]).output().unwrap();
    assert!(!o.status.success());
    let msg = text(&o);
    assert!(
        msg.contains("observation") && msg.contains("Expected: 66"),
        "{msg}"
    );
}

#[test]
fn bad_input_is_refused_by_name() {
    let python = onnx_python();
    let tmp = tempfile::tempdir().unwrap();
    let missing = tmp.path().join("no-such-run");
    let o = ogr(&["export", "onnx", missing.to_str().unwrap(), "--out", "x"]);
    assert!(!o.status.success());
    assert!(text(&o).contains("no-such-run"), "{}", text(&o));

    let dqn = tmp.path().join("dqn");
    Learner::with_defaults(ogr_policy::Algorithm::Dqn, 66, &ogr_sim::ACTION_DIMS, 1)
        .unwrap()
        .save(&dqn)
        .unwrap();
    let o = ogr(&["export", "onnx", dqn.to_str().unwrap(), "--out", "x"]);
    assert!(!o.status.success());
    assert!(
        text(&o).contains("PPO policies only; this checkpoint is dqn"),
        "{}",
        text(&o)
    );

    let file = tmp.path().join("a-file");
    std::fs::write(&file, "").unwrap();
    let ppo = tmp.path().join("ppo");
    Ppo::new(PpoConfig::cleanrl(), 66, &ogr_sim::ACTION_DIMS, 1)
        .unwrap()
        .save(&ppo)
        .unwrap();
    let o = ogr(&[
        "export",
        "onnx",
        ppo.to_str().unwrap(),
        "--out",
        file.to_str().unwrap(),
        "--episodes",
        "1",
    ]);
    assert!(!o.status.success());
    assert!(
        text(&o).contains("exists and is not a directory"),
        "{}",
        text(&o)
    );

    let c = check(&python, tmp.path());
    assert_eq!(c.status.code(), Some(2));
    assert!(
        text(&c).contains("sample.json: no such file"),
        "{}",
        text(&c)
    );
}

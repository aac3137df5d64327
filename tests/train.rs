//! `ogr train`, `ogr eval`, `ogr inspect` as a user runs them, and a run killed mid-stage
//! that resumes to exactly the run it would have been.

use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

fn ogr() -> Command {
    let root = env!("CARGO_MANIFEST_DIR");
    let mut c = Command::new(env!("CARGO_BIN_EXE_ogr"));
    c.args(["--registry", &format!("{root}/observation_registry.toml")]);
    c
}

fn run(args: &[&str], cwd: &Path) -> (i32, String, String) {
    let out = ogr().args(args).current_dir(cwd).output().unwrap();
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

#[test]
fn train_then_eval_then_inspect() {
    let tmp = tempfile::tempdir().unwrap();
    let (code, out, err) = run(
        &["train", "--preset", "tiny", "--seed", "3", "--out", "r"],
        tmp.path(),
    );
    assert_eq!(code, 0, "{out}{err}");
    assert!(
        out.contains("stage 1: chose branch") || out.contains("stage 1: kept the policy"),
        "{out}"
    );
    assert!(out.contains("final policy (overtaking)"), "{out}");
    assert!(out.contains("| high |"), "{out}");
    assert!(out.contains("simulation"), "{out}");
    let dir = tmp.path().join("r");
    for f in [
        "config.toml",
        "memory.sqlite",
        "report.md",
        "plots/metrics.png",
    ] {
        assert!(dir.join(f).is_file(), "{f}");
    }
    let gifs = std::fs::read_dir(dir.join("clips/stage1"))
        .unwrap()
        .filter(|e| {
            e.as_ref()
                .unwrap()
                .path()
                .extension()
                .is_some_and(|x| x == "gif")
        })
        .count();
    assert_eq!(gifs, 2);

    let (code, out, err) = run(&["eval", "r", "--episodes", "3"], tmp.path());
    assert_eq!(code, 0, "{out}{err}");
    for row in ["| empty |", "| low |", "| medium |", "| high |"] {
        assert!(out.contains(row), "{out}");
    }
    assert!(out.contains("executor time per control step"), "{out}");
    let (code, out, err) = run(
        &[
            "eval",
            "r/checkpoints/initial",
            "--episodes",
            "1",
            "--scenario",
            "intersection-left",
        ],
        tmp.path(),
    );
    assert_eq!(code, 0, "{out}{err}");
    assert!(out.starts_with("intersection-left"), "{out}");

    let (code, out, err) = run(&["inspect", "r"], tmp.path());
    assert_eq!(code, 0, "{out}{err}");
    for s in [
        "== stage 1",
        "== stage 2",
        "plan: reward",
        "reward analysis:",
        "branch 1: reward [",
        "target test: SR",
        "choice: ",
    ] {
        assert!(out.contains(s), "{s} missing in\n{out}");
    }

    // Bad input is a clear error, not a panic.
    let (code, _, err) = run(
        &[
            "train",
            "--scenario",
            "roundabout",
            "--preset",
            "tiny",
            "--out",
            "x",
        ],
        tmp.path(),
    );
    assert_eq!(code, 2);
    assert!(
        err.contains("roundabout") && err.contains("intersection-left"),
        "{err}"
    );
    std::fs::write(tmp.path().join("bad.toml"), "branches = [1\n").unwrap();
    let (code, _, err) = run(&["train", "--config", "bad.toml", "--out", "y"], tmp.path());
    assert_eq!(code, 2);
    assert!(err.contains("bad.toml"), "{err}");
    let (code, _, err) = run(&["train", "--preset", "tiny", "--out", "r"], tmp.path());
    assert_eq!(code, 2);
    assert!(err.contains("already holds a run"), "{err}");
    let (code, _, err) = run(&["inspect", "nowhere"], tmp.path());
    assert_eq!(code, 2);
    assert!(err.contains("nowhere"), "{err}");
}

/// Every training episode: (stage, branch, episode, task, outcome, return bits).
fn episodes(dir: &Path) -> Vec<(u32, u32, u32, String, String, u64)> {
    let c = rusqlite::Connection::open(dir.join("memory.sqlite")).unwrap();
    let mut st = c
        .prepare("SELECT stage, branch, episode, task, outcome, return FROM episodes ORDER BY stage, branch, episode")
        .unwrap();
    st.query_map([], |r| {
        Ok((
            r.get(0)?,
            r.get(1)?,
            r.get(2)?,
            r.get(3)?,
            r.get(4)?,
            r.get::<_, f64>(5)?.to_bits(),
        ))
    })
    .unwrap()
    .map(Result::unwrap)
    .collect()
}

fn stage_episodes(dir: &Path, stage: u32) -> i64 {
    let Ok(c) = rusqlite::Connection::open_with_flags(
        dir.join("memory.sqlite"),
        rusqlite::OpenFlags::SQLITE_OPEN_READ_ONLY,
    ) else {
        return 0;
    };
    c.query_row(
        "SELECT COUNT(*) FROM episodes WHERE stage = ?1",
        [stage],
        |r| r.get(0),
    )
    .unwrap_or(0)
}

#[test]
fn a_run_killed_mid_stage_resumes_to_the_run_it_would_have_been() {
    let tmp = tempfile::tempdir().unwrap();
    // Three stages, long enough that the kill lands inside stage 2.
    std::fs::write(
        tmp.path().join("longer.toml"),
        "[schedule]\ntotal_episodes = 72\norchestrate_every = 24\nreward_every = 24\ncurriculum_every = 12\n",
    )
    .unwrap();
    let args = ["train", "--preset", "tiny", "--config", "longer.toml"];
    let (code, out, err) = run(&[&args[..], &["--out", "whole"]].concat(), tmp.path());
    assert_eq!(code, 0, "{out}{err}");

    let mut child = ogr()
        .args(args)
        .args(["--out", "killed"])
        .current_dir(tmp.path())
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let killed = tmp.path().join("killed");
    let t0 = Instant::now();
    while stage_episodes(&killed, 2) == 0 {
        assert!(
            t0.elapsed() < Duration::from_secs(120),
            "stage 2 never started"
        );
        assert!(
            child.try_wait().unwrap().is_none(),
            "the run ended before the kill"
        );
        std::thread::sleep(Duration::from_millis(5));
    }
    child.kill().unwrap();
    child.wait().unwrap();
    let stage1 = episodes(&killed)
        .into_iter()
        .filter(|e| e.0 == 1)
        .collect::<Vec<_>>();
    assert!(stage_episodes(&killed, 2) > 0);

    let (code, out, err) = run(&["train", "--resume", "killed"], tmp.path());
    assert_eq!(code, 0, "{out}{err}");
    assert!(out.contains("resuming"), "{out}");
    assert!(
        !out.contains("stage 1: chose"),
        "stage 1 is not run again:\n{out}"
    );
    let resumed = episodes(&killed);
    // Nothing lost, nothing doubled, and the same run as the uninterrupted one.
    assert_eq!(
        resumed
            .iter()
            .filter(|e| e.0 == 1)
            .cloned()
            .collect::<Vec<_>>(),
        stage1
    );
    assert_eq!(resumed, episodes(&tmp.path().join("whole")));
    let report = std::fs::read_to_string(killed.join("report.md")).unwrap();
    assert!(report.contains("### Stage 3") && report.contains("Final policy"));
}

/// The PPO update runs the actor's and the critic's epochs on two threads when a core is
/// spare (`ogr_policy::update_threads`); forced to one and to two threads, the same
/// seed trains the same episodes, bit for bit.
#[test]
fn the_update_threads_do_not_change_the_episodes() {
    let tmp = tempfile::tempdir().unwrap();
    for threads in ["one", "two"] {
        std::fs::write(
            tmp.path().join(format!("{threads}.toml")),
            format!("[ppo]\nupdate_threads = \"{threads}\"\n"),
        )
        .unwrap();
        let config = format!("{threads}.toml");
        let args = [
            "train", "--preset", "tiny", "--seed", "5", "--config", &config,
        ];
        let (code, stdout, err) = run(&[&args[..], &["--out", threads]].concat(), tmp.path());
        assert_eq!(code, 0, "{stdout}{err}");
        let saved = std::fs::read_to_string(tmp.path().join(threads).join("config.toml")).unwrap();
        assert!(
            saved.contains(&format!("update_threads = \"{threads}\"")),
            "{saved}"
        );
    }
    let (one, two) = (
        episodes(&tmp.path().join("one")),
        episodes(&tmp.path().join("two")),
    );
    assert!(one.len() >= 2 * 16, "{} episodes", one.len());
    assert_eq!(one, two);
}

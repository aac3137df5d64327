//! `ogr train`, `ogr eval`, `ogr inspect` as a user runs them, and a run killed mid-stage
//! that resumes to exactly the run it would have been.

mod closed_pipe;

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
    output(ogr().args(args).current_dir(cwd))
}

/// `ogr` as an installed binary runs it: no `--registry`, in `cwd`.
fn run_installed(args: &[&str], cwd: &Path) -> (i32, String, String) {
    output(
        Command::new(env!("CARGO_BIN_EXE_ogr"))
            .args(args)
            .current_dir(cwd),
    )
}

fn output(c: &mut Command) -> (i32, String, String) {
    let out = c.output().unwrap();
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

#[test]
fn train_then_eval_then_inspect() {
    // From an empty directory with no registry in it: the embedded one is used.
    let tmp = tempfile::tempdir().unwrap();
    let (code, out, err) = run_installed(
        &["train", "--preset", "tiny", "--seed", "3", "--out", "r"],
        tmp.path(),
    );
    assert_eq!(code, 0, "{out}{err}");
    let config = std::fs::read_to_string(tmp.path().join("r/config.toml")).unwrap();
    assert!(
        config.contains("[registry]\nsource = \"embedded\"\nsha256 = \""),
        "{config}"
    );
    let report = std::fs::read_to_string(tmp.path().join("r/report.md")).unwrap();
    assert!(
        report.contains("Observation registry: `embedded` (sha256 `"),
        "{report}"
    );
    assert!(
        out.contains("stage 1: chose branch") || out.contains("stage 1: kept the policy"),
        "{out}"
    );
    assert!(out.contains("final policy (overtaking)"), "{out}");
    assert!(out.contains("| high |"), "{out}");
    assert!(out.contains("simulation"), "{out}");
    let dir = tmp.path().join("r");
    // Where the result is: the summary names the checkpoint, the report and the
    // commands; the memory keeps the final table as printed, and every in-training
    // test its mean return.
    let c = rusqlite::Connection::open(dir.join("memory.sqlite")).unwrap();
    let (checkpoint, rows): (String, Vec<String>) = {
        let mut st = c
            .prepare("SELECT checkpoint, density, success_rate, collision_rate, timeout_rate, episodes FROM final_evaluations WHERE policy = 'final' ORDER BY id")
            .unwrap();
        let rows: Vec<(String, String)> = st
            .query_map([], |r| {
                Ok((
                    r.get(0)?,
                    format!(
                        "| {} | {:.1} | {:.1} | {:.1} | {} |",
                        r.get::<_, String>(1)?,
                        100.0 * r.get::<_, f64>(2)?,
                        100.0 * r.get::<_, f64>(3)?,
                        100.0 * r.get::<_, f64>(4)?,
                        r.get::<_, u32>(5)?
                    ),
                ))
            })
            .unwrap()
            .map(Result::unwrap)
            .collect();
        (rows[0].0.clone(), rows.into_iter().map(|r| r.1).collect())
    };
    assert_eq!(rows.len(), 4);
    for row in &rows {
        assert!(out.contains(row.as_str()), "{row} not in\n{out}");
    }
    assert!(checkpoint.starts_with("checkpoints/stage"), "{checkpoint}");
    assert!(
        out.contains(&format!(
            "final policy: {}",
            dir.join(&checkpoint).display()
        )) || out.contains(&format!("final policy: r/{checkpoint}")),
        "{out}"
    );
    for line in ["report:       ", "ogr eval ", "ogr sim render --policy "] {
        assert!(out.contains(line), "{line} missing in\n{out}");
    }
    let returns: Vec<f64> = c
        .prepare("SELECT mean_return FROM evaluations")
        .unwrap()
        .query_map([], |r| r.get(0))
        .unwrap()
        .map(Result::unwrap)
        .collect();
    assert!(
        !returns.is_empty() && returns.iter().all(|r| *r != 0.0 && r.is_finite()),
        "{returns:?}"
    );
    for f in [
        "config.toml",
        "memory.sqlite",
        "report.md",
        "plots/metrics.png",
    ] {
        assert!(dir.join(f).is_file(), "{f}");
    }
    // Learning curves and the logs they are drawn from: every branch of every stage.
    for f in [
        "plots/metrics.svg",
        "plots/components.png",
        "plots/learning.png",
        "plots/learning.svg",
        "plots/stage1-ppo.png",
        "plots/stage2-components.svg",
    ] {
        assert!(dir.join(f).is_file(), "{f}");
    }
    assert!(report.contains("## Learning curves"), "{report}");
    assert!(
        report.contains("![learning](plots/learning.png)"),
        "{report}"
    );
    let rd = ogr_engine::run_dir::RunDir::new(&dir);
    for stage in 1..=2i64 {
        for branch in 0..2 {
            check_branch_logs(&rd.branch_logs(stage as u32, branch));
        }
        // TensorBoard's run names (the directories) mark the branch the stage chose.
        let chosen: Option<i64> = c
            .query_row(
                "SELECT chosen_branch FROM stages WHERE stage = ?1",
                [stage],
                |r| r.get(0),
            )
            .unwrap();
        let mut marked: Vec<String> = std::fs::read_dir(dir.join(format!("logs/stage{stage}")))
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .filter(|n| n.ends_with("-chosen"))
            .collect();
        marked.sort();
        let expected: Vec<String> = chosen
            .map(|b| format!("branch{b}-chosen"))
            .into_iter()
            .collect();
        assert_eq!(marked, expected, "stage {stage}");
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
    #[cfg(unix)]
    closed_pipe::ends_quietly(&["inspect", "r"], tmp.path());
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
    let (code, _, err) = run_installed(
        &[
            "--registry",
            "no-such.toml",
            "train",
            "--preset",
            "tiny",
            "--out",
            "z",
        ],
        tmp.path(),
    );
    assert_eq!(code, 2);
    assert!(
        err.contains("cannot read the registry file no-such.toml") && !err.contains(":0:"),
        "{err}"
    );
    assert!(!tmp.path().join("z").exists());
}

/// A branch's `metrics.csv` has one row per update with the PPO figures and the
/// episode window, and its TensorBoard event file holds the same rows, CRCs intact.
fn check_branch_logs(logs: &Path) {
    use ogr_engine::scalars::csv::MetricsTable;
    use ogr_engine::scalars::tfevents::{read_events, FILE_VERSION};
    let table = MetricsTable::parse(&std::fs::read_to_string(logs.join("metrics.csv")).unwrap());
    assert!(!table.rows.is_empty(), "{}", logs.display());
    for column in [
        "time/total_timesteps",
        "time/episodes",
        "rollout/ep_rew_mean",
        "rollout/success_rate",
        "time/fps",
        "train/policy_gradient_loss",
        "train/approx_kl",
        "train/entropy_loss",
        "train/clip_fraction",
        "train/learning_rate",
        "train/explained_variance",
    ] {
        assert!(
            table.column(column).is_some(),
            "{column} in {}",
            logs.display()
        );
    }
    assert!(table
        .header
        .iter()
        .any(|h| h.starts_with("rollout/ep_rew/")));
    let file = std::fs::read_dir(logs)
        .unwrap()
        .map(|e| e.unwrap().path())
        .find(|p| p.to_string_lossy().contains("events.out.tfevents."))
        .expect("an event file");
    let events = read_events(&std::fs::read(file).unwrap()).unwrap();
    assert_eq!(events[0].file_version.as_deref(), Some(FILE_VERSION));
    assert_eq!(events.len(), table.rows.len() + 1);
    let steps = table.column("time/total_timesteps").unwrap();
    for ((e, step), row) in events[1..].iter().zip(steps).zip(&table.rows) {
        assert_eq!(Some(e.step as f64), step);
        // The event holds exactly the row's filled cells, with the same values.
        let cells: Vec<(String, f32)> = table
            .header
            .iter()
            .zip(row)
            .filter_map(|(h, v)| Some((h.clone(), (*v)? as f32)))
            .collect();
        let mut scalars = e.scalars.clone();
        scalars.sort_by(|a, b| a.0.cmp(&b.0));
        let mut cells = cells;
        cells.sort_by(|a, b| a.0.cmp(&b.0));
        assert_eq!(scalars, cells, "{}", logs.display());
    }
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

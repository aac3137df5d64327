//! A reward of one's own: `ogr train --reward FILE` trains every branch on it (checked
//! and audited first), and the trained policy is evaluated on one task (`ogr eval
//! --task`) and watched (`ogr sim render --policy`).

use super::common_ogr::ogr;
use super::example;
use std::path::Path;

/// Every branch reward file of a run, by name.
fn branch_rewards(run: &Path) -> Vec<(String, String)> {
    let mut files: Vec<(String, String)> = std::fs::read_dir(run.join("rewards"))
        .unwrap()
        .map(|e| {
            let p = e.unwrap().path();
            let name = p.file_name().unwrap().to_string_lossy().into_owned();
            (name, std::fs::read_to_string(&p).unwrap())
        })
        .collect();
    files.sort();
    files
}

/// The scripts the run's memory recorded.
fn recorded_scripts(run: &Path) -> Vec<String> {
    let c = rusqlite::Connection::open(run.join("memory.sqlite")).unwrap();
    let mut q = c.prepare("SELECT script FROM reward_scripts").unwrap();
    q.query_map([], |r| r.get::<_, String>(0))
        .unwrap()
        .map(Result::unwrap)
        .collect()
}

/// Frames of a GIF file, decoded.
fn gif_frames(path: &Path) -> usize {
    let mut decoder = gif::DecodeOptions::new()
        .read_info(std::fs::File::open(path).unwrap())
        .unwrap();
    let mut n = 0;
    while decoder.read_next_frame().unwrap().is_some() {
        n += 1;
    }
    n
}

#[test]
fn a_run_trained_on_a_reward_file_is_evaluated_and_watched_on_a_chosen_task() {
    let tmp = tempfile::tempdir().unwrap();
    let script = std::fs::read_to_string(example("overtaking.rhai")).unwrap();
    let file = tmp.path().join("my reward.rhai");
    std::fs::write(&file, &script).unwrap();
    let (code, out, err) = ogr(
        &[
            "train",
            "--preset",
            "tiny",
            "--seed",
            "3",
            "--reward",
            "my reward.rhai",
            "--out",
            "r",
        ],
        tmp.path(),
    );
    assert_eq!(code, 0, "{out}{err}");
    let run = tmp.path().join("r");
    // Every branch of every stage trained on the file, and the memory says so.
    let rewards = branch_rewards(&run);
    let names: Vec<&str> = rewards.iter().map(|(n, _)| n.as_str()).collect();
    assert_eq!(
        names,
        [
            "stage1-branch0.rhai",
            "stage1-branch1.rhai",
            "stage2-branch0.rhai",
            "stage2-branch1.rhai"
        ]
    );
    assert!(rewards.iter().all(|(_, text)| *text == script));
    let scripts = recorded_scripts(&run);
    assert_eq!(scripts.len(), 4);
    assert!(scripts.iter().all(|s| *s == script));
    // config.toml and report.md name the file; the run keeps its copy.
    let config = std::fs::read_to_string(run.join("config.toml")).unwrap();
    let absolute = file.display().to_string();
    assert!(
        config.contains(&format!(
            "[reward_file]\nsource = \"{absolute}\"\nsha256 = \""
        )),
        "{config}"
    );
    assert_eq!(
        std::fs::read_to_string(run.join("own_reward.rhai")).unwrap(),
        script
    );
    let report = std::fs::read_to_string(run.join("report.md")).unwrap();
    assert!(
        report.contains(&format!("Reward: the reward file `{absolute}` (sha256 `")),
        "{report}"
    );
    assert!(
        out.contains("watch it:     ogr sim render --policy"),
        "{out}"
    );
    let (code, story, err) = ogr(&["inspect", "r"], tmp.path());
    assert_eq!(code, 0, "{err}");
    assert!(
        story.contains(&format!("reward file {absolute} (sha256 ")),
        "{story}"
    );

    // One task: one row, named for it.
    let (code, out, err) = ogr(
        &["eval", "r", "--task", "high/mode2", "--episodes", "2"],
        tmp.path(),
    );
    assert_eq!(code, 0, "{out}{err}");
    let rows: Vec<&str> = out.lines().filter(|l| l.starts_with("| ")).collect();
    assert_eq!(rows.len(), 2, "{out}");
    assert!(rows[0].starts_with("| task |"), "{out}");
    assert!(rows[1].starts_with("| high/mode2 |"), "{out}");
    assert!(rows[1].ends_with("| 2 |"), "{out}");
    // A task of another scenario is refused with the run's own tasks.
    let (code, out, err) = ogr(&["eval", "r", "--task", "medium/left"], tmp.path());
    assert_eq!(code, 2, "{out}{err}");
    assert!(
        err.contains("--task medium/left is not a task of overtaking; its tasks are empty/mode0, empty/mode1,"),
        "{err}"
    );
    assert!(err.contains("high/mode2"), "{err}");

    // The trained policy drives the clip: one frame per step and the reset's.
    let (code, out, err) = ogr(
        &[
            "sim",
            "render",
            "--policy",
            "r",
            "--task",
            "high/mode2",
            "--seed",
            "5",
            "--out",
            "policy.gif",
        ],
        tmp.path(),
    );
    assert_eq!(code, 0, "{out}{err}");
    assert!(out.contains("driven by"), "{out}");
    let steps: usize = out
        .split(" frames over ")
        .nth(1)
        .and_then(|t| t.split(' ').next())
        .and_then(|n| n.parse().ok())
        .unwrap_or_else(|| panic!("no step count in {out}"));
    assert_eq!(
        gif_frames(&tmp.path().join("policy.gif")),
        steps + 1,
        "{out}"
    );
    // A bare checkpoint renders too, and a foreign task is refused.
    let (code, out, err) = ogr(
        &[
            "sim",
            "render",
            "--policy",
            "r/checkpoints/initial",
            "--task",
            "low/left",
            "--out",
            "x.png",
        ],
        tmp.path(),
    );
    assert_eq!(code, 2, "{out}{err}");
    assert!(err.contains("not a task of overtaking"), "{err}");

    // A resumed run trains on its own copy, whatever became of the file since: stage 2
    // left unfinished (as a killed process leaves it) is trained again on the copy.
    let c = rusqlite::Connection::open(run.join("memory.sqlite")).unwrap();
    c.execute("UPDATE stages SET completed = NULL WHERE stage = 2", [])
        .unwrap();
    drop(c);
    for b in 0..2 {
        std::fs::remove_file(run.join(format!("rewards/stage2-branch{b}.rhai"))).unwrap();
    }
    std::fs::write(&file, "fn reward(obs) { #{ other: obs.ego_speed } }\n").unwrap();
    let (code, out, err) = ogr(&["train", "--resume", "r"], tmp.path());
    assert_eq!(code, 0, "{out}{err}");
    assert!(
        out.contains("resuming") || err.contains("resuming"),
        "{out}{err}"
    );
    let rewards = branch_rewards(&run);
    assert_eq!(rewards.len(), 4);
    assert!(rewards.iter().all(|(_, text)| *text == script));
    assert!(recorded_scripts(&run).iter().all(|s| *s == script));
    // A copy that has changed is refused.
    std::fs::write(
        run.join("own_reward.rhai"),
        "fn reward(obs) { #{ a: 1.0 } }\n",
    )
    .unwrap();
    let (code, out, err) = ogr(&["train", "--resume", "r"], tmp.path());
    assert_ne!(code, 0, "{out}{err}");
    assert!(err.contains("has changed since the run started"), "{err}");
}

#[test]
fn a_webassembly_reward_file_trains_every_branch() {
    let tmp = tempfile::tempdir().unwrap();
    let wat = std::fs::read_to_string(example("overtaking.wat")).unwrap();
    let cfg = tmp.path().join("one.toml");
    // One stage is enough to see the language carried to the branches.
    std::fs::write(
        &cfg,
        "[schedule]\ntotal_episodes = 8\norchestrate_every = 8\nreward_every = 8\ncurriculum_every = 4\n",
    )
    .unwrap();
    let (code, out, err) = ogr(
        &[
            "train",
            "--preset",
            "tiny",
            "--config",
            "one.toml",
            "--reward",
            &example("overtaking.wat"),
            "--out",
            "w",
        ],
        tmp.path(),
    );
    assert_eq!(code, 0, "{out}{err}");
    let rewards = branch_rewards(&tmp.path().join("w"));
    let names: Vec<&str> = rewards.iter().map(|(n, _)| n.as_str()).collect();
    assert_eq!(names, ["stage1-branch0.wat", "stage1-branch1.wat"]);
    assert!(rewards.iter().all(|(_, text)| *text == wat));
}

#[test]
fn a_reward_file_that_fails_a_check_is_refused_before_training() {
    let tmp = tempfile::tempdir().unwrap();
    let train = |file: &str, text: &str| {
        std::fs::write(tmp.path().join(file), text).unwrap();
        let out = format!("run-{file}");
        let result = ogr(
            &["train", "--preset", "tiny", "--reward", file, "--out", &out],
            tmp.path(),
        );
        assert!(!tmp.path().join(&out).exists(), "{file}: a run was started");
        result
    };
    // A syntax error: the file's own line, with the excerpt.
    let (code, _, err) = train(
        "syntax.rhai",
        "fn reward(obs) {\n    let v = obs.ego_speed;\n    #{ speed: v + }\n}\n",
    );
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("syntax.rhai cannot train a run"), "{err}");
    assert!(err.contains("syntax.rhai:3:"), "{err}");
    assert!(err.contains("#{ speed: v + }"), "{err}");
    // A variable the registry lacks.
    let (code, _, err) = train(
        "missing.rhai",
        "fn reward(obs) {\n    #{ speed: obs.ego_sped }\n}\n",
    );
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("missing.rhai:2:"), "{err}");
    assert!(err.contains("`ego_sped` is not in the registry"), "{err}");
    assert!(err.contains("did you mean `ego_speed`?"), "{err}");
    // A reward that pays for crashing: the audit's verdict and table.
    let (code, _, err) = train(
        "crash.rhai",
        "fn reward(obs) {\n    #{ crash: if obs.collision { 50.0 } else { 0.0 } }\n}\n",
    );
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("crash.rhai fails the reward audit"), "{err}");
    assert!(err.contains("collision"), "{err}");
    // A file that is not there.
    let (code, _, err) = ogr(
        &[
            "train",
            "--preset",
            "tiny",
            "--reward",
            "nowhere.rhai",
            "--out",
            "n",
        ],
        tmp.path(),
    );
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("nowhere.rhai"), "{err}");
    assert!(!tmp.path().join("n").exists());
}

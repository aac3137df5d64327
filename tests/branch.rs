//! `ogr branch run DIR`: a branch job taken from a finished run and run again in its
//! own process writes the same outputs as the stage loop's in-process run of it; a
//! directory that is no job is refused with an error naming it.

#[path = "common/runs.rs"]
mod runs;

use std::path::Path;

#[path = "common/ogr.rs"]
mod common_ogr;

/// `ogr ARGS` in `cwd`: its exit status and its stdout and stderr together.
fn ogr(cwd: &Path, args: &[&str]) -> (i32, String) {
    let (code, out, err) = common_ogr::ogr(args, cwd);
    (code, format!("{out}{err}"))
}

fn copy_dir(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).unwrap();
    for e in std::fs::read_dir(from).unwrap() {
        let e = e.unwrap();
        let dst = to.join(e.file_name());
        if e.path().is_dir() {
            copy_dir(&e.path(), &dst);
        } else {
            std::fs::copy(e.path(), dst).unwrap();
        }
    }
}

/// `output.json` without its timings (which differ from process to process).
fn output(dir: &Path) -> serde_json::Value {
    let text = std::fs::read_to_string(dir.join("out/output.json")).unwrap();
    let mut v: serde_json::Value = serde_json::from_str(&text).unwrap();
    for k in [
        "times",
        "policy_time",
        "update_time",
        "agent_time",
        "test_time",
        "render_time",
        "wall",
    ] {
        assert!(v.get(k).is_some(), "output.json has no {k}");
        v[k] = serde_json::Value::Null;
    }
    v
}

#[test]
fn a_job_run_again_by_ogr_branch_run_writes_the_same_outputs() {
    let tmp = tempfile::tempdir().unwrap();
    let (code, out) = ogr(
        tmp.path(),
        &["train", "--preset", "tiny", "--seed", "4", "--out", "r"],
    );
    assert_eq!(code, 0, "{out}");
    // Stage 2 branch 1: it trains from stage 1's choice and regenerates its curriculum.
    let job = tmp.path().join("r/jobs/stage2/branch1");
    let again = tmp.path().join("again");
    std::fs::create_dir_all(&again).unwrap();
    for f in ["job.json", "config.toml", "registry.toml"] {
        std::fs::copy(job.join(f), again.join(f)).unwrap();
    }
    copy_dir(&job.join("parent"), &again.join("parent"));
    let (code, out) = ogr(tmp.path(), &["branch", "run", "again"]);
    assert_eq!(code, 0, "{out}");
    assert!(out.contains("branch 1: 8 training episode(s)"), "{out}");
    let memory = |d: &Path| d.join("out/memory.sqlite");
    runs::assert_same(&memory(&job), &memory(&again));
    assert_eq!(output(&job), output(&again));
    // The clips the job wrote are the ones the run recorded (moved into the run).
    let clip = again.join("out/clips/stage2/branch1-clip0.gif");
    let recorded = tmp.path().join("r/clips/stage2/branch1-clip0.gif");
    assert_eq!(
        std::fs::read(clip).unwrap(),
        std::fs::read(recorded).unwrap()
    );
    // The run's own memory holds the job's episodes, in the job's order.
    let c = rusqlite::Connection::open(tmp.path().join("r/memory.sqlite")).unwrap();
    let n: i64 = c
        .query_row(
            "SELECT COUNT(*) FROM episodes WHERE stage = 2 AND branch = 1",
            [],
            |r| r.get(0),
        )
        .unwrap();
    assert_eq!(n, 8);
}

#[test]
fn a_directory_that_is_no_job_is_refused_by_name() {
    let tmp = tempfile::tempdir().unwrap();
    let (code, out) = ogr(tmp.path(), &["branch", "run", "nothing"]);
    assert_eq!(code, 2, "{out}");
    assert!(out.contains("nothing holds no job.json"), "{out}");
    assert!(!out.contains("panicked"), "{out}");
    std::fs::create_dir_all(tmp.path().join("bad")).unwrap();
    std::fs::write(tmp.path().join("bad/job.json"), "{\"stage\": \"one\"}").unwrap();
    let (code, out) = ogr(tmp.path(), &["branch", "run", "bad"]);
    assert_eq!(code, 2, "{out}");
    assert!(out.contains("bad/job.json: invalid type"), "{out}");
    assert!(!out.contains("panicked"), "{out}");
}

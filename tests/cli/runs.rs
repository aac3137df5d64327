//! One writer per run directory, and a stop that says how to resume.

use super::common_ogr::ogr;
use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

fn completed_stages(dir: &Path) -> i64 {
    let Ok(c) = rusqlite::Connection::open_with_flags(
        dir.join("memory.sqlite"),
        rusqlite::OpenFlags::SQLITE_OPEN_READ_ONLY,
    ) else {
        return 0;
    };
    c.query_row(
        "SELECT COUNT(*) FROM stages WHERE completed IS NOT NULL",
        [],
        |r| r.get(0),
    )
    .unwrap_or(0)
}

#[cfg(unix)]
#[test]
fn a_live_run_refuses_a_second_writer_and_a_stop_says_how_to_resume() {
    let tmp = tempfile::tempdir().unwrap();
    // Three stages: long enough to be caught after its first.
    std::fs::write(
        tmp.path().join("longer.toml"),
        "[schedule]\ntotal_episodes = 72\norchestrate_every = 24\nreward_every = 24\ncurriculum_every = 12\n",
    )
    .unwrap();
    let root = env!("CARGO_MANIFEST_DIR");
    let mut child = Command::new(env!("CARGO_BIN_EXE_ogr"))
        .args(["--registry", &format!("{root}/observation_registry.toml")])
        .args(["train", "--preset", "tiny", "--config", "longer.toml"])
        .args(["--out", "r"])
        .current_dir(tmp.path())
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let run = tmp.path().join("r");
    let t0 = Instant::now();
    while completed_stages(&run) == 0 {
        assert!(
            t0.elapsed() < Duration::from_secs(120),
            "stage 1 never ended"
        );
        assert!(child.try_wait().unwrap().is_none(), "the run ended early");
        std::thread::sleep(Duration::from_millis(5));
    }
    let holder = format!("PID {}", child.id());
    let rows = |dir: &Path| {
        rusqlite::Connection::open(dir.join("memory.sqlite"))
            .unwrap()
            .query_row("SELECT COUNT(*) FROM episodes WHERE stage = 1", [], |r| {
                r.get::<_, i64>(0)
            })
            .unwrap()
    };
    let stage1 = rows(&run);
    for second in [
        &["train", "--resume", "r"][..],
        &["train", "--preset", "tiny", "--out", "r"][..],
    ] {
        let t = Instant::now();
        let (code, out, err) = ogr(second, tmp.path());
        assert_eq!(code, 2, "{second:?} was not refused:\n{out}{err}");
        assert!(
            err.contains(&holder),
            "{second:?} does not name the holder:\n{err}"
        );
        // Refused before the memory is opened: nothing of the run was resumed (the
        // backend line a resume prints first is not the engine's "resuming … after
        // stage N").
        assert!(!out.contains("after stage"), "{out}");
        assert!(t.elapsed() < Duration::from_secs(10), "refused at once");
    }
    assert!(
        child.try_wait().unwrap().is_none(),
        "the first writer runs on"
    );
    assert_eq!(rows(&run), stage1, "the refused writers touched nothing");

    // SAFETY: sends SIGINT to the child this test started, by its PID.
    assert_eq!(unsafe { libc::kill(child.id() as i32, libc::SIGINT) }, 0);
    let out = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(130), "{err}");
    assert!(err.contains("interrupted: stage"), "{err}");
    assert!(err.contains(" of 3 "), "{err}");
    assert!(err.contains("resume with: ogr train --resume r\n"), "{err}");

    // The lock died with the process: the run resumes at once, and finishes.
    let (code, out, err) = ogr(&["train", "--resume", "r"], tmp.path());
    assert_eq!(code, 0, "{out}{err}");
    assert!(out.contains("resuming"), "{out}");
    assert_eq!(completed_stages(&run), 3);
}

#[test]
fn resume_refuses_settings_it_would_ignore() {
    let tmp = tempfile::tempdir().unwrap();
    for flag in [
        &["--seed", "3"][..],
        &["--preset", "paper"][..],
        &["--scenario", "merging"][..],
        &["--config", "x.toml"][..],
        &["--out", "elsewhere"][..],
    ] {
        let args = [&["train", "--resume", "r"][..], flag].concat();
        let (code, _, err) = ogr(&args, tmp.path());
        assert_eq!(code, 2, "{flag:?}: {err}");
        assert!(err.contains("cannot be used with"), "{flag:?}: {err}");
        assert!(err.contains(flag[0]), "{flag:?}: {err}");
    }
}

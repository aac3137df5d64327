//! `ogr bench train --quick` as a user runs it: a short slice of the paper preset that
//! prints episodes per second and the phase split.

use std::process::Command;

#[test]
fn bench_train_prints_episodes_per_second_and_every_phase() {
    let tmp = tempfile::tempdir().unwrap();
    let root = env!("CARGO_MANIFEST_DIR");
    let out = Command::new(env!("CARGO_BIN_EXE_ogr"))
        .args(["--registry", &format!("{root}/observation_registry.toml")])
        .args(["bench", "train", "--quick", "--out", "run"])
        .current_dir(tmp.path())
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{text}{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(
        text.contains("1 stage × 2 branch(es) × 10 episodes of the paper preset"),
        "{text}"
    );
    let figure = |unit: &str| {
        let words: Vec<&str> = text.split_whitespace().collect();
        words
            .windows(2)
            .find(|w| w[1] == unit)
            .and_then(|w| w[0].parse::<f64>().ok())
            .unwrap_or_else(|| panic!("no `{unit}` figure in {text}"))
    };
    assert!(figure("episodes/s") > 0.0, "{text}");
    for phase in [
        "MPC",
        "simulation without MPC",
        "reward",
        "policy forward",
        "PPO updates",
    ] {
        assert!(text.contains(phase), "{phase} missing from {text}");
    }
    // --out keeps the run: its memory holds the episodes the figure counts, at least
    // 10 per branch (branches train whole rollouts).
    let c = rusqlite::Connection::open(tmp.path().join("run/memory.sqlite")).unwrap();
    let n: i64 = c
        .query_row("SELECT COUNT(*) FROM episodes", [], |r| r.get(0))
        .unwrap();
    assert_eq!(n as f64, figure("training"), "{text}");
    let fewest: i64 = c
        .query_row(
            "SELECT MIN(n) FROM (SELECT COUNT(*) AS n FROM episodes GROUP BY branch)",
            [],
            |r| r.get(0),
        )
        .unwrap();
    let branches: i64 = c
        .query_row("SELECT COUNT(DISTINCT branch) FROM episodes", [], |r| {
            r.get(0)
        })
        .unwrap();
    assert_eq!(branches, 2);
    assert!(fewest >= 10, "{fewest} episodes in a branch");
}

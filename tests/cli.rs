//! End-to-end tests of the `ogr` binary on the shipped registry and examples.

mod closed_pipe;
#[path = "cli/config.rs"]
mod config;
#[path = "cli/first_hour.rs"]
mod first_hour;
#[path = "cli/numbers.rs"]
mod numbers;
#[path = "cli/own_reward.rs"]
mod own_reward;
#[path = "cli/rewards.rs"]
mod rewards;
#[path = "cli/runs.rs"]
mod runs;
#[path = "cli/scenarios.rs"]
mod scenarios;

use std::process::Command;

#[path = "common/ogr.rs"]
mod common_ogr;
use common_ogr::ogr;

fn example(name: &str) -> String {
    format!("{}/examples/rewards/{name}", env!("CARGO_MANIFEST_DIR"))
}

#[test]
fn the_shipped_registry_is_valid_against_the_simulator() {
    let dir = tempfile::tempdir().unwrap();
    let (code, out, err) = ogr(&["registry", "check"], dir.path());
    assert_eq!(code, 0, "{out}{err}");
    assert!(out.contains("speed_ratio"));
    assert!(out.contains("variables, valid"));
}

#[test]
fn without_a_registry_file_the_embedded_one_is_checked() {
    let dir = tempfile::tempdir().unwrap();
    let out = Command::new(env!("CARGO_BIN_EXE_ogr"))
        .args(["registry", "check"])
        .current_dir(dir.path())
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{text}");
    assert!(text.contains("\nembedded: "), "{text}");
    assert!(text.contains(" variables, valid (sha256 "), "{text}");
}

#[test]
fn registry_check_reports_every_problem_with_file_and_line() {
    let dir = tempfile::tempdir().unwrap();
    let bad = dir.path().join("bad.toml");
    std::fs::write(&bad, "[[variable]]\nname = \"a\"\ntype = \"double\"\nunit = \"-\"\nrange = [2.0, 1.0]\ndescription = \"a\"\nsource = \"nope\"\n").unwrap();
    let (code, _, err) = ogr(&["registry", "check", bad.to_str().unwrap()], dir.path());
    assert_eq!(code, 1);
    assert!(err.contains("3 problems"), "{err}");
    assert!(
        err.contains("bad.toml:3: variable `a`, field `type`"),
        "{err}"
    );
    assert!(
        err.contains("bad.toml:7: variable `a`, field `source`: unknown source signal `nope`"),
        "{err}"
    );
}

#[test]
fn the_example_reward_passes_its_cases() {
    let dir = tempfile::tempdir().unwrap();
    let (code, out, err) = ogr(
        &[
            "reward",
            "test",
            &example("overtaking.rhai"),
            "--cases",
            &example("overtaking.cases.toml"),
        ],
        dir.path(),
    );
    assert_eq!(code, 0, "{out}{err}");
    assert!(out.contains("6 passed, 0 failed"), "{out}");
}

#[test]
fn a_failing_case_is_reported_and_fails_the_command() {
    let dir = tempfile::tempdir().unwrap();
    let cases = dir.path().join("cases.toml");
    std::fs::write(&cases, "[[case]]\nname = \"wrong on purpose\"\nobs = { ego_speed = 25.0, speed_limit = 25.0, distance_to_goal = 1.0, route_length = 2.0 }\nexpect.speed = 3.0\nexpect.nonexistent = 0.0\n\n[[case]]\nname = \"missing value\"\nobs = {}\n").unwrap();
    let (code, out, _) = ogr(
        &[
            "reward",
            "test",
            &example("overtaking.rhai"),
            "--cases",
            cases.to_str().unwrap(),
        ],
        dir.path(),
    );
    assert_eq!(code, 1);
    assert!(out.contains("FAIL  wrong on purpose"), "{out}");
    assert!(out.contains("speed: expected = 3, got 0.5"), "{out}");
    assert!(
        out.contains("the reward has no component `nonexistent`"),
        "{out}"
    );
    assert!(
        out.contains("obs.speed_limit: not given, and the registry has no default"),
        "{out}"
    );
    assert!(
        !out.contains("obs.lane_count"),
        "the script does not read lane_count: {out}"
    );
    assert!(out.contains("0 passed, 2 failed"), "{out}");
}

#[test]
fn reward_check_shows_a_caret_under_a_syntax_error() {
    let dir = tempfile::tempdir().unwrap();
    let script = dir.path().join("broken.rhai");
    std::fs::write(
        &script,
        "fn reward(obs) {\n    let x = obs.ego_speed +;\n    #{ a: x }\n}\n",
    )
    .unwrap();
    let (code, _, err) = ogr(&["reward", "check", script.to_str().unwrap()], dir.path());
    assert_eq!(code, 1);
    assert!(err.contains("broken.rhai:2:"), "{err}");
    assert!(err.contains("   2 |     let x = obs.ego_speed +;"), "{err}");
    assert!(err.contains('^'), "{err}");
}

#[test]
fn a_module_naming_paths_as_variables_files_nothing_outside_the_reviews_directory() {
    let dir = tempfile::tempdir().unwrap();
    let work = dir.path().join("work");
    std::fs::create_dir(&work).unwrap();
    let abs = dir.path().join("abs");
    let module = work.join("m.wat");
    std::fs::write(
        &module,
        format!(
            "(module (import \"obs\" \"../escaped\" (func (result f64))) (import \"obs\" \"{}\" (func (result f64))) (import \"obs\" \"fine_name\" (func (result f64))) (func (export \"reward\")))",
            abs.display()
        ),
    )
    .unwrap();
    let (code, out, err) = ogr(
        &[
            "--reviews",
            "reviews",
            "reward",
            "check",
            "m.wat",
            "--request",
        ],
        &work,
    );
    assert_eq!(code, 3, "{out}{err}");
    assert!(err.contains("cannot name a review request file"), "{err}");
    assert!(out.contains("filed review request fine_name-"), "{out}");
    // Only the one honest request exists, inside reviews/.
    let mut files = Vec::new();
    let mut dirs = vec![dir.path().to_path_buf()];
    while let Some(d) = dirs.pop() {
        for e in std::fs::read_dir(d).unwrap().flatten() {
            if e.path().is_dir() {
                dirs.push(e.path());
            } else {
                files.push(e.path());
            }
        }
    }
    files.retain(|f| f != &module);
    assert_eq!(files.len(), 1, "{files:?}");
    assert!(files[0].starts_with(work.join("reviews")), "{files:?}");
}

#[test]
fn missing_variables_become_review_requests_that_accept_only_after_the_registry_has_them() {
    let dir = tempfile::tempdir().unwrap();
    let (code, out, _) = ogr(
        &[
            "reward",
            "check",
            &example("needs_lateral_accel.rhai"),
            "--request",
            "--origin",
            "stage 1, branch 2",
        ],
        dir.path(),
    );
    assert_eq!(code, 3, "{out}");
    assert!(out.contains("missing:  lateral_accel"), "{out}");
    let id = out
        .lines()
        .find_map(|l| l.strip_prefix("filed review request "))
        .unwrap()
        .split(' ')
        .next()
        .unwrap()
        .to_string();

    let (_, list, _) = ogr(&["review", "list"], dir.path());
    assert!(list.contains(&id) && list.contains("pending"), "{list}");
    let (_, show, _) = ogr(&["review", "show", &id], dir.path());
    assert!(show.contains("type float, unit m/s^2"), "{show}");
    assert!(show.contains("origin:    stage 1, branch 2"), "{show}");

    let (code, _, err) = ogr(&["review", "accept", &id], dir.path());
    assert_eq!(code, 2);
    assert!(err.contains("does not define `lateral_accel` yet"), "{err}");

    // The maintainer exposes the signal in a copy of the registry, then accepts.
    let root = env!("CARGO_MANIFEST_DIR");
    let mut registry =
        std::fs::read_to_string(format!("{root}/observation_registry.toml")).unwrap();
    registry.push_str("\n[[variable]]\nname = \"lateral_accel\"\ntype = \"float\"\nunit = \"m/s^2\"\nrange = [-15.0, 15.0]\ndescription = \"Lateral acceleration of the ego.\"\ndefault = 0.0\nsource = \"lateral_accel\"\n");
    let extended = dir.path().join("registry.toml");
    std::fs::write(&extended, registry).unwrap();
    let out = Command::new(env!("CARGO_BIN_EXE_ogr"))
        .args([
            "--registry",
            extended.to_str().unwrap(),
            "review",
            "accept",
            &id,
            "--comment",
            "exposed",
        ])
        .current_dir(dir.path())
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{text}{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(text.contains("needs_lateral_accel.rhai"), "{text}");
}

#[test]
fn bench_prints_figures_for_both_runtimes() {
    let dir = tempfile::tempdir().unwrap();
    for script in ["overtaking.rhai", "overtaking.wat"] {
        let (code, out, err) = ogr(
            &["reward", "bench", &example(script), "--seconds", "0.05"],
            dir.path(),
        );
        assert_eq!(code, 0, "{out}{err}");
        assert!(out.contains("ns per evaluation"), "{out}");
        assert!(out.contains("compile:"), "{out}");
    }
}

#[test]
fn sim_render_writes_a_gif_for_each_scenario() {
    let dir = tempfile::tempdir().unwrap();
    // Every name `ogr train` takes, and the bare `intersection`.
    for (scenario, task) in [
        ("overtaking", "low/mode1"),
        ("merging", "medium/mode0"),
        ("intersection-left", "low/left"),
        ("intersection-straight", "medium/straight"),
        ("intersection-right", "high/right"),
        ("intersection", "low/left"),
    ] {
        let out = dir.path().join(format!("{scenario}.gif"));
        let (code, stdout, err) = ogr(
            &[
                "sim",
                "render",
                "--scenario",
                scenario,
                "--task",
                task,
                "--seed",
                "3",
                "--steps",
                "40",
                "--out",
                out.to_str().unwrap(),
            ],
            dir.path(),
        );
        assert_eq!(code, 0, "{stdout}{err}");
        let bytes = std::fs::read(&out).unwrap();
        assert_eq!(&bytes[..6], b"GIF89a");
        // Plain words, no Rust Debug names (`None`, `Some(…)`) nor "1 frames".
        assert!(
            stdout.contains("41 frames over 40 steps")
                && !stdout.contains("None")
                && !stdout.contains("Some("),
            "{stdout}"
        );
    }
    let (code, _, err) = ogr(
        &[
            "sim",
            "render",
            "--scenario",
            "roundabout",
            "--task",
            "low/mode1",
            "--out",
            "x.gif",
        ],
        dir.path(),
    );
    assert_ne!(code, 0);
    assert!(err.contains("roundabout"), "{err}");
}

#[test]
fn agents_demo_shows_a_reward_generator_round_that_parses() {
    let dir = tempfile::tempdir().unwrap();
    let (code, out, err) = ogr(
        &[
            "agents",
            "demo",
            "--role",
            "reward-generator",
            "--seed",
            "3",
        ],
        dir.path(),
    );
    assert_eq!(code, 0, "{out}{err}");
    assert!(out.contains("== reply") && out.contains("```rhai"), "{out}");
    assert!(out.contains("== parsed"), "{out}");
    let (code, _, err) = ogr(&["agents", "demo", "--role", "poet"], dir.path());
    assert_eq!(code, 2);
    assert!(err.contains("poet"), "{err}");
}

#[test]
fn reward_check_and_bench_report_the_compiled_form() {
    let dir = tempfile::tempdir().unwrap();
    let (code, out, err) = ogr(
        &["reward", "check", &example("overtaking.rhai")],
        dir.path(),
    );
    assert_eq!(code, 0, "{out}{err}");
    assert!(out.contains("runtime:  rhai (compiled wasm)"), "{out}");
    assert!(out.contains("compiled: yes"), "{out}");

    // A `while` loop keeps a script out of the subset: it runs, and says why it is not
    // compiled (loops over constant ranges are unrolled and compiled).
    let looping = dir.path().join("looping.rhai");
    std::fs::write(
        &looping,
        "fn reward(obs) {\n    let s = 0.0;\n    while s < 3.0 { s += 1.0 + obs.ego_speed; }\n    #{ a: s }\n}\n",
    )
    .unwrap();
    let (code, out, err) = ogr(&["reward", "check", looping.to_str().unwrap()], dir.path());
    assert_eq!(code, 0, "{out}{err}");
    assert!(
        out.contains("compiled: no, because it is not in lowered form"),
        "{out}"
    );

    let (code, out, err) = ogr(
        &[
            "reward",
            "bench",
            &example("overtaking.rhai"),
            "--seconds",
            "0.05",
        ],
        dir.path(),
    );
    assert_eq!(code, 0, "{out}{err}");
    for form in [
        "rhai (compiled wasm)",
        "rhai (lowered)",
        "rhai (straight line)",
    ] {
        assert!(
            out.lines()
                .any(|l| l.contains(form) && l.contains("ns per evaluation")),
            "{form}: {out}"
        );
    }
    assert!(out.contains("x rhai (compiled wasm)"), "{out}");
}

#[cfg(unix)]
#[test]
fn a_closed_pipe_ends_a_command_quietly() {
    let dir = tempfile::tempdir().unwrap();
    closed_pipe::ends_quietly(&["registry", "check"], dir.path());
    closed_pipe::ends_quietly(
        &[
            "reward",
            "bench",
            &example("overtaking.rhai"),
            "--seconds",
            "0.05",
        ],
        dir.path(),
    );
}

/// `ogr bench train --quick`: a short slice of the paper preset that prints episodes per
/// second and the phase split.
#[test]
fn bench_train_prints_episodes_per_second_and_every_phase() {
    let tmp = tempfile::tempdir().unwrap();
    let (code, text, err) = ogr(&["bench", "train", "--quick", "--out", "run"], tmp.path());
    assert_eq!(code, 0, "{text}{err}");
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

//! `ogr train --config FILE` errors point at the user's own file and line.

use super::common_ogr::ogr;

/// `ogr train --preset tiny --config NAME` with `text` in NAME: its status and stderr.
fn train_with(name: &str, text: &str) -> (i32, String) {
    let tmp = tempfile::tempdir().unwrap();
    std::fs::write(tmp.path().join(name), text).unwrap();
    let (code, _, err) = ogr(
        &["train", "--preset", "tiny", "--config", name, "--out", "r"],
        tmp.path(),
    );
    assert!(!tmp.path().join("r").exists(), "nothing written: {err}");
    (code, err)
}

#[test]
fn a_misspelt_field_is_shown_at_its_own_line_with_a_suggestion_and_the_list_once() {
    let (code, err) = train_with("typo.toml", "branchs = 3\n");
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("typo.toml:1 (`branchs = 3`)"), "{err}");
    assert!(err.contains("did you mean `branches`?"), "{err}");
    assert_eq!(err.matches("`scenario`").count(), 1, "listed once: {err}");

    let five = "# a longer override\nseed = 4\n\n[schedule]\ntotal_episod = 48\n";
    let (code, err) = train_with("five.toml", five);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("five.toml:5 (`total_episod = 48`)"), "{err}");
    assert!(err.contains("did you mean `total_episodes`?"), "{err}");
}

#[test]
fn a_wrong_type_or_value_is_shown_at_its_own_line_and_said_once() {
    let (code, err) = train_with("t.toml", "# seed\n\nseed = \"seven\"\n");
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("t.toml:3 (`seed = \"seven\"`)"), "{err}");

    let (code, err) = train_with("zero.toml", "seed = 1\nbranches = 0\n");
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("zero.toml:2 (`branches = 0`)"), "{err}");
    assert_eq!(
        err.matches("must be at least 1").count(),
        1,
        "said once: {err}"
    );

    let (code, err) = train_with("syntax.toml", "seed = 1\nbranches = = 2\n");
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("syntax.toml:2"), "{err}");
}

/// A choice the command line names (a preset, a method, an executor, a simulator, a
/// backend, an experiment, a controller, a scenario) is parsed by clap into its type:
/// a misspelt one is refused before anything runs, naming the option and every
/// allowed value.
#[test]
fn a_misspelt_choice_is_refused_with_the_option_and_the_allowed_values() {
    let tmp = tempfile::tempdir().unwrap();
    let cases: [(&[&str], &str, &[&str]); 8] = [
        (
            &["train", "--preset", "huge"],
            "'huge' for '--preset <PRESET>'",
            &["tiny", "quick", "paper"],
        ),
        (
            &["train", "--simulator", "carla"],
            "'carla' for '--simulator <SIMULATOR>'",
            &["ogr", "highway-env", "highway-env-meta", "metadrive"],
        ),
        (
            &["train", "--executor", "slurm"],
            "'slurm' for '--executor <EXECUTOR>'",
            &["local", "ray"],
        ),
        (
            &["train", "--vlm", "gpt"],
            "'gpt' for '--vlm <VLM>'",
            &["heuristic", "openai", "replay"],
        ),
        (
            &["train", "--scenario", "intersection"],
            "'intersection' for '--scenario <SCENARIO>'",
            &["intersection-left", "intersection-right"],
        ),
        (
            &["experiment", "tabel1"],
            "'tabel1' for '<NAME>'",
            &["table1", "generalization", "timing"],
        ),
        (
            &["experiment", "table1", "--methods", "ogr,vanila-ppo"],
            "'vanila-ppo' for '--methods <METHODS>'",
            &["vanilla-ppo", "ogr-no-orchestrator", "learning-flow"],
        ),
        (
            &["reward", "audit", "x.rhai", "--controller", "pid"],
            "'pid' for '--controller <CONTROLLER>'",
            &["mpc", "pure-pursuit"],
        ),
    ];
    for (args, what, allowed) in cases {
        let (code, out, err) = ogr(args, tmp.path());
        assert_eq!(code, 2, "{args:?}: {err}");
        assert!(out.is_empty(), "{args:?}: nothing ran: {out}");
        assert!(err.contains(what), "{args:?}: {err}");
        for name in allowed {
            assert!(err.contains(name), "{args:?} lists `{name}`: {err}");
        }
    }
    assert_eq!(
        std::fs::read_dir(tmp.path()).unwrap().count(),
        0,
        "nothing written"
    );
}

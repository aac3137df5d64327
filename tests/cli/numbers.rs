//! Numbers on the command line are checked, each refused with what it must be (never
//! clap's "unexpected argument" for a negative one, never accepted as a silent zero).

use super::common_ogr::ogr;

#[test]
fn a_seed_count_or_interval_out_of_range_is_refused_naming_the_option() {
    let tmp = tempfile::tempdir().unwrap();
    let render = [
        "sim",
        "render",
        "--scenario",
        "overtaking",
        "--task",
        "low/mode0",
        "--out",
        "x.gif",
    ];
    let with = |extra: &[&'static str]| -> Vec<&'static str> {
        render
            .iter()
            .copied()
            .chain(extra.iter().copied())
            .collect()
    };
    let cases: Vec<(Vec<&str>, &str, &str)> = vec![
        (
            vec!["train", "--preset", "tiny", "--seed", "-5"],
            "'-5' for '--seed",
            "a seed is a whole number from 0",
        ),
        (
            with(&["--seed", "-1"]),
            "'-1' for '--seed",
            "a seed is a whole number from 0",
        ),
        (
            with(&["--seed", "many"]),
            "'many' for '--seed",
            "is not a whole number",
        ),
        (
            with(&["--steps", "0"]),
            "'0' for '--steps",
            "it must be at least 1",
        ),
        (
            with(&["--steps", "-3"]),
            "'-3' for '--steps",
            "it must be at least 1",
        ),
        (
            vec!["eval", "r", "--decision-interval", "0"],
            "'0' for '--decision-interval",
            "from 1 to 50",
        ),
        (
            vec!["eval", "r", "--decision-interval", "999"],
            "'999' for '--decision-interval",
            "from 1 to 50",
        ),
        (
            vec!["eval", "r", "--seed", "-2"],
            "'-2' for '--seed",
            "a seed is a whole number from 0",
        ),
        (
            vec!["agents", "demo", "--role", "scorer", "--seed", "-2"],
            "'-2' for '--seed",
            "from 0",
        ),
        (
            vec!["bench", "train", "--seed", "-2"],
            "'-2' for '--seed",
            "from 0",
        ),
        (
            vec!["experiment", "table1", "--seed", "-2"],
            "'-2' for '--seed",
            "from 0",
        ),
    ];
    for (args, option, rule) in cases {
        let (code, out, err) = ogr(&args, tmp.path());
        assert_eq!(code, 2, "{args:?}: {out}{err}");
        assert!(
            err.contains(&format!("invalid value {option}")),
            "{args:?}: {err}"
        );
        assert!(err.contains(rule), "{args:?}: {err}");
        assert!(!err.contains("unexpected argument"), "{args:?}: {err}");
    }
    assert!(!tmp.path().join("x.gif").exists());
}

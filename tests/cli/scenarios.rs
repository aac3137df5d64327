//! `ogr scenario check`, `ogr scenario show` and `--scenario-file` of `ogr sim render`,
//! `ogr train` and `ogr eval`, on the shipped example
//! `examples/scenarios/four-lane-cut-in.toml`.

use crate::common_ogr::ogr;

fn cut_in() -> String {
    format!(
        "{}/examples/scenarios/four-lane-cut-in.toml",
        env!("CARGO_MANIFEST_DIR")
    )
}

#[test]
fn check_summarises_a_valid_file_and_lists_every_problem_of_a_bad_one() {
    let dir = tempfile::tempdir().unwrap();
    let (code, out, err) = ogr(&["scenario", "check", &cut_in(), "--time"], dir.path());
    assert_eq!(code, 0, "{out}{err}");
    assert!(
        out.contains("scenario `four-lane-cut-in` (overtaking family): straight road, 4 lanes"),
        "{out}"
    );
    assert!(
        out.contains("event: `cutter` cuts into the ego's lane when the ego is within 25 m"),
        "{out}"
    );
    assert!(out.contains("load (parse + validate): "), "{out}");

    let text = std::fs::read_to_string(cut_in())
        .unwrap()
        .replace("lanes = 4", "lanes = 4\nlane_count = 4")
        .replace("lane = 2 # right of the ego", "lane = 7")
        .replace("action = \"cut_in\"", "action = \"cutin\"");
    std::fs::write(dir.path().join("bad.toml"), text).unwrap();
    let (code, out, err) = ogr(&["scenario", "check", "bad.toml"], dir.path());
    assert_eq!(code, 1, "{out}{err}");
    assert!(err.starts_with("3 problems in the scenario file:"), "{err}");
    assert!(
        err.contains("bad.toml:13: field `road.lane_count`: unknown field"),
        "{err}"
    );
    assert!(
        err.contains("field `vehicle[0].lane`: 7 is out of range [0, 3]"),
        "{err}"
    );
    assert!(err.contains("did you mean `cut_in`?"), "{err}");
}

#[test]
fn show_prints_a_builtin_file_that_checks() {
    let dir = tempfile::tempdir().unwrap();
    let (code, out, _) = ogr(&["scenario", "show", "merging"], dir.path());
    assert_eq!(code, 0);
    std::fs::write(dir.path().join("m.toml"), &out).unwrap();
    let (code, out, err) = ogr(&["scenario", "check", "m.toml"], dir.path());
    assert_eq!(code, 0, "{out}{err}");
    assert!(out.contains("on-ramp, 2 main lanes"), "{out}");
}

#[test]
fn the_example_renders_trains_with_the_tiny_preset_and_evaluates() {
    let dir = tempfile::tempdir().unwrap();
    let file = cut_in();
    let (code, out, err) = ogr(
        &[
            "sim",
            "render",
            "--scenario-file",
            &file,
            "--task",
            "low/mode1",
            "--steps",
            "40",
            "--out",
            "c.gif",
        ],
        dir.path(),
    );
    assert_eq!(code, 0, "{out}{err}");
    assert!(out.contains("four-lane-cut-in low/mode1 seed 0"), "{out}");
    assert!(std::fs::metadata(dir.path().join("c.gif")).unwrap().len() > 1000);

    let (code, out, err) = ogr(
        &[
            "train",
            "--preset",
            "tiny",
            "--scenario-file",
            &file,
            "--out",
            "r",
        ],
        dir.path(),
    );
    assert_eq!(code, 0, "{out}{err}");
    // It trains and evaluates the file's tasks: densities empty to medium, no high.
    assert!(
        out.contains("| medium |") && !out.contains("| high |"),
        "{out}"
    );
    // The run keeps the file's text and its description as the agents' task text.
    let config = std::fs::read_to_string(dir.path().join("r/config.toml")).unwrap();
    assert!(config.contains("scenario_file = "), "{config}");
    assert!(
        config.contains("A car on your right cuts into your lane"),
        "{config}"
    );

    let (code, out, err) = ogr(
        &["eval", "r", "--task", "low/mode1", "--episodes", "2"],
        dir.path(),
    );
    assert_eq!(code, 0, "{out}{err}");
    assert!(
        out.contains("overtaking (scenario file `four-lane-cut-in`)"),
        "{out}"
    );
}

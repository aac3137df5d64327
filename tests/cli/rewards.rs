//! Reward authoring mistakes, as `ogr reward check` and `ogr reward test` report them.

use super::common_ogr::ogr;
use super::example;

#[test]
fn a_misspelt_variable_gets_a_suggestion() {
    let dir = tempfile::tempdir().unwrap();
    let script = dir.path().join("typo.rhai");
    std::fs::write(
        &script,
        "fn reward(obs) {\n    #{ speed: obs.ego_sped / 25.0 }\n}\n",
    )
    .unwrap();
    let (code, out, err) = ogr(&["reward", "check", script.to_str().unwrap()], dir.path());
    assert_eq!(code, 3, "{out}{err}");
    assert!(out.contains("missing:  ego_sped"), "{out}");
    assert!(out.contains("did you mean `ego_speed`?"), "{out}");
}

#[test]
fn a_variable_with_a_pending_request_gets_no_second_one() {
    let dir = tempfile::tempdir().unwrap();
    let (code, out, _) = ogr(
        &[
            "reward",
            "check",
            &example("needs_lateral_accel.rhai"),
            "--request",
        ],
        dir.path(),
    );
    assert_eq!(code, 3, "{out}");
    assert!(out.contains("filed review request"), "{out}");
    // Another script that wants the same variable.
    let other = dir.path().join("other.rhai");
    std::fs::write(
        &other,
        "fn reward(obs) {\n    #{ comfort: -abs(obs.lateral_accel) }\n}\n",
    )
    .unwrap();
    let (code, out, _) = ogr(
        &["reward", "check", other.to_str().unwrap(), "--request"],
        dir.path(),
    );
    assert_eq!(code, 3, "{out}");
    assert!(out.contains("already pending: review request"), "{out}");
    let files = std::fs::read_dir(dir.path().join("reviews"))
        .unwrap()
        .count();
    assert_eq!(files, 1, "one request for one variable");
}

/// `ogr reward test overtaking.rhai --cases FILE` with `text` in FILE.
fn test_cases(text: &str) -> (i32, String, String) {
    let dir = tempfile::tempdir().unwrap();
    let cases = dir.path().join("cases.toml");
    std::fs::write(&cases, text).unwrap();
    ogr(
        &[
            "reward",
            "test",
            &example("overtaking.rhai"),
            "--cases",
            cases.to_str().unwrap(),
        ],
        dir.path(),
    )
}

#[test]
fn a_malformed_expectation_names_its_case_field_and_line() {
    let (code, out, err) = test_cases(
        "[[case]]\nname = \"fast\"\nobs = { ego_speed = 20.0 }\nexpect.speed = \"high\"\nexpect.total = { above = 1.0 }\n",
    );
    assert_ne!(code, 0, "{out}{err}");
    assert!(
        err.contains("cases.toml:4: case `fast`, expect.speed: is a string"),
        "{err}"
    );
    assert!(
        err.contains("cases.toml:5: case `fast`, expect.total: unknown field `above`"),
        "{err}"
    );
    assert!(!err.contains("untagged"), "{err}");
}

#[test]
fn values_outside_the_registry_range_fail_the_case() {
    let (code, out, err) = test_cases(
        "[[case]]\nname = \"too fast\"\nobs = { ego_speed = 100.0, lane_index = 7, speed_limit = 25.0, distance_to_goal = 1.0, route_length = 2.0 }\nexpect.total = { gt = -100.0 }\n",
    );
    assert_eq!(code, 1, "{out}{err}");
    assert!(
        out.contains("obs.ego_speed = 100 is outside the registry's range [0, 40]"),
        "{out}"
    );
    assert!(
        out.contains("obs.lane_index = 7 is outside the registry's range [0, 3]"),
        "{out}"
    );
}

#[test]
fn a_cases_file_without_cases_is_an_error() {
    for empty in ["", "# nothing yet\n"] {
        let (code, out, err) = test_cases(empty);
        assert_ne!(code, 0, "{out}{err}");
        assert!(err.contains("no cases in it"), "{err}");
        assert!(!out.contains("0 passed"), "{out}");
    }
}

#[test]
fn check_judges_on_reference_frames_warns_of_an_impossible_default_and_holds_the_budget() {
    let dir = tempfile::tempdir().unwrap();
    let path = |name: &str, text: &str| {
        let p = dir.path().join(name);
        std::fs::write(&p, text).unwrap();
        p.to_str().unwrap().to_string()
    };
    // speed_limit has no default (read as 0) but is never 0 on a road: a warning.
    let sane = path(
        "sane.rhai",
        "fn reward(obs) {\n    #{ speed: obs.ego_speed / obs.speed_limit }\n}\n",
    );
    let (code, out, err) = ogr(&["reward", "check", &sane], dir.path());
    assert_eq!(code, 0, "{out}{err}");
    assert!(
        err.contains("warning: ") && err.contains("read as 0: `speed_limit` (no default"),
        "{err}"
    );
    assert!(
        out.contains("cost:     ") && out.contains("Rhai operations per evaluation on average"),
        "{out}"
    );
    // Within every per-step limit, over the mean budget: refused, saying how to change it.
    let costly = path(
        "costly.rhai",
        "fn reward(obs) {\n    let i = 0;\n    while i < 2000 { i += 1; }\n    #{ speed: obs.speed_ratio }\n}\n",
    );
    let (code, out, err) = ogr(&["reward", "check", &costly], dir.path());
    assert_eq!(code, 1, "{out}{err}");
    assert!(
        err.contains("the budget is 5000 Rhai operations") && err.contains("max_mean_operations"),
        "{err}"
    );
    // The knob, from a run configuration's [limits] table.
    let limits = path("limits.toml", "[limits]\nmax_mean_operations = 50000\n");
    let (code, out, err) = ogr(
        &["reward", "check", &costly, "--limits", &limits],
        dir.path(),
    );
    assert_eq!(code, 0, "{out}{err}");
    assert!(out.contains("the budget is 50000"), "{out}");
}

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

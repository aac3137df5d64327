use super::*;
use crate::scenario::{build_spec, builtin, ScenarioOptions};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

#[test]
fn builtin_files_parse_with_the_scenarios_tasks() {
    for sc in Scenario::ALL {
        let spec = builtin::spec(sc).expect("shipped file parses");
        assert_eq!(spec.kind(), sc);
        assert_eq!(spec.name, sc.name());
        assert_eq!(spec.tasks, sc.tasks(), "{sc}");
        for d in Density::ALL {
            assert_eq!(spec.vehicle_count(d), d.vehicle_count(sc), "{sc} {d:?}");
        }
        assert!(spec.target_tasks.iter().all(|t| t.density == Density::High));
    }
}

/// The overtaking file with its `[traffic]` and `[tasks]` cut, for tests to extend.
fn straight_head() -> String {
    let text = builtin::text(Scenario::Overtaking);
    text[..text.find("[traffic]").expect("traffic")].to_string()
}

#[test]
fn every_problem_is_reported_at_once_with_line_and_field() {
    let text = r#"name = "bad name"
description = 7
max_steps = 0

[road]
kind = "straight"
lanes = 3
lenght_m = 700.0
speed_limit_mps = 20.0

[ego]
lane = 5
start_m = 100.0
speed = [0.7, 0.5]
goal_distance_m = 300.0

[traffic]
counts = { empty = 0, low = 8, medium = 16, hihg = 24 }
placement_tries = 400
spawn_m = [20.0, 440.0]
min_spacing_m = 22.0
initial_speed = [0.85, 1.0]
styles = { aggressive = 0.5, normal = 0.5, conservative = 0.25 }

[traffic.speed_modes]
mode0 = { ahead = [0.7, 0.8], behind = [0.7, 0.8] }
mode1 = { ahead = [0.45, 1.0], behind = [0.45, 1.0] }
mode2 = { ahead = [0.3, 0.55], behind = "fast" }

[tasks]
densities = ["empty", "hgh"]
modes = ["mode0"]
target = ["high/mode0"]

[[vehicle]]
name = "cutter"
lane = 9
s_m = 130.0
speed_mps = 18.0

[[event]]
vehicle = "cuter"
at_time_s = 3.0
action = "cut_in"
"#;
    let errs = parse(text, "bad.toml").unwrap_err();
    let shown = errs.to_string();
    let expect = [
        (1, "name", "ASCII letters"),
        (2, "description", "expected a string, found integer"),
        (3, "max_steps", "out of range"),
        (8, "road.lenght_m", "did you mean `length_m`?"),
        (5, "road.length_m", "missing"),
        (14, "ego.speed", "must be below"),
        (18, "traffic.counts.hihg", "did you mean `high`?"),
        (23, "traffic.styles", "sum to 1.25"),
        (
            28,
            "traffic.speed_modes.mode2.behind",
            "expected [low, high]",
        ),
        (31, "tasks.densities", "did you mean `high`?"),
        (37, "vehicle[0].lane", "out of range [0, 2]"),
        (42, "event[0].vehicle", "`cuter` is not allowed"),
    ];
    for (line, field, what) in expect {
        assert!(
            errs.0
                .iter()
                .any(|p| p.line == line && p.field == field && p.message.contains(what)),
            "no problem at line {line}, field `{field}` saying `{what}` in:\n{shown}"
        );
    }
    assert!(shown.starts_with(&format!("{} problems in the scenario file:", errs.0.len())));
    assert!(
        shown.contains("bad.toml:8: field `road.lenght_m`: unknown field"),
        "{shown}"
    );
    // In line order, as the registry's check prints them.
    assert!(errs.0.windows(2).all(|w| w[0].line <= w[1].line));
}

#[test]
fn syntax_errors_and_cross_field_problems_name_their_line() {
    let errs = parse("name = \"x\"\n[road\nkind = 1\n", "syn.toml").unwrap_err();
    assert_eq!(errs.0[0].line, 2, "{errs}");
    assert!(errs.0[0].message.starts_with("not valid TOML"), "{errs}");

    let far = straight_head().replace("goal_distance_m = 300.0", "goal_distance_m = 650.0");
    let text = format!(
        "{far}{}",
        &builtin::text(Scenario::Overtaking)[straight_head().len()..]
    );
    let errs = parse(&text, "far.toml").unwrap_err();
    assert!(
        errs.0.iter().any(
            |p| p.field == "ego.goal_distance_m" && p.message.contains("beyond the road's end")
        ),
        "{errs}"
    );
    let errs = parse("", "empty.toml").unwrap_err();
    for field in ["name", "description", "max_steps", "road"] {
        assert!(errs.0.iter().any(|p| p.field == field), "{field}: {errs}");
    }
    let errs = load(std::path::Path::new("/nonexistent/x.toml")).unwrap_err();
    assert!(errs.to_string().contains("cannot read the scenario file"));
}

/// Whatever a file says, parsing never panics, and a file that parses builds every
/// task without panicking (empty draw ranges, lanes out of range, a ramp too short for
/// the ego's start would panic in the builders): each line of each shipped file is
/// dropped in turn, and each number replaced by extreme values.
#[test]
fn no_file_panics_the_loader_or_the_builders() {
    let mut accepted = 0;
    for sc in Scenario::ALL {
        let text = builtin::text(sc);
        let lines: Vec<&str> = text.lines().collect();
        let mut variants: Vec<String> = Vec::new();
        for skip in 0..lines.len() {
            let kept: Vec<&str> = lines
                .iter()
                .enumerate()
                .filter(|(i, _)| *i != skip)
                .map(|(_, l)| *l)
                .collect();
            variants.push(kept.join("\n"));
            for value in [
                "0",
                "-1.0",
                "1e9",
                "0.0001",
                "nan",
                "\"x\"",
                "[]",
                "[1.0, 1.0]",
            ] {
                if let Some((key, _)) = lines[skip].split_once(" = ") {
                    let mut changed = lines.clone();
                    let line = format!("{key} = {value}");
                    changed[skip] = &line;
                    variants.push(changed.join("\n"));
                }
            }
        }
        for v in &variants {
            let Ok(spec) = parse(v, "variant.toml") else {
                continue;
            };
            accepted += 1;
            for task in &spec.tasks {
                for random_ego_lane in [false, true] {
                    let opts = ScenarioOptions { random_ego_lane };
                    let mut rng = ChaCha8Rng::seed_from_u64(3);
                    let _ = build_spec(&spec, task, &opts, &mut rng);
                }
            }
        }
    }
    assert!(
        accepted > 0,
        "some harmless variants (a dropped comment) must parse"
    );
}

#[test]
fn named_vehicles_are_unique_and_clear_of_each_other_and_the_ego() {
    let base = builtin::text(Scenario::Overtaking);
    let text = format!(
        "{base}
[[vehicle]]
name = \"a\"
lane = 1
s_m = 102.0
speed_mps = 10.0

[[vehicle]]
name = \"b\"
lane = 0
s_m = 150.0
speed_mps = 10.0

[[vehicle]]
name = \"b\"
lane = 2
s_m = 150.0
speed_mps = 10.0

[[vehicle]]
name = \"c\"
lane = 0
s_m = 153.0
speed_mps = 10.0
"
    );
    let errs = parse(&text, "v.toml").unwrap_err();
    let has = |field: &str, what: &str| {
        errs.0
            .iter()
            .any(|p| p.field == field && p.message.contains(what))
    };
    assert!(has("vehicle[0].s_m", "on the ego's lane 1"), "{errs}");
    assert!(has("vehicle[2].name", "duplicate: `b`"), "{errs}");
    assert!(has("vehicle[3].s_m", "overlaps vehicle `b`"), "{errs}");
    assert_eq!(errs.0.len(), 3, "{errs}");
}

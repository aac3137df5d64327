//! The configuration's presets, round trips and refusals.

use super::*;
use ogr_agents::Role;
use ogr_sim::scenario::Density;

#[test]
fn presets_are_valid_and_round_trip() {
    for p in [Preset::Tiny, Preset::Quick, Preset::Paper] {
        let c = TrainConfig::preset(p);
        c.validate().unwrap();
        let back = TrainConfig::from_toml(&c.to_toml().unwrap(), "x.toml").unwrap();
        assert_eq!(back, c);
    }
    let paper = TrainConfig::preset(Preset::Paper);
    assert_eq!(paper.schedule.stages(), 5);
    assert_eq!(paper.branches, 5);
    assert_eq!(paper.ppo.update_epochs, 50);
    assert_eq!(paper.ppo.actor_hidden, vec![256, 128]);
}

#[test]
fn the_vlm_section_is_optional_and_takes_values_by_role() {
    let cfg = TrainConfig::preset(Preset::Tiny);
    let mut table: toml::Table = toml::from_str(&cfg.to_toml().unwrap()).unwrap();
    table.remove("vlm");
    let old = toml::to_string(&table).unwrap();
    assert_eq!(
        TrainConfig::from_toml(&old, "old.toml").unwrap(),
        cfg,
        "defaults"
    );
    let text = format!(
        "{old}\n[vlm]\nstop_after_failures = 5\n\n[vlm.max_tokens]\ndefault = 1024\nscorer = 256\n"
    );
    let c = TrainConfig::from_toml(&text, "new.toml").unwrap();
    assert_eq!(
        (
            c.vlm.max_tokens.get(Role::Scorer),
            c.vlm.max_tokens.get(Role::Reflector)
        ),
        (256, 1024)
    );
    assert_eq!(c.vlm.stop_after_failures, 5);
    let bad = format!("{old}\n[vlm.max_tokens]\ndefault = 1024\nscorr = 256\n");
    let e = TrainConfig::from_toml(&bad, "bad.toml")
        .unwrap_err()
        .to_string();
    assert!(e.contains("bad.toml") && e.contains("scorr"), "{e}");
    let zero = format!("{old}\n[vlm.prompt_chars]\ndefault = 0\n");
    let e = TrainConfig::from_toml(&zero, "zero.toml")
        .unwrap_err()
        .to_string();
    assert!(e.contains("vlm.prompt_chars.default"), "{e}");
}

#[test]
fn bad_files_name_the_line_and_field() {
    let mut text = TrainConfig::preset(Preset::Tiny).to_toml().unwrap();
    text = text.replace("branches = 2", "branches = \"two\"");
    let e = TrainConfig::from_toml(&text, "run.toml")
        .unwrap_err()
        .to_string();
    assert!(e.starts_with("run.toml:"), "{e}");
    assert!(
        e.contains("branches = \"two\"") && e.contains("expected u32"),
        "{e}"
    );
    let c = TrainConfig {
        schedule: Schedule {
            total_episodes: 10,
            orchestrate_every: 10,
            reward_every: 4,
            curriculum_every: 2,
        },
        ..TrainConfig::preset(Preset::Tiny)
    };
    let e = c.validate().unwrap_err().to_string();
    assert!(e.contains("total_episodes"), "{e}");
    let mut text = TrainConfig::preset(Preset::Tiny).to_toml().unwrap();
    text = text.replace("scenario = \"overtaking\"", "scenario = \"roundabout\"");
    let e = TrainConfig::from_toml(&text, "run.toml")
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("roundabout") && e.contains("intersection-left"),
        "{e}"
    );
    for (held, why) in [(0, "at least 1"), (51, "exceeds 50")] {
        let c = TrainConfig {
            decision_interval: held,
            ..TrainConfig::preset(Preset::Tiny)
        };
        let e = c.validate().unwrap_err().to_string();
        assert!(e.contains("decision_interval") && e.contains(why), "{e}");
    }
    // A configuration written before the field existed decided every step.
    let old = TrainConfig::preset(Preset::Paper)
        .to_toml()
        .unwrap()
        .replace("decision_interval = 5\n", "");
    assert_eq!(
        TrainConfig::from_toml(&old, "old.toml")
            .unwrap()
            .decision_interval,
        1
    );
}

#[test]
fn intersection_targets_keep_their_movement() {
    let t = Target::parse("intersection-left").unwrap();
    assert_eq!(t.tasks().len(), 4);
    assert!(t.tasks().iter().all(|t| t.to_string().ends_with("/left")));
    assert_eq!(t.info(None).tasks.len(), 4);
    assert_eq!(Target::parse("overtaking").unwrap().tasks().len(), 12);
    for n in Target::NAMES {
        assert_eq!(Target::parse(n).unwrap().name(), n);
    }
}

#[test]
fn test_tasks_deal_every_density_before_a_second_mode() {
    let t = Target::parse("overtaking").unwrap();
    let names: Vec<String> = t.test_tasks().iter().map(|t| t.to_string()).collect();
    assert_eq!(names.len(), t.tasks().len());
    assert_eq!(
        names[..5],
        [
            "empty/mode0",
            "low/mode0",
            "medium/mode0",
            "high/mode0",
            "empty/mode1"
        ]
    );
    assert_eq!(
        Target::parse("intersection-left")
            .unwrap()
            .test_tasks()
            .len(),
        4
    );
}

#[test]
fn expert_curriculum_has_the_paper_ratios() {
    let t = Target::parse("overtaking").unwrap();
    let c = t.expert_curriculum();
    let w = |name: &str| c.iter().find(|(t, _)| t.to_string() == name).unwrap().1;
    assert!((c.iter().map(|x| x.1).sum::<f64>() - 1.0).abs() < 1e-12);
    assert!((w("high/mode2") / w("empty/mode0") - 15.0).abs() < 1e-9);
    assert!((w("low/mode1") / w("low/mode0") - 1.0).abs() < 1e-9);
    assert!((w("medium/mode0") / w("low/mode0") - 1.0).abs() < 1e-9);
    let left = Target::parse("intersection-left")
        .unwrap()
        .expert_curriculum();
    assert_eq!(left.len(), 4);
    assert!((left[3].1 - 0.5).abs() < 1e-12);
    assert_eq!(t.target_tasks().len(), 3);
    assert!(t
        .target_tasks()
        .iter()
        .all(|(t, _)| t.density == Density::High));
}

#[test]
fn orchestration_falls_on_stage_boundaries() {
    let at =
        |s: Schedule| -> Vec<bool> { (1..=s.stages()).map(|k| s.orchestrates_at(k)).collect() };
    assert_eq!(at(TrainConfig::preset(Preset::Quick).schedule), [true; 4]);
    assert_eq!(at(TrainConfig::preset(Preset::Paper).schedule), [true; 5]);
    let every_other = Schedule {
        orchestrate_every: 240,
        ..TrainConfig::preset(Preset::Quick).schedule
    };
    assert_eq!(at(every_other), [true, false, true, false]);
}

/// Every named choice reads on the command line (clap's `ValueEnum`) by the name that
/// `config.toml` and the messages write.
#[test]
fn command_line_names_are_the_written_names() {
    use crate::bridge::SimulatorName;
    use crate::experiment::Experiment;
    use crate::vlm_backend::VlmKind;
    use clap::ValueEnum;
    fn names<T: ValueEnum>() -> Vec<String> {
        T::value_variants()
            .iter()
            .map(|v| v.to_possible_value().unwrap().get_name().to_string())
            .collect()
    }
    let written = |v: Vec<&str>| v.into_iter().map(String::from).collect::<Vec<_>>();
    assert_eq!(names::<Preset>(), written(vec!["tiny", "quick", "paper"]));
    let methods: Vec<&str> = Method::value_variants().iter().map(|m| m.name()).collect();
    assert_eq!(names::<Method>(), written(methods));
    for m in Method::value_variants() {
        let toml = toml::Value::try_from(m).unwrap();
        assert_eq!(toml.as_str(), Some(m.name()));
    }
    assert_eq!(names::<ExecutorName>(), written(vec!["local", "ray"]));
    assert_eq!(
        names::<ControllerName>(),
        written(vec!["mpc", "pure-pursuit"])
    );
    for c in ControllerName::value_variants() {
        assert_eq!(toml::Value::try_from(c).unwrap().as_str(), Some(c.name()));
    }
    let sims: Vec<&str> = SimulatorName::ALL.iter().map(|s| s.name()).collect();
    assert_eq!(names::<SimulatorName>(), written(sims));
    let experiments = [
        Experiment::Table1,
        Experiment::Evolution,
        Experiment::Generalization,
        Experiment::Compat,
        Experiment::Timing,
    ];
    assert_eq!(
        names::<Experiment>(),
        written(experiments.iter().map(|e| e.name()).collect())
    );
    assert_eq!(
        names::<VlmKind>(),
        written(vec!["heuristic", "openai", "replay"])
    );
    for k in VlmKind::value_variants() {
        assert_eq!(toml::Value::try_from(k).unwrap().as_str(), Some(k.name()));
    }
}

//! Task weights, curricula and per-task metrics.

use super::fixtures::metrics;
use crate::tasks::{Scope, TaskMetrics};

#[test]
fn pooled_metrics_weigh_each_row_by_its_episodes() {
    assert_eq!(TaskMetrics::pooled(Scope::Target, &[]), None);
    let mut few = metrics("high/mode0", 1.0, 0.0, 0.0);
    few.episodes = 10;
    let mut many = metrics("high/mode2", 0.2, 0.8, 0.0);
    many.episodes = 30;
    let p = TaskMetrics::pooled(Scope::Target, &[few, many.clone()]).unwrap();
    assert_eq!((p.task.to_string().as_str(), p.episodes), ("target", 40));
    assert!((p.success_rate - 0.4).abs() < 1e-12, "{p:?}");
    assert!((p.collision_rate - 0.6).abs() < 1e-12, "{p:?}");
    // A row of no episodes still counts once instead of vanishing or dividing by zero.
    many.episodes = 0;
    let p = TaskMetrics::pooled(Scope::Target, &[many]).unwrap();
    assert_eq!((p.episodes, p.success_rate), (0, 0.2));
}

/// Every scope a metrics row can have reads back from the name it is written as (in
/// JSON, the memory and the prompts); a name of none is refused.
#[test]
fn a_scope_reads_back_from_its_name() {
    use ogr_sim::scenario::Density;
    use ogr_sim::Scenario;
    let mut all: Vec<Scope> = vec![Scope::Target, Scope::Untested];
    all.extend(Density::ALL.map(Scope::Density));
    for s in Scenario::ALL {
        all.extend(s.tasks().into_iter().map(Scope::Task));
    }
    for scope in all {
        let name = scope.to_string();
        assert_eq!(name.parse::<Scope>().unwrap(), scope, "{name}");
        let json = serde_json::to_string(&scope).unwrap();
        assert_eq!(json, format!("\"{name}\""));
        assert_eq!(serde_json::from_str::<Scope>(&json).unwrap(), scope);
    }
    assert_eq!(
        "high".parse::<Scope>().unwrap(),
        Scope::Density(Density::High)
    );
    assert!("high/mode9".parse::<Scope>().is_err());
    assert!("dense".parse::<Scope>().is_err());
}

/// A clip's outcome is an `ogr_sim::Outcome` written by name: every outcome reads back,
/// and a name of none is refused with the allowed ones.
#[test]
fn a_clip_outcome_reads_back_by_name_and_an_unknown_one_is_refused() {
    use crate::context::ClipScore;
    use ogr_sim::Outcome;
    for o in [
        Outcome::Success,
        Outcome::Collision,
        Outcome::OffRoad,
        Outcome::Timeout,
    ] {
        let c = ClipScore {
            outcome: o,
            score: 5.0,
        };
        let json = serde_json::to_string(&c).unwrap();
        assert!(json.contains(&format!("\"{}\"", o.name())), "{json}");
        assert_eq!(serde_json::from_str::<ClipScore>(&json).unwrap(), c);
    }
    let e = serde_json::from_str::<ClipScore>(r#"{"outcome": "crash", "score": 1.0}"#)
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("unknown outcome `crash`") && e.contains("off_road"),
        "{e}"
    );
}

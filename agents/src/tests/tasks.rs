//! Task weights, curricula and per-task metrics.

use super::fixtures::metrics;
use crate::tasks::TaskMetrics;

#[test]
fn pooled_metrics_weigh_each_row_by_its_episodes() {
    assert_eq!(TaskMetrics::pooled("none", &[]), None);
    let mut few = metrics("high/mode0", 1.0, 0.0, 0.0);
    few.episodes = 10;
    let mut many = metrics("high/mode2", 0.2, 0.8, 0.0);
    many.episodes = 30;
    let p = TaskMetrics::pooled("target", &[few, many.clone()]).unwrap();
    assert_eq!((p.task.as_str(), p.episodes), ("target", 40));
    assert!((p.success_rate - 0.4).abs() < 1e-12, "{p:?}");
    assert!((p.collision_rate - 0.6).abs() < 1e-12, "{p:?}");
    // A row of no episodes still counts once instead of vanishing or dividing by zero.
    many.episodes = 0;
    let p = TaskMetrics::pooled("target", &[many]).unwrap();
    assert_eq!((p.episodes, p.success_rate), (0, 0.2));
}

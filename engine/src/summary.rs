//! What a stage and a run report: each branch's test figures, the stage's choice (and
//! why the parent was kept, when it was), the one-line summaries the CLI prints, and
//! where the time went.

use crate::branch::BranchFailure;
use crate::trial::PairedMerit;
use ogr_agents::tasks::TaskMetrics;
use serde::Serialize;
use std::time::Duration;

/// One branch of a finished stage.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct BranchSummary {
    /// Branch index.
    pub branch: u32,
    /// Test metrics on its hardest task (None when it failed).
    pub test: Option<TaskMetrics>,
    /// Its target test pooled over the target's tasks (None without one).
    pub target: Option<TaskMetrics>,
    /// Mean clip score.
    pub mean_score: Option<f64>,
    /// Why it failed, when it did.
    pub failure: Option<BranchFailure>,
    /// Training episodes recorded.
    pub episodes: u32,
}

/// Why a stage handed on the policy it started from (`keep_parent`).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct KeptParent {
    /// The reflection's pick, which was not kept.
    pub instead_of: u32,
    /// The pick's target test, pooled over the target's tasks.
    pub pick: TaskMetrics,
    /// The same for the policy the stage started from.
    pub parent: TaskMetrics,
    /// The parent's merit minus the pick's, paired over the episodes both played.
    pub paired: PairedMerit,
}

impl KeptParent {
    /// Whether the parent beats the pick on the target test beyond its sampling error:
    /// the paired merit difference (parent minus pick, over the same episodes) exceeds
    /// [`crate::trial::PAIRED_Z`] standard errors. A difference within the noise hands
    /// the pick on: a stage's training is not thrown away on a coin toss.
    pub fn parent_wins(paired: &PairedMerit) -> bool {
        paired.a_is_better()
    }
}

/// A finished stage, as the one-line summary and the report show it.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct StageSummary {
    /// Stage.
    pub stage: u32,
    /// The chosen branch (None when every branch failed or the parent was kept).
    pub chosen: Option<u32>,
    /// Set when the policy the stage started from was kept because it beat the
    /// reflection's pick on the target test.
    pub kept_parent: Option<KeptParent>,
    /// How the choice was made.
    pub note: String,
    /// Every branch.
    pub branches: Vec<BranchSummary>,
    /// Review requests raised this stage, each once: (variable, request id).
    pub reviews: Vec<(String, String)>,
    /// Faults recorded this stage.
    pub faults: usize,
    /// Agent calls of the stage that needed a repair or fell back, once counted (the
    /// line leaves them out while `None`).
    pub agent_calls: Option<AgentCallTally>,
    /// Wall time of the stage.
    pub seconds: f64,
}

/// How a stage's agent calls went, for the end-of-stage line.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
pub struct AgentCallTally {
    /// Repair rounds: calls after a first ask whose answer did not parse or pass.
    pub repaired: u32,
    /// Calls that gave no usable answer and fell back.
    pub fallbacks: u32,
}

impl StageSummary {
    /// The reflection's pick: the chosen branch, or the one the parent was kept over.
    pub fn pick(&self) -> Option<u32> {
        self.chosen
            .or(self.kept_parent.as_ref().map(|k| k.instead_of))
    }

    /// `, N agent repair round(s), M fallback(s)`, or nothing before they are counted.
    fn calls_text(&self) -> String {
        self.agent_calls.map_or(String::new(), |c| {
            format!(
                ", {} agent repair round(s), {} fallback(s)",
                c.repaired, c.fallbacks
            )
        })
    }

    /// One line: stage, chosen branch and its test figures.
    pub fn line(&self) -> String {
        let chosen = self
            .chosen
            .and_then(|c| self.branches.iter().find(|b| b.branch == c));
        match chosen {
            Some(b) => {
                let t = b.test.as_ref();
                format!(
                    "stage {}: chose branch {} (policy changed) — test on {}: SR {:.0}% CR {:.0}% TOR {:.0}%, {}, score {} ({} failed, {} review request(s), {} fault(s){}, {:.1} s)",
                    self.stage,
                    b.branch,
                    t.map_or("-".to_string(), |t| t.task.to_string()),
                    100.0 * t.map_or(0.0, |t| t.success_rate),
                    100.0 * t.map_or(0.0, |t| t.collision_rate),
                    100.0 * t.map_or(0.0, |t| t.timeout_rate),
                    b.target.as_ref().map_or("no target test".into(), |m| format!(
                        "target test SR {:.0}% CR {:.0}%",
                        100.0 * m.success_rate,
                        100.0 * m.collision_rate
                    )),
                    b.mean_score.map_or("-".into(), |s| format!("{s:.1}")),
                    self.branches.iter().filter(|b| b.failure.is_some()).count(),
                    self.reviews.len(),
                    self.faults,
                    self.calls_text(),
                    self.seconds
                )
            }
            None => match &self.kept_parent {
                Some(k) => format!(
                    "stage {}: kept the policy it started from — target test SR {:.0}% CR {:.0}% against SR {:.0}% CR {:.0}% of branch {}, the reflection's pick ({} fault(s){}, {:.1} s)",
                    self.stage,
                    100.0 * k.parent.success_rate,
                    100.0 * k.parent.collision_rate,
                    100.0 * k.pick.success_rate,
                    100.0 * k.pick.collision_rate,
                    k.instead_of,
                    self.faults,
                    self.calls_text(),
                    self.seconds
                ),
                None => format!(
                    "stage {}: every branch failed; the previous policy is kept ({} fault(s){})",
                    self.stage,
                    self.faults,
                    self.calls_text()
                ),
            },
        }
    }
}

/// Where the time of a run went, by phase (summed over threads, so it can exceed the
/// wall time on several cores).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct PhaseTimes {
    /// Simulation steps of training, MPC included.
    pub simulation: Duration,
    /// Of which MPC solves.
    pub mpc: Duration,
    /// Frame filling and reward evaluation.
    pub reward: Duration,
    /// Policy inference during rollouts (the learners' `train` minus environment steps
    /// and updates; for DQN and SAC, whose updates are not timed apart, all of it).
    pub policy_inference: Duration,
    /// PPO updates (the epochs over each rollout).
    pub policy_updates: Duration,
    /// Agent calls.
    pub agents: Duration,
    /// In-training test episodes.
    pub testing: Duration,
    /// Replaying the clip episodes with rendering, writing GIFs and key frames.
    pub rendering: Duration,
    /// Environment steps of training.
    pub steps: u64,
    /// Writing the branch jobs and importing their outputs (the driver's cost of the
    /// files-in/files-out contract).
    pub job_files: Duration,
    /// The executor's wall time, summed over stages (first job handed over to last job
    /// ended: the stage's barrier).
    pub executor_wall: Duration,
    /// The longest branch job's own wall time, summed over stages (what the barrier
    /// would be with no overhead and a node per branch).
    pub longest_branch: Duration,
}

/// One line of a finished branch: its episodes and test figures, or why it failed.
pub(super) fn branch_line(b: &BranchSummary) -> String {
    match (&b.failure, &b.test) {
        (Some(f), _) => format!("failed: {f}"),
        (None, Some(t)) => format!(
            "{} episodes; test {}: SR {:.0}% CR {:.0}% TOR {:.0}%",
            b.episodes,
            t.task,
            100.0 * t.success_rate,
            100.0 * t.collision_rate,
            100.0 * t.timeout_rate
        ),
        (None, None) => "no test".into(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn metrics(task: &str, sr: f64, cr: f64) -> TaskMetrics {
        TaskMetrics {
            task: task.parse().unwrap(),
            episodes: 10,
            success_rate: sr,
            collision_rate: cr,
            timeout_rate: 1.0 - sr - cr,
            off_road_rate: 0.0,
            mean_return: 0.0,
        }
    }

    fn summary() -> StageSummary {
        StageSummary {
            stage: 2,
            chosen: Some(1),
            kept_parent: None,
            note: String::new(),
            branches: vec![BranchSummary {
                branch: 1,
                test: Some(metrics("high/mode2", 0.5, 0.25)),
                target: Some(metrics("target", 0.4, 0.3)),
                mean_score: Some(7.5),
                failure: None,
                episodes: 8,
            }],
            reviews: Vec::new(),
            faults: 0,
            agent_calls: None,
            seconds: 1.0,
        }
    }

    #[test]
    fn the_stage_line_tells_the_target_test_and_that_the_policy_changed() {
        let line = summary().line();
        assert!(
            line.starts_with("stage 2: chose branch 1 (policy changed) — test on high/mode2: SR 50% CR 25% TOR 25%, target test SR 40% CR 30%, score 7.5"),
            "{line}"
        );
        assert!(!line.contains("agent call"), "{line}");
        let mut s = summary();
        s.agent_calls = Some(AgentCallTally {
            repaired: 3,
            fallbacks: 1,
        });
        assert!(
            s.line()
                .contains("0 fault(s), 3 agent repair round(s), 1 fallback(s), 1.0 s)"),
            "{}",
            s.line()
        );
        s.branches[0].target = None;
        assert!(s.line().contains("no target test"), "{}", s.line());
    }
}

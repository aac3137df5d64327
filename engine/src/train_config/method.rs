//! The training method: OGR, its ablations and the paper's baselines, and what each one
//! uses of the loop.

use serde::{Deserialize, Serialize};

/// The training method: OGR, its ablation, or one of the paper's baselines (Table I),
/// all run by the same loop with the same executor and episode budget.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "kebab-case")]
pub enum Method {
    /// The full framework: orchestrator, generators, clips, scoring, reflection.
    Ogr,
    /// OGR without the orchestrator (the paper's ablation): a fixed plan.
    OgrNoOrchestrator,
    /// OGR without clip scores: clips are recorded and their behaviour summaries reach
    /// the orchestrator, but no scorer is called and the reflection decides on the
    /// metrics alone (separates the scores' effect from the orchestrator's).
    OgrNoClipScores,
    /// LearningFlow-style: reward and curriculum generated each stage from numbers and
    /// text only — no orchestrator, no clips, no scoring.
    LearningFlow,
    /// AutoReward-style: a generated reward on the target task, no curriculum; every
    /// stage is a complete training from scratch, and the next reward is generated
    /// after reflecting on its result.
    AutoReward,
    /// PPO with the expert reward on the target task.
    VanillaPpo,
    /// PPO with the expert reward and the paper's expert curriculum (densities
    /// 1:2:2:5, speed modes 1:1:3).
    CurriculumPpo,
}

impl Method {
    /// Every method, in Table I's order.
    pub const ALL: [Method; 7] = [
        Method::VanillaPpo,
        Method::CurriculumPpo,
        Method::AutoReward,
        Method::LearningFlow,
        Method::OgrNoOrchestrator,
        Method::OgrNoClipScores,
        Method::Ogr,
    ];

    /// The kebab-case name (as in `config.toml`).
    pub fn name(self) -> &'static str {
        match self {
            Method::Ogr => "ogr",
            Method::OgrNoOrchestrator => "ogr-no-orchestrator",
            Method::OgrNoClipScores => "ogr-no-clip-scores",
            Method::LearningFlow => "learning-flow",
            Method::AutoReward => "auto-reward",
            Method::VanillaPpo => "vanilla-ppo",
            Method::CurriculumPpo => "curriculum-ppo",
        }
    }

    /// Whether the orchestrator plans the stages.
    pub fn orchestrates(self) -> bool {
        matches!(self, Method::Ogr | Method::OgrNoClipScores)
    }

    /// Whether agents generate the rewards (else the expert reward is used and no agent
    /// is called at all).
    pub fn generates_rewards(self) -> bool {
        !matches!(self, Method::VanillaPpo | Method::CurriculumPpo)
    }

    /// Whether agents generate the curricula (else a fixed task distribution).
    pub fn generates_curricula(self) -> bool {
        matches!(
            self,
            Method::Ogr
                | Method::OgrNoOrchestrator
                | Method::OgrNoClipScores
                | Method::LearningFlow
        )
    }

    /// Whether test clips are rendered (with their behaviour summaries).
    pub fn uses_clips(self) -> bool {
        matches!(
            self,
            Method::Ogr | Method::OgrNoOrchestrator | Method::OgrNoClipScores
        )
    }

    /// Whether the rendered clips are scored by the scoring agent.
    pub fn uses_clip_scores(self) -> bool {
        matches!(self, Method::Ogr | Method::OgrNoOrchestrator)
    }

    /// Whether every stage trains from the untrained policy (a complete training).
    pub fn restarts_each_stage(self) -> bool {
        self == Method::AutoReward
    }
}

//! The three named sizes of a run: tiny (tests), quick (the README's run) and paper.

use super::{
    default_ray_address, ControllerName, ExecutorName, Method, ObservationName, Schedule,
    TrainConfig, VlmConfig,
};
use crate::bridge::SimulatorName;
use ogr_policy::Algorithm;
use ogr_policy::PpoConfig;
use ogr_sandbox::Limits;

/// The named presets (`--preset tiny|quick|paper`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Preset {
    /// Seconds: for tests (two short stages, two branches, the pure-pursuit controller).
    Tiny,
    /// Minutes: the README's run (four stages, three branches).
    Quick,
    /// The paper: 5 stages × 5 branches × 1,000 episodes, its PPO, 100-episode curricula;
    /// the policy decides at 2 Hz (every 5 MPC steps), the controller runs at 10 Hz.
    Paper,
}

impl Preset {
    /// `tiny`, `quick` or `paper` (as `--preset` reads it).
    pub fn name(self) -> &'static str {
        match self {
            Preset::Tiny => "tiny",
            Preset::Quick => "quick",
            Preset::Paper => "paper",
        }
    }
}

impl TrainConfig {
    /// A preset's configuration on overtaking with seed 7.
    pub fn preset(p: Preset) -> TrainConfig {
        let base = TrainConfig {
            method: Method::Ogr,
            scenario: "overtaking".into(),
            task_text: None,
            scenario_file: None,
            seed: 7,
            schedule: Schedule {
                total_episodes: 5000,
                orchestrate_every: 1000,
                reward_every: 1000,
                curriculum_every: 100,
            },
            branches: 5,
            envs_per_branch: 8,
            threads: 0,
            test_episodes: 20,
            target_test_episodes: 60,
            keep_parent: true,
            clips_per_branch: 3,
            frames_per_clip: 4,
            clip_stride: 4,
            eval_episodes: 100,
            controller: ControllerName::Mpc,
            observation: ObservationName::Lanes,
            lane_change_gap_check: false,
            simulator: SimulatorName::Ogr,
            reward_audit: true,
            decision_interval: 5,
            algorithm: Algorithm::Ppo,
            // The paper's stated PPO settings (256×128 networks, learning rates 5e-4 and
            // 1e-3, γ 0.99, clip 0.2, 50 epochs) and three it does not state: running
            // observation and return normalisation (saved with the checkpoint) and no
            // value clipping (clipping the value to ±0.2 around the old one only slows
            // the critic). Measured on the quick preset, vanilla PPO, five seeds:
            // high-density SR 73.6 ± 5.9 % against 59.2 ± 10.8 % without them
            // (docs/RESULTS.md, "What made the driver learn"). And a fourth: the 50
            // epochs stop once an epoch's mean approximate KL passes 0.02. Without it
            // every update moved the policy by an approximate KL of 0.13–1.4 with 80–95 %
            // of the samples clipped, entropy climbed and the critic explained nothing;
            // OGR at paper scale, three seeds, high-density SR 56.7 ± 3.8 % without it,
            // 89.7 ± 1.7 % with it (docs/RESULTS.md, "Paper scale").
            ppo: PpoConfig {
                num_steps: 128,
                num_minibatches: 8,
                clip_vloss: false,
                norm_obs: true,
                norm_reward: true,
                target_kl: Some(0.02),
                ..PpoConfig::paper()
            },
            limits: Limits::default(),
            repair_rounds: 2,
            temperature: 0.7,
            executor: ExecutorName::Local,
            ray_address: default_ray_address(),
            branch_cpus: 1.0,
            branch_gpus: 0.0,
            registry: None,
            reward_file: None,
            vlm: VlmConfig::default(),
        };
        match p {
            Preset::Paper => base,
            Preset::Quick => TrainConfig {
                // The paper's ratios: a plan every stage (orchestrating every other
                // stage held stage 2 on the first plan's empty road: high-density SR
                // 56.6 ± 16.9 % against 70.2 ± 5.1 % planning every stage, five seeds,
                // docs/RESULTS.md).
                schedule: Schedule {
                    total_episodes: 480,
                    orchestrate_every: 120,
                    reward_every: 120,
                    curriculum_every: 40,
                },
                branches: 3,
                envs_per_branch: 4,
                test_episodes: 10,
                target_test_episodes: 36,
                clips_per_branch: 2,
                eval_episodes: 40,
                // Its small networks and 8 epochs learn per gradient step: deciding at
                // 10 Hz gives them five times the updates of 2 Hz within the same
                // episodes (high-density SR 67.5 % against 35–47.5 % at 2 Hz, measured).
                decision_interval: 1,
                ppo: PpoConfig {
                    actor_hidden: vec![64, 64],
                    critic_hidden: vec![64, 64],
                    num_steps: 64,
                    update_epochs: 8,
                    num_minibatches: 4,
                    // Eight epochs stay near an approximate KL of 0.02–0.04 per update
                    // on their own; stopping at 0.02 measured 74.4 ± 2.9 % against
                    // 71.4 ± 3.4 % (OGR, five seeds): within the noise, so left off.
                    target_kl: None,
                    ..base.ppo.clone()
                },
                ..base.clone()
            },
            Preset::Tiny => TrainConfig {
                schedule: Schedule {
                    total_episodes: 16,
                    orchestrate_every: 16,
                    reward_every: 8,
                    curriculum_every: 4,
                },
                branches: 2,
                envs_per_branch: 2,
                threads: 2,
                test_episodes: 3,
                target_test_episodes: 4,
                clips_per_branch: 1,
                frames_per_clip: 2,
                clip_stride: 10,
                eval_episodes: 2,
                controller: ControllerName::PurePursuit,
                decision_interval: 1,
                ppo: PpoConfig {
                    actor_hidden: vec![16],
                    critic_hidden: vec![16],
                    num_steps: 32,
                    update_epochs: 2,
                    num_minibatches: 2,
                    target_kl: None,
                    ..base.ppo.clone()
                },
                ..base.clone()
            },
        }
    }
}

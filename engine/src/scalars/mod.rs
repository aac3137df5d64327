//! A branch's scalars as they happen, in the two forms the RL ecosystem opens:
//! `metrics.csv` (Stable-Baselines3's `progress.csv` convention, [`csv`]) and a
//! TensorBoard event file ([`tfevents`]), both in the branch's log directory
//! (`logs/stageS/branchB/`), so `tensorboard --logdir runs/` shows every branch of
//! every stage as its own run.
//!
//! One row per learner update. Its keys, by group:
//!
//! | key | meaning |
//! |---|---|
//! | `time/iterations` | updates of this branch so far |
//! | `time/total_timesteps` | the learner's environment steps (policy decisions), counted over its lineage: a branch continues its parent's count, so the stages line up on one x axis |
//! | `time/episodes` | training episodes of this branch so far |
//! | `time/time_elapsed` | seconds since the branch started training |
//! | `time/fps` | this branch's environment steps per second of `time/time_elapsed` |
//! | `rollout/ep_rew_mean`, `rollout/ep_len_mean` | mean return and length (decisions) of the last [`WINDOW`] episodes |
//! | `rollout/success_rate`, `rollout/collision_rate`, `rollout/timeout_rate` | their outcomes (collision includes leaving the road) |
//! | `rollout/ep_rew/<component>` | mean per-episode sum of each reward component |
//! | `train/<name>` | the learner's figures of the update under Stable-Baselines3's names where SB3 logs the same figure ([`SB3_KEYS`]; PPO: `policy_gradient_loss`, `value_loss`, `entropy_loss` (minus the entropy, as SB3 logs it), `approx_kl`, `clip_fraction`, `explained_variance`, `learning_rate`; and ours: `grad_norm`, `epochs`, `update_seconds`; DQN: `loss`, `rollout/exploration_rate`; SAC: `critic_loss`, `actor_loss`, `ent_coef`, `entropy_loss`) |
//!
//! TensorBoard's step is `time/total_timesteps`.

pub mod csv;
pub mod tfevents;

use crate::memory::EpisodeSummary;
use std::collections::VecDeque;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// The learner's figures that Stable-Baselines3 logs under another key: the learner's
/// name, SB3's key and the factor from one to the other (SB3's `entropy_loss` is the
/// loss's entropy term, minus the entropy). Other figures are `train/<name>`.
pub const SB3_KEYS: &[(&str, &str, f64)] = &[
    ("policy_loss", "train/policy_gradient_loss", 1.0),
    ("entropy", "train/entropy_loss", -1.0),
    ("clipfrac", "train/clip_fraction", 1.0),
    ("actor_lr", "train/learning_rate", 1.0),
    ("td_loss", "train/loss", 1.0),
    ("epsilon", "rollout/exploration_rate", 1.0),
    ("q_loss", "train/critic_loss", 1.0),
    ("alpha", "train/ent_coef", 1.0),
];

/// The key and value a learner's figure `name` = `v` is logged as.
fn logged(name: &str, v: f64) -> (String, f64) {
    match SB3_KEYS.iter().find(|(n, ..)| *n == name) {
        Some((_, key, factor)) => (key.to_string(), v * factor),
        None => (format!("train/{name}"), v),
    }
}

/// Episodes the `rollout/` scalars average over (Stable-Baselines3's window).
pub const WINDOW: usize = 100;

/// The CSV file of a branch's log directory.
pub const CSV_FILE: &str = "metrics.csv";

/// A scalar log could not be written.
#[derive(Debug, thiserror::Error)]
#[error("{}: {source}", path.display())]
pub struct ScalarLogError {
    /// The file or directory.
    pub path: PathBuf,
    /// What failed.
    #[source]
    pub source: std::io::Error,
}

/// What the learner reported of one update.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct UpdateRecord {
    /// Environment steps of the learner so far (over its lineage).
    pub env_steps: u64,
    /// The learner's figures of the update, by name.
    pub stats: Vec<(&'static str, f64)>,
}

/// One finished training episode as the window keeps it.
#[derive(Debug)]
struct WindowEpisode {
    ret: f64,
    length: u32,
    outcome: String,
    components: Vec<(String, f64)>,
}

/// The scalar logs of one branch.
#[derive(Debug)]
pub struct BranchLog {
    dir: PathBuf,
    csv: csv::MetricsCsv,
    events: tfevents::EventWriter,
    window: VecDeque<WindowEpisode>,
    components: Vec<String>,
    started: Instant,
    start_steps: u64,
    iterations: u64,
    episodes: u64,
}

impl BranchLog {
    /// Starts the logs in `dir`, replacing what a killed run left there; `components`
    /// are the branch reward's component names known at the start (a component first
    /// seen in a later episode gets its column then); `start_steps`: the learner's
    /// environment steps before the branch (its parent's count).
    pub fn create(
        dir: &Path,
        components: &[String],
        start_steps: u64,
    ) -> Result<BranchLog, ScalarLogError> {
        let err = |path: &Path| {
            let path = path.to_path_buf();
            move |source| ScalarLogError { path, source }
        };
        if dir.exists() {
            std::fs::remove_dir_all(dir).map_err(err(dir))?;
        }
        std::fs::create_dir_all(dir).map_err(err(dir))?;
        let csv_path = dir.join(CSV_FILE);
        Ok(BranchLog {
            dir: dir.to_path_buf(),
            csv: csv::MetricsCsv::create(&csv_path).map_err(err(&csv_path))?,
            events: tfevents::EventWriter::create(dir).map_err(err(dir))?,
            window: VecDeque::with_capacity(WINDOW),
            components: components.to_vec(),
            started: Instant::now(),
            start_steps,
            iterations: 0,
            episodes: 0,
        })
    }

    /// Logs one update and the episodes that finished in its rollout.
    pub fn update(
        &mut self,
        update: &UpdateRecord,
        finished: &[EpisodeSummary],
    ) -> Result<(), ScalarLogError> {
        self.iterations += 1;
        for e in finished {
            self.episodes += 1;
            // A reward evaluated by call names a component when it first returns it:
            // the columns grow with the list (the CSV widens its header).
            for (name, _) in &e.components {
                if !self.components.contains(name) {
                    self.components.push(name.clone());
                }
            }
            if self.window.len() == WINDOW {
                self.window.pop_front();
            }
            self.window.push_back(WindowEpisode {
                ret: e.ret,
                length: e.length,
                outcome: e.outcome.clone(),
                components: e.components.clone(),
            });
        }
        let row = self.row(update);
        self.csv.row(&row).map_err(|source| ScalarLogError {
            path: self.dir.join(CSV_FILE),
            source,
        })?;
        let scalars: Vec<(String, f32)> = row
            .iter()
            .filter_map(|(k, v)| Some((k.clone(), (*v)? as f32)))
            .collect();
        self.events
            .scalars(update.env_steps as i64, &scalars)
            .map_err(|source| ScalarLogError {
                path: self.events.path().to_path_buf(),
                source,
            })
    }

    /// The row of an update: time, then the episode window (empty cells until an
    /// episode has finished), then the learner's figures.
    fn row(&self, update: &UpdateRecord) -> Vec<(String, Option<f64>)> {
        let elapsed = self.started.elapsed().as_secs_f64();
        let mut row = vec![
            ("time/iterations".to_string(), Some(self.iterations as f64)),
            ("time/total_timesteps".into(), Some(update.env_steps as f64)),
            ("time/episodes".into(), Some(self.episodes as f64)),
            ("time/time_elapsed".into(), Some(elapsed)),
            (
                "time/fps".into(),
                (elapsed > 0.0)
                    .then(|| update.env_steps.saturating_sub(self.start_steps) as f64 / elapsed),
            ),
        ];
        let n = self.window.len() as f64;
        let mean = |f: &dyn Fn(&WindowEpisode) -> f64| {
            (n > 0.0).then(|| self.window.iter().map(f).sum::<f64>() / n)
        };
        let share =
            |names: &[&str]| mean(&|e| f64::from(u8::from(names.contains(&e.outcome.as_str()))));
        row.push(("rollout/ep_rew_mean".into(), mean(&|e| e.ret)));
        row.push(("rollout/ep_len_mean".into(), mean(&|e| f64::from(e.length))));
        row.push(("rollout/success_rate".into(), share(&["success"])));
        row.push((
            "rollout/collision_rate".into(),
            share(&["collision", "off_road"]),
        ));
        row.push(("rollout/timeout_rate".into(), share(&["timeout"])));
        for c in &self.components {
            let sum = mean(&|e| {
                e.components
                    .iter()
                    .find(|(n, _)| n == c)
                    .map_or(0.0, |(_, v)| *v)
            });
            row.push((format!("rollout/ep_rew/{c}"), sum));
        }
        for (name, v) in &update.stats {
            let (key, v) = logged(name, *v);
            row.push((key, Some(v)));
        }
        row
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn episode(outcome: &str, ret: f64) -> EpisodeSummary {
        EpisodeSummary {
            stage: 1,
            branch: 0,
            episode: 0,
            task: "low/0".into(),
            outcome: outcome.into(),
            ret,
            length: 10,
            components: vec![("progress".into(), ret), ("crash".into(), -1.0)],
        }
    }

    #[test]
    fn each_update_is_a_csv_row_and_an_event_with_the_same_scalars() {
        let dir = tempfile::tempdir().unwrap();
        let logs = dir.path().join("logs/stage1/branch0");
        let mut log = BranchLog::create(&logs, &["progress".into(), "crash".into()], 0).unwrap();
        let update = |steps| UpdateRecord {
            env_steps: steps,
            stats: vec![("entropy", 1.5), ("approx_kl", 0.01), ("clipfrac", 0.25)],
        };
        log.update(&update(64), &[]).unwrap();
        log.update(
            &update(128),
            &[episode("success", 3.0), episode("collision", 1.0)],
        )
        .unwrap();
        let table =
            csv::MetricsTable::parse(&std::fs::read_to_string(logs.join(CSV_FILE)).unwrap());
        assert_eq!(table.rows.len(), 2);
        // Under Stable-Baselines3's keys, with its signs.
        assert_eq!(
            table.column("train/entropy_loss").unwrap(),
            vec![Some(-1.5), Some(-1.5)]
        );
        assert_eq!(table.column("train/clip_fraction").unwrap()[0], Some(0.25));
        assert_eq!(table.column("train/approx_kl").unwrap()[0], Some(0.01));
        assert!(table.column("train/entropy").is_none());
        assert!(table.column("train/clipfrac").is_none());
        let fps = table.column("time/fps").unwrap();
        assert!(fps.iter().all(|f| f.is_some_and(|f| f > 0.0)), "{fps:?}");
        assert_eq!(
            table.column("rollout/ep_rew_mean").unwrap(),
            vec![None, Some(2.0)]
        );
        assert_eq!(table.column("rollout/success_rate").unwrap()[1], Some(0.5));
        assert_eq!(table.column("rollout/ep_rew/crash").unwrap()[1], Some(-1.0));
        let event_file = std::fs::read_dir(&logs)
            .unwrap()
            .map(|e| e.unwrap().path())
            .find(|p| {
                p.file_name()
                    .unwrap()
                    .to_string_lossy()
                    .starts_with("events.out.tfevents.")
            })
            .unwrap();
        let events = tfevents::read_events(&std::fs::read(event_file).unwrap()).unwrap();
        assert_eq!(events.len(), 3);
        assert_eq!(events[2].step, 128);
        assert!(events[2]
            .scalars
            .contains(&("rollout/collision_rate".into(), 0.5)));
        // A rerun of the branch starts its logs afresh.
        BranchLog::create(&logs, &[], 0).unwrap();
        assert_eq!(std::fs::read_to_string(logs.join(CSV_FILE)).unwrap(), "");
    }

    #[test]
    fn a_component_first_seen_late_gets_its_column() {
        let dir = tempfile::tempdir().unwrap();
        let logs = dir.path().join("logs/stage1/branch0");
        let mut log = BranchLog::create(&logs, &["progress".into()], 0).unwrap();
        let update = UpdateRecord {
            env_steps: 64,
            stats: Vec::new(),
        };
        let mut first = episode("success", 3.0);
        first.components = vec![("progress".into(), 3.0)];
        log.update(&update, &[first]).unwrap();
        let mut later = episode("success", 5.0);
        later.components = vec![("progress".into(), 4.0), ("late".into(), 1.0)];
        log.update(&update, &[later]).unwrap();
        let table =
            csv::MetricsTable::parse(&std::fs::read_to_string(logs.join(CSV_FILE)).unwrap());
        // The window holds both episodes: `late` averages 1.0 and 0 (not returned).
        assert_eq!(
            table.column("rollout/ep_rew/late").unwrap(),
            vec![None, Some(0.5)]
        );
        assert_eq!(
            table.column("rollout/ep_rew/progress").unwrap(),
            vec![Some(3.0), Some(3.5)]
        );
    }
}

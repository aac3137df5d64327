//! The executor a run names (`executor = "local" | "ray"`), built with what a Ray job
//! needs to run its branch: the `ogr branch run` command line, with the run's VLM
//! backend and prompt templates.

use super::{Executor, Local, Ray, RayError, RaySettings};
use crate::train_config::{ExecutorName, TrainConfig};
use crate::vlm_backend::VlmKind;
use std::path::{Path, PathBuf};
use std::time::Duration;

/// The VLM and prompt options every branch job is run with (`ogr branch run`'s).
#[derive(Debug, Clone, Default)]
pub struct JobBackend {
    /// `--vlm`.
    pub vlm: VlmKind,
    /// `--replay`.
    pub replay: Option<PathBuf>,
    /// `--prompts`.
    pub prompts: Option<PathBuf>,
}

impl JobBackend {
    /// The arguments after `DIR` (paths made absolute: a job runs in Ray's directory).
    fn args(&self) -> Result<Vec<String>, ExecutorSetupError> {
        let abs = |p: &Path| -> Result<String, ExecutorSetupError> {
            Ok(std::path::absolute(p)
                .map_err(|source| ExecutorSetupError::Path {
                    path: p.to_path_buf(),
                    source,
                })?
                .display()
                .to_string())
        };
        let mut args = vec!["--vlm".to_string(), self.vlm.name().to_string()];
        if let Some(p) = &self.replay {
            args.extend(["--replay".to_string(), abs(p)?]);
        }
        if let Some(p) = &self.prompts {
            args.extend(["--prompts".to_string(), abs(p)?]);
        }
        Ok(args)
    }
}

/// An executor that cannot be built.
#[derive(Debug, thiserror::Error)]
pub enum ExecutorSetupError {
    /// A path a job is given could not be made absolute.
    #[error("resolving {}: {source}", path.display())]
    Path {
        /// The path.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
    /// This program's own path (what a Ray job runs) is unknown.
    #[error("locating the ogr binary: {0}")]
    Program(std::io::Error),
    /// No Ray dashboard answers.
    #[error("no Ray dashboard answers at {address}: {source}")]
    NoRay {
        /// The dashboard's address.
        address: String,
        /// What the request met.
        source: RayError,
    },
}

/// A built executor, and for a Ray one the line that says which cluster answered.
pub struct Chosen {
    /// The executor.
    pub executor: Box<dyn Executor>,
    /// `executor: Ray 2.x at http://…` (none for the local one).
    pub note: Option<String>,
}

/// The executor `cfg` names (see [`choose`]).
pub fn for_config(cfg: &TrainConfig, jobs: &JobBackend) -> Result<Chosen, ExecutorSetupError> {
    choose(
        cfg.executor,
        &cfg.ray_address,
        (cfg.branch_cpus, cfg.branch_gpus),
        jobs,
    )
}

/// The executor `name`; a Ray executor (at `address`, reserving `(cpus, gpus)` per
/// job) runs its jobs as `ogr branch run` with `jobs`' backend, and is checked to
/// answer first.
pub fn choose(
    name: ExecutorName,
    address: &str,
    (cpus, gpus): (f64, f64),
    jobs: &JobBackend,
) -> Result<Chosen, ExecutorSetupError> {
    Ok(match name {
        ExecutorName::Local => Chosen {
            executor: Box::new(Local),
            note: None,
        },
        ExecutorName::Ray => {
            let program = std::env::current_exe().map_err(ExecutorSetupError::Program)?;
            let ray = Ray::new(RaySettings {
                address: address.to_string(),
                program: vec![program.display().to_string(), "branch".into(), "run".into()],
                args: jobs.args()?,
                cpus,
                gpus,
                poll: Duration::from_millis(250),
                patience: Duration::from_secs(60),
            });
            let version = ray.version().map_err(|source| ExecutorSetupError::NoRay {
                address: address.to_string(),
                source,
            })?;
            Chosen {
                executor: Box::new(ray),
                note: Some(format!("executor: Ray {version} at {address}")),
            }
        }
    })
}

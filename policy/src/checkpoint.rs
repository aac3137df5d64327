//! Checkpoints: weights and optimiser moments as safetensors, metadata as JSON beside them.
//!
//! A checkpoint is a directory holding `model.safetensors` and `meta.json`. The metadata
//! records the algorithm, observation length, action dimensions, the full hyperparameter
//! config, step counts, every tensor's shape, the optimisers' step counts and the RNG
//! position, so a loaded learner continues exactly where the saved one stopped. Loading
//! checks the algorithm and every tensor's presence and shape against the network the
//! recorded config builds, and names the file and tensor when something does not fit.
//!
//! candle's `VarMap::save`/`load` write the same safetensors format; this module calls
//! `candle_core::safetensors` directly because a `VarMap` is a hash map, and the optimiser
//! state needs the parameters in a fixed order.

use std::collections::{BTreeMap, HashMap};
use std::path::{Path, PathBuf};

use candle_core::{Device, Tensor};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::agent::Algorithm;
use crate::error::{PolicyError, Result};
use crate::nets::ParamSet;
use crate::optim::Adam;

/// Version of the on-disk layout.
pub const FORMAT_VERSION: u32 = 1;
/// File name of the weights inside a checkpoint directory.
pub const WEIGHTS_FILE: &str = "model.safetensors";
/// File name of the metadata inside a checkpoint directory.
pub const META_FILE: &str = "meta.json";

/// The contents of `meta.json`.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct CheckpointMeta {
    /// [`FORMAT_VERSION`] at the time of writing.
    pub format_version: u32,
    /// Which learner wrote it.
    pub algorithm: Algorithm,
    /// Observation length the networks take.
    pub observation_len: usize,
    /// Action dimensions (one entry per head).
    pub action_dims: Vec<usize>,
    /// Environment steps trained.
    pub env_steps: u64,
    /// Gradient updates applied.
    pub updates: u64,
    /// The learner's hyperparameters (its config struct as JSON).
    pub config: serde_json::Value,
    /// Shape of every tensor in the weights file.
    pub tensors: BTreeMap<String, Vec<usize>>,
    /// Step count of every optimiser, by parameter group.
    pub optimizer_steps: BTreeMap<String, u64>,
    /// Learner-specific scalars (e.g. DQN's gradient-step counter).
    #[serde(default)]
    pub extra: BTreeMap<String, f64>,
    /// Position of the learner's RNG.
    pub rng: RngState,
    /// Observation and return normalisation state, when the learner normalises.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub normalizer: Option<crate::normalize::Normalizer>,
}

impl CheckpointMeta {
    /// Metadata for a learner; tensor shapes and optimiser steps are filled in by [`save`].
    pub fn new<C: Serialize>(
        algorithm: Algorithm,
        observation_len: usize,
        action_dims: &[usize],
        env_steps: u64,
        updates: u64,
        config: &C,
        rng: &ChaCha8Rng,
    ) -> Result<Self> {
        Ok(CheckpointMeta {
            format_version: FORMAT_VERSION,
            algorithm,
            observation_len,
            action_dims: action_dims.to_vec(),
            env_steps,
            updates,
            config: serde_json::to_value(config)
                .map_err(|e| PolicyError::Config(format!("config does not serialise: {e}")))?,
            tensors: BTreeMap::new(),
            optimizer_steps: BTreeMap::new(),
            extra: BTreeMap::new(),
            rng: RngState::of(rng),
            normalizer: None,
        })
    }
}

/// Turns an error building a learner from a checkpoint's recorded config into a
/// checkpoint error naming the directory.
pub(crate) fn in_checkpoint(dir: &Path, e: PolicyError) -> PolicyError {
    match e {
        e @ PolicyError::Checkpoint { .. } => e,
        other => ckpt_err(dir, other.to_string()),
    }
}

/// A ChaCha8 generator's exact position.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct RngState {
    /// The 32-byte seed as hex.
    pub seed: String,
    /// The stream number.
    pub stream: u64,
    /// The word position, as a decimal string (it is a `u128`).
    pub word_pos: String,
}

impl RngState {
    /// Records `rng`'s position.
    pub fn of(rng: &ChaCha8Rng) -> Self {
        RngState {
            seed: rng.get_seed().iter().map(|b| format!("{b:02x}")).collect(),
            stream: rng.get_stream(),
            word_pos: rng.get_word_pos().to_string(),
        }
    }

    /// Rebuilds the generator, or says what is malformed.
    pub fn restore(&self) -> std::result::Result<ChaCha8Rng, String> {
        use rand::SeedableRng;
        let bytes = self.seed.as_bytes();
        if bytes.len() != 64 {
            return Err(format!(
                "rng seed must be 64 hex digits, got {}",
                bytes.len()
            ));
        }
        let mut seed = [0u8; 32];
        for (i, pair) in bytes.chunks(2).enumerate() {
            let text = std::str::from_utf8(pair).map_err(|e| e.to_string())?;
            seed[i] = u8::from_str_radix(text, 16).map_err(|e| format!("rng seed: {e}"))?;
        }
        let word_pos: u128 = self
            .word_pos
            .parse()
            .map_err(|e| format!("rng word_pos: {e}"))?;
        let mut rng = ChaCha8Rng::from_seed(seed);
        rng.set_stream(self.stream);
        rng.set_word_pos(word_pos);
        Ok(rng)
    }
}

/// One network's parameters and, optionally, its optimiser, saved under `name`.
pub struct Group<'a> {
    /// Group name (used for the optimiser tensors' names).
    pub name: &'a str,
    /// The parameters (saved under their own names).
    pub params: &'a ParamSet,
    /// The optimiser whose moments are saved too.
    pub optimizer: Option<&'a Adam>,
}

impl<'a> Group<'a> {
    /// A network trained by `optimizer`, whose moments are saved with it.
    pub fn trained(name: &'a str, params: &'a ParamSet, optimizer: &'a Adam) -> Self {
        Group {
            name,
            params,
            optimizer: Some(optimizer),
        }
    }

    /// A network without an optimiser (a target network).
    pub fn fixed(name: &'a str, params: &'a ParamSet) -> Self {
        Group {
            name,
            params,
            optimizer: None,
        }
    }
}

fn moment_name(group: &str, kind: &str, param: &str) -> String {
    format!("optim.{group}.{kind}.{param}")
}

fn ckpt_err(path: &Path, reason: impl Into<String>) -> PolicyError {
    PolicyError::Checkpoint {
        path: path.to_path_buf(),
        reason: reason.into(),
    }
}

/// Writes `groups` and `meta` into directory `dir` (created if needed). `meta.tensors` and
/// `meta.optimizer_steps` are filled in here.
pub fn save(dir: &Path, mut meta: CheckpointMeta, groups: &[Group<'_>]) -> Result<()> {
    std::fs::create_dir_all(dir).map_err(|e| ckpt_err(dir, format!("cannot create: {e}")))?;
    let mut tensors: HashMap<String, Tensor> = HashMap::new();
    meta.tensors.clear();
    meta.optimizer_steps.clear();
    for g in groups {
        for (name, var) in g.params.names().iter().zip(g.params.vars()) {
            meta.tensors.insert(name.clone(), var.dims().to_vec());
            tensors.insert(name.clone(), var.as_tensor().clone());
        }
        if let Some(opt) = g.optimizer {
            meta.optimizer_steps.insert(g.name.to_string(), opt.steps());
            let (m, v) = opt.moments();
            for ((name, var), (mk, vk)) in g
                .params
                .names()
                .iter()
                .zip(g.params.vars())
                .zip(m.iter().zip(v))
            {
                for (kind, data) in [("m", mk), ("v", vk)] {
                    let key = moment_name(g.name, kind, name);
                    let t = Tensor::from_slice(data, var.shape(), &Device::Cpu)?;
                    meta.tensors.insert(key.clone(), var.dims().to_vec());
                    tensors.insert(key, t);
                }
            }
        }
    }
    let weights = dir.join(WEIGHTS_FILE);
    candle_core::safetensors::save(&tensors, &weights)
        .map_err(|e| ckpt_err(&weights, format!("cannot write: {e}")))?;
    let meta_path = dir.join(META_FILE);
    let text = serde_json::to_string_pretty(&meta)
        .map_err(|e| ckpt_err(&meta_path, format!("cannot encode: {e}")))?;
    std::fs::write(&meta_path, text)
        .map_err(|e| ckpt_err(&meta_path, format!("cannot write: {e}")))?;
    Ok(())
}

/// A checkpoint read from disk, not yet applied to a learner.
pub struct Loaded {
    /// The metadata.
    pub meta: CheckpointMeta,
    tensors: HashMap<String, Tensor>,
    weights_path: PathBuf,
    meta_path: PathBuf,
}

/// Reads only the metadata of the checkpoint in `dir` (e.g. to see which algorithm wrote it).
pub fn read_meta(dir: &Path) -> Result<CheckpointMeta> {
    let meta_path = dir.join(META_FILE);
    let text = std::fs::read_to_string(&meta_path)
        .map_err(|e| ckpt_err(&meta_path, format!("cannot read: {e}")))?;
    serde_json::from_str(&text)
        .map_err(|e| ckpt_err(&meta_path, format!("malformed metadata: {e}")))
}

/// Reads the checkpoint in `dir` and checks that `expected` wrote it.
pub fn load(dir: &Path, expected: Algorithm) -> Result<Loaded> {
    let meta_path = dir.join(META_FILE);
    let meta = read_meta(dir)?;
    if meta.format_version != FORMAT_VERSION {
        return Err(ckpt_err(
            &meta_path,
            format!(
                "format version {} is not the supported {FORMAT_VERSION}",
                meta.format_version
            ),
        ));
    }
    if meta.algorithm != expected {
        return Err(ckpt_err(
            &meta_path,
            format!(
                "written by {}, cannot be loaded as {expected}",
                meta.algorithm
            ),
        ));
    }
    let weights_path = dir.join(WEIGHTS_FILE);
    let tensors = candle_core::safetensors::load(&weights_path, &Device::Cpu)
        .map_err(|e| ckpt_err(&weights_path, format!("cannot read weights: {e}")))?;
    Ok(Loaded {
        meta,
        tensors,
        weights_path,
        meta_path,
    })
}

impl Loaded {
    /// Parses the recorded config.
    pub fn config<C: serde::de::DeserializeOwned>(&self) -> Result<C> {
        serde_json::from_value(self.meta.config.clone())
            .map_err(|e| ckpt_err(&self.meta_path, format!("config does not parse: {e}")))
    }

    /// The recorded RNG.
    pub fn rng(&self) -> Result<ChaCha8Rng> {
        self.meta
            .rng
            .restore()
            .map_err(|e| ckpt_err(&self.meta_path, e))
    }

    fn tensor(&self, name: &str, shape: &[usize]) -> Result<&Tensor> {
        let t = self.tensors.get(name).ok_or_else(|| {
            ckpt_err(
                &self.weights_path,
                format!("tensor `{name}` is missing (expected shape {shape:?})"),
            )
        })?;
        if t.dims() != shape {
            return Err(ckpt_err(
                &self.weights_path,
                format!(
                    "tensor `{name}` has shape {:?}, the network needs {shape:?}",
                    t.dims()
                ),
            ));
        }
        if t.dtype() != candle_core::DType::F32 {
            return Err(ckpt_err(
                &self.weights_path,
                format!("tensor `{name}` is {:?}, expected F32", t.dtype()),
            ));
        }
        Ok(t)
    }

    /// Fails unless the weights file holds an MLP named `prefix` with exactly these layer
    /// sizes (checked before a learner is built from the metadata, so a corrupt metadata
    /// file cannot make it allocate more than the weights file holds).
    pub fn expect_mlp(&self, prefix: &str, sizes: &[usize]) -> Result<()> {
        for (l, pair) in sizes.windows(2).enumerate() {
            self.tensor(&format!("{prefix}.{l}.weight"), pair)?;
            self.tensor(&format!("{prefix}.{l}.bias"), &pair[1..])?;
        }
        let extra = format!("{prefix}.{}.weight", sizes.len().saturating_sub(1));
        if self.tensors.contains_key(&extra) {
            return Err(ckpt_err(
                &self.weights_path,
                format!("network `{prefix}` has more layers than the recorded config ({extra})"),
            ));
        }
        Ok(())
    }

    /// Copies the saved values into `params` (and `optimizer`), checking every shape.
    pub fn restore(
        &self,
        group: &str,
        params: &ParamSet,
        optimizer: Option<&mut Adam>,
    ) -> Result<()> {
        for (name, var) in params.names().iter().zip(params.vars()) {
            var.set(self.tensor(name, var.dims())?)?;
        }
        if let Some(opt) = optimizer {
            let steps = *self.meta.optimizer_steps.get(group).ok_or_else(|| {
                ckpt_err(&self.meta_path, format!("no optimiser state for `{group}`"))
            })?;
            let mut m = Vec::new();
            let mut v = Vec::new();
            for (name, var) in params.names().iter().zip(params.vars()) {
                let read = |kind| -> Result<Vec<f32>> {
                    let t = self.tensor(&moment_name(group, kind, name), var.dims())?;
                    Ok(t.flatten_all()?.to_vec1::<f32>()?)
                };
                m.push(read("m")?);
                v.push(read("v")?);
            }
            opt.restore(steps, m, v)
                .map_err(|e| ckpt_err(&self.weights_path, e.to_string()))?;
        }
        Ok(())
    }

    /// Fails unless the recorded observation length and action dims are as given.
    pub fn check_shapes(&self, observation_len: usize, action_dims: &[usize]) -> Result<()> {
        if self.meta.observation_len != observation_len || self.meta.action_dims != action_dims {
            return Err(ckpt_err(
                &self.meta_path,
                format!(
                    "recorded for observation length {} and actions {:?}, not {observation_len} and {action_dims:?}",
                    self.meta.observation_len, self.meta.action_dims
                ),
            ));
        }
        Ok(())
    }
}

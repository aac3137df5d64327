//! A reward the user wrote (`ogr train --reward FILE`): read, then checked and audited
//! as a generated reward is (it compiles against the registry, reads only variables the
//! registry has, evaluates on the reference episodes' frames, and — when the run audits its
//! rewards — orders the outcomes of the reference episodes), kept in the run directory
//! (`own_reward.rhai` or `own_reward.wat`) and trained on by every branch of every stage
//! in place of the reward generator's. A resumed run reads its kept copy.
//!
//! A `.wasm` binary is kept as its text form (`wasmprinter`), so that every reward a
//! run records is text: the branches' reward files, the memory's scripts.

use crate::audit::{AuditJudge, Library};
use crate::files::{io, FileError};
pub use crate::reward_file::{RewardFileRecord, RewardLanguage};
use crate::run_dir::RunDir;
use crate::suggest::did_you_mean;
use crate::train_config::{ConfigError, TrainConfig};
use ogr_agents::agents::RewardJudge;
use ogr_sandbox::source_text::escaped;
use ogr_sandbox::{check_and_compile_on, EvalError, Registry, ScriptSource};
use std::path::{Path, PathBuf};

/// Why a reward file cannot be trained on.
#[derive(Debug, thiserror::Error)]
pub enum OwnRewardError {
    /// The file cannot be read.
    #[error("the reward file {}: {source}", .path.display())]
    Unreadable {
        /// The file.
        path: PathBuf,
        /// What failed.
        #[source]
        source: std::io::Error,
    },
    /// A `.wasm` file that is no WebAssembly module, or a Rhai file that is not UTF-8.
    #[error("the reward file {}: {message}", .path.display())]
    Unusable {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
    /// The reward does not compile, reads variables the registry lacks, fails on a
    /// reference frame (or on the registry's defaults when the run has no audit), or
    /// costs more than its budget (the problem at its line, with the excerpt).
    #[error("the reward file {origin} cannot train a run:\n{problem}")]
    Refused {
        /// The file.
        origin: String,
        /// What the checks found.
        problem: String,
    },
    /// The audit found the outcomes out of order.
    #[error("the reward file {origin} fails the reward audit (the run's `reward_audit`): the outcomes of the reference episodes must be ordered success > timeout > stopped > collision\n{table}(see `ogr reward audit {origin}`)")]
    Audit {
        /// The file.
        origin: String,
        /// The audit's table, or why it could not run.
        table: String,
    },
    /// The run's kept copy is not the text it started with.
    #[error("{}: the run's copy of its reward file ({source_file}) has changed since the run started (sha256 {found}, recorded {recorded}); restore it to resume", .path.display())]
    Changed {
        /// The kept copy.
        path: PathBuf,
        /// The file the run started with.
        source_file: String,
        /// Its hash now.
        found: String,
        /// Its hash in `config.toml`.
        recorded: String,
    },
    /// The run's configuration is not usable (its target, for the audit).
    #[error(transparent)]
    Config(#[from] ConfigError),
    /// The reference episodes could not be recorded.
    #[error(transparent)]
    Sim(#[from] ogr_sim::SimError),
    /// The kept copy could not be read or written.
    #[error(transparent)]
    File(#[from] FileError),
}

/// A reward file, read.
#[derive(Debug, Clone, PartialEq)]
pub struct OwnReward {
    /// The file as named.
    pub source: String,
    /// Its language.
    pub language: RewardLanguage,
    /// Its text (a `.wasm` binary printed as `.wat`).
    pub text: String,
}

impl OwnReward {
    /// Reads the reward file at `path`.
    pub fn read(path: &Path) -> Result<OwnReward, OwnRewardError> {
        let bytes = std::fs::read(path).map_err(|source| OwnRewardError::Unreadable {
            path: path.to_path_buf(),
            source,
        })?;
        let unusable = |message: String| OwnRewardError::Unusable {
            path: path.to_path_buf(),
            message,
        };
        let text = if path.extension().is_some_and(|e| e == "wasm") {
            wasmprinter::print_bytes(&bytes)
                .map_err(|e| unusable(format!("not a WebAssembly module: {e}")))?
        } else {
            String::from_utf8(bytes).map_err(|_| unusable("the file is not UTF-8 text".into()))?
        };
        Ok(OwnReward {
            source: path.display().to_string(),
            language: RewardLanguage::of(path),
            text,
        })
    }

    /// The reward as a script named `stem` (its extension the language's).
    pub fn script(&self, stem: &str) -> ScriptSource {
        self.language.source(stem, &self.text)
    }

    /// Checks the reward as the stage loop checks a generated one, before anything is
    /// trained: it compiles against `registry`, reads only variables it defines, and
    /// evaluates on the reference episodes' frames within the mean-cost budget; when
    /// `cfg.reward_audit` is on, the outcomes of those episodes must then be ordered.
    /// Every problem names the file (and its line).
    pub fn check(&self, registry: &Registry, cfg: &TrainConfig) -> Result<(), OwnRewardError> {
        let refused = |problem: String| OwnRewardError::Refused {
            origin: self.source.clone(),
            problem,
        };
        let src = ScriptSource {
            origin: self.source.clone(),
            ..self.script("reward")
        };
        let library = Library::cached(&cfg.target()?, cfg.sim_config().controller)?;
        let frames_fail =
            |e: EvalError| refused(format!("the registry fails on a reference episode: {e}"));
        let trial = library.trial(registry).map_err(frames_fail)?;
        let (checked, program) = check_and_compile_on(&src, registry, &cfg.limits, &trial)
            .map_err(|e| {
                let rendered = e.render(&self.text);
                refused(rendered.trim_start_matches("error: ").to_string())
            })?;
        let Some(mut program) = program else {
            let names = registry.variables().iter().map(|v| v.name.as_str());
            let lines: Vec<String> = checked
                .missing
                .iter()
                .map(|m| {
                    format!(
                        "{}:{}: `{}` is not in the registry {}{}",
                        self.source,
                        m.pos,
                        escaped(&m.name),
                        registry.file(),
                        did_you_mean(&m.name, names.clone())
                    )
                })
                .collect();
            return Err(refused(lines.join("\n")));
        };
        if !cfg.reward_audit {
            return Ok(());
        }
        let judge = AuditJudge {
            registry,
            library,
            trial,
        };
        judge
            .judge(&mut program)
            .map_err(|r| OwnRewardError::Audit {
                origin: self.source.clone(),
                table: r.problem,
            })
    }

    /// What `config.toml` records of it.
    pub fn record(&self) -> RewardFileRecord {
        RewardFileRecord {
            source: self.source.clone(),
            sha256: sha256_hex(&self.text),
        }
    }

    /// Keeps the text in the run directory (`own_reward.<extension>`).
    pub fn keep(&self, rd: &RunDir) -> Result<(), OwnRewardError> {
        Ok(crate::files::write_file(
            &rd.own_reward(self.language),
            &self.text,
        )?)
    }

    /// The copy a run kept of the reward file `record` names, refused when it is no
    /// longer the text the run started with.
    pub fn kept(rd: &RunDir, record: &RewardFileRecord) -> Result<OwnReward, OwnRewardError> {
        let language = RewardLanguage::of(Path::new(&record.source));
        let path = rd.own_reward(language);
        let text = std::fs::read_to_string(&path).map_err(|e| io(&path, e))?;
        let found = sha256_hex(&text);
        if found != record.sha256 {
            return Err(OwnRewardError::Changed {
                path,
                source_file: record.source.clone(),
                found,
                recorded: record.sha256.clone(),
            });
        }
        Ok(OwnReward {
            source: record.source.clone(),
            language,
            text,
        })
    }
}

/// SHA-256 of `text` as lowercase hex (the sandbox's script hash).
fn sha256_hex(text: &str) -> String {
    ScriptSource::rhai("", text).hash()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::train_config::Preset;
    use ogr_sandbox::{Frame, RewardProgram};

    fn registry() -> Registry {
        crate::glue::load_registry(
            &Path::new(env!("CARGO_MANIFEST_DIR")).join("../observation_registry.toml"),
        )
        .unwrap()
    }

    fn example(name: &str) -> PathBuf {
        Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../examples/rewards")
            .join(name)
    }

    /// The total of `reward` on the registry's defaults.
    fn total(reward: &OwnReward, registry: &Registry) -> f64 {
        let src = reward.script("t");
        let mut p = RewardProgram::compile(&src, registry, &Default::default()).unwrap();
        p.evaluate(&Frame::defaults(registry)).unwrap()
    }

    #[test]
    fn a_wasm_binary_is_kept_as_text_that_computes_the_same_reward() {
        let registry = registry();
        let wat = OwnReward::read(&example("overtaking.wat")).unwrap();
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("overtaking.wasm");
        std::fs::write(&path, wat::parse_str(&wat.text).unwrap()).unwrap();
        let wasm = OwnReward::read(&path).unwrap();
        assert_eq!(wasm.language, RewardLanguage::Wat);
        assert!(wasm.text.starts_with("(module"), "{}", wasm.text);
        assert_eq!(
            total(&wasm, &registry).to_bits(),
            total(&wat, &registry).to_bits()
        );
        wasm.check(&registry, &TrainConfig::preset(Preset::Tiny))
            .unwrap();
        // What is not a module is refused, naming the file.
        std::fs::write(&path, b"\0asm junk").unwrap();
        let e = OwnReward::read(&path).unwrap_err().to_string();
        assert!(
            e.contains("overtaking.wasm: not a WebAssembly module"),
            "{e}"
        );
    }

    #[test]
    fn a_kept_copy_is_read_back_only_while_unchanged() {
        let rhai = OwnReward::read(&example("overtaking.rhai")).unwrap();
        let dir = tempfile::tempdir().unwrap();
        let rd = RunDir::new(dir.path());
        rhai.keep(&rd).unwrap();
        let record = rhai.record();
        assert_eq!(OwnReward::kept(&rd, &record).unwrap(), rhai);
        std::fs::write(
            rd.own_reward(RewardLanguage::Rhai),
            "fn reward(obs) { 1.0 }",
        )
        .unwrap();
        let e = OwnReward::kept(&rd, &record).unwrap_err();
        assert!(matches!(e, OwnRewardError::Changed { .. }), "{e}");
    }
}

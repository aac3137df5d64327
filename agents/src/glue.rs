//! Glue between the simulator and the sandbox: the simulator's signals as the
//! catalogue registry `source = ...` entries resolve against, and where a run's
//! registry comes from (a file, or the one compiled into the binary).

use ogr_sandbox::{Registry, RegistryErrors, SignalCatalogue, SignalInfo, VarType};
use ogr_sim::SignalKind;
use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};
use std::borrow::Cow;
use std::path::{Path, PathBuf};

/// The simulator's signal catalogue as the sandbox sees it (registry `source = ...`
/// entries resolve against it).
pub fn sim_catalogue() -> SignalCatalogue {
    SignalCatalogue::new(ogr_sim::catalogue().iter().map(|s| SignalInfo {
        name: s.name.to_string(),
        ty: match s.kind {
            SignalKind::Float => VarType::Float,
            SignalKind::Int => VarType::Int,
            SignalKind::Bool => VarType::Bool,
        },
        unit: s.unit.to_string(),
        description: s.description.to_string(),
        range: s.range.map(|[lo, hi]| (lo, hi)),
        none: s.none,
    }))
}

/// The registry shipped with OGR-rs (the repository's `observation_registry.toml`),
/// compiled into every binary so `ogr` works from any directory.
pub const EMBEDDED_REGISTRY: &str = include_str!("../../observation_registry.toml");

/// The file name a registry in the working directory is looked for under.
pub const REGISTRY_FILE_NAME: &str = "observation_registry.toml";

/// What messages name the embedded registry by.
pub const EMBEDDED_NAME: &str = "embedded";

/// Where a run's observation registry comes from.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum RegistrySource {
    /// A file: named with `--registry`, or found in the working directory.
    File(PathBuf),
    /// [`EMBEDDED_REGISTRY`].
    Embedded,
    /// No registry named and none in the directory when the command started: the
    /// embedded registry until `DIR/observation_registry.toml` appears (a maintainer's
    /// copy with a variable a review asked for), that file from then on. Every read
    /// looks again, so a paused run takes up the file written while it waited.
    Local(PathBuf),
}

/// Which registry a run used: what `config.toml` and `report.md` record.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RegistryRecord {
    /// The file's path, or `"embedded"`.
    pub source: String,
    /// SHA-256 of the registry text, as lowercase hex.
    pub sha256: String,
}

/// Why a registry could not be loaded.
#[derive(Debug, thiserror::Error)]
pub enum RegistryLoadError {
    /// The named file cannot be read.
    #[error("cannot read the registry file {}: {source} (name an existing file with --registry, or leave the option out to use the embedded registry)", path.display())]
    Unreadable {
        /// The file.
        path: PathBuf,
        /// What failed.
        #[source]
        source: std::io::Error,
    },
    /// The text is not a valid registry (every problem, with file, line and field).
    #[error("{0}")]
    Invalid(#[from] RegistryErrors),
}

impl RegistrySource {
    /// The source a command uses: the file `named` on the command line when given
    /// (which must exist: a typo is an error, not a silent fallback), else
    /// [`REGISTRY_FILE_NAME`] in `dir` when there is one, else the embedded registry.
    pub fn resolve(named: Option<&Path>, dir: &Path) -> Result<RegistrySource, RegistryLoadError> {
        match named {
            Some(path) => match std::fs::metadata(path) {
                Ok(_) => Ok(RegistrySource::File(path.to_path_buf())),
                Err(source) => Err(RegistryLoadError::Unreadable {
                    path: path.to_path_buf(),
                    source,
                }),
            },
            None => {
                let local = dir.join(REGISTRY_FILE_NAME);
                Ok(if local.is_file() {
                    RegistrySource::File(local)
                } else {
                    RegistrySource::Local(dir.to_path_buf())
                })
            }
        }
    }

    /// What the source reads now: a [`RegistrySource::Local`] is the file once it
    /// exists, else the embedded registry.
    pub fn current(&self) -> RegistrySource {
        match self {
            RegistrySource::Local(dir) => {
                let local = dir.join(REGISTRY_FILE_NAME);
                if local.is_file() {
                    RegistrySource::File(local)
                } else {
                    RegistrySource::Embedded
                }
            }
            other => other.clone(),
        }
    }

    /// The path, or `"embedded"`: how messages and records name the source.
    pub fn name(&self) -> String {
        match self.current() {
            RegistrySource::File(p) => p.display().to_string(),
            _ => EMBEDDED_NAME.to_string(),
        }
    }

    /// The registry text.
    pub fn text(&self) -> Result<Cow<'static, str>, RegistryLoadError> {
        match self.current() {
            RegistrySource::File(path) => std::fs::read_to_string(&path)
                .map(Cow::Owned)
                .map_err(|source| RegistryLoadError::Unreadable { path, source }),
            _ => Ok(Cow::Borrowed(EMBEDDED_REGISTRY)),
        }
    }

    /// Reads and validates the registry against the simulator's signals.
    pub fn load(&self) -> Result<Registry, RegistryLoadError> {
        Ok(self.load_recorded()?.0)
    }

    /// [`RegistrySource::load`], with the record of what was read.
    pub fn load_recorded(&self) -> Result<(Registry, RegistryRecord), RegistryLoadError> {
        let now = self.current();
        let text = now.text()?;
        let registry = Registry::parse(&text, &now.name(), &sim_catalogue())?;
        let record = RegistryRecord {
            source: now.name(),
            sha256: sha256_hex(text.as_bytes()),
        };
        Ok((registry, record))
    }
}

fn sha256_hex(bytes: &[u8]) -> String {
    Sha256::digest(bytes)
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect()
}

/// The registry file at `path`, validated against the simulator's signals.
pub fn load_registry(path: &Path) -> Result<Registry, RegistryLoadError> {
    RegistrySource::File(path.to_path_buf()).load()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn without_a_name_or_a_local_file_the_embedded_registry_is_used() {
        let dir = tempfile::tempdir().unwrap();
        let src = RegistrySource::resolve(None, dir.path()).unwrap();
        assert_eq!(src.current(), RegistrySource::Embedded);
        let (registry, record) = src.load_recorded().unwrap();
        assert!(registry.index_of("ego_speed").is_some());
        assert_eq!(record.source, "embedded");
        assert_eq!(record.sha256, sha256_hex(EMBEDDED_REGISTRY.as_bytes()));
        assert_eq!(record.sha256.len(), 64);
    }

    #[test]
    fn a_registry_written_into_the_directory_later_is_read_from_then_on() {
        // What `ogr review accept` meets in a paused run that started on the embedded
        // registry: the maintainer's copy, with the variable, appears in the directory.
        let dir = tempfile::tempdir().unwrap();
        let src = RegistrySource::resolve(None, dir.path()).unwrap();
        assert!(src.load().unwrap().index_of("speed_twice").is_none());
        let text = format!(
            "{EMBEDDED_REGISTRY}\n[[variable]]\nname = \"speed_twice\"\ntype = \"float\"\nunit = \"m/s\"\nrange = [0.0, 100.0]\ndescription = \"Twice the ego speed.\"\nexpr = 'ego_speed * 2.0'\n"
        );
        let file = dir.path().join(REGISTRY_FILE_NAME);
        std::fs::write(&file, &text).unwrap();
        let (registry, record) = src.load_recorded().unwrap();
        assert!(registry.index_of("speed_twice").is_some());
        assert_eq!(record.source, file.display().to_string());
        assert_eq!(record.sha256, sha256_hex(text.as_bytes()));
        assert_eq!(src.current(), RegistrySource::File(file.clone()));
        // Removed again, the embedded registry is back.
        std::fs::remove_file(&file).unwrap();
        assert_eq!(src.load_recorded().unwrap().1.source, "embedded");
    }

    #[test]
    fn a_registry_in_the_directory_overrides_the_embedded_one() {
        let dir = tempfile::tempdir().unwrap();
        let text = format!(
            "{EMBEDDED_REGISTRY}\n[[variable]]\nname = \"speed_twice\"\ntype = \"float\"\nunit = \"m/s\"\nrange = [0.0, 100.0]\ndescription = \"Twice the ego speed.\"\nexpr = 'ego_speed * 2.0'\n"
        );
        std::fs::write(dir.path().join(REGISTRY_FILE_NAME), &text).unwrap();
        let src = RegistrySource::resolve(None, dir.path()).unwrap();
        assert_eq!(
            src,
            RegistrySource::File(dir.path().join(REGISTRY_FILE_NAME))
        );
        let (registry, record) = src.load_recorded().unwrap();
        assert!(registry.index_of("speed_twice").is_some());
        assert_eq!(
            record.source,
            dir.path().join(REGISTRY_FILE_NAME).display().to_string()
        );
        assert_ne!(record.sha256, sha256_hex(EMBEDDED_REGISTRY.as_bytes()));
    }

    #[test]
    fn a_named_file_that_is_missing_is_an_error_naming_it() {
        let dir = tempfile::tempdir().unwrap();
        let missing = dir.path().join("no-such-registry.toml");
        let err = RegistrySource::resolve(Some(&missing), dir.path()).unwrap_err();
        assert!(
            matches!(err, RegistryLoadError::Unreadable { .. }),
            "{err:?}"
        );
        let text = err.to_string();
        assert!(text.contains(&missing.display().to_string()), "{text}");
        assert!(!text.contains("line 0") && !text.contains(":0:"), "{text}");
    }

    #[test]
    fn an_invalid_file_reports_its_problems_with_its_path() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("bad.toml");
        std::fs::write(&path, "[[variable]]\nname = \"x\"\n").unwrap();
        let err = RegistrySource::resolve(Some(&path), dir.path())
            .unwrap()
            .load()
            .unwrap_err();
        assert!(matches!(err, RegistryLoadError::Invalid(_)), "{err:?}");
        assert!(err.to_string().contains("bad.toml"), "{err}");
    }
}

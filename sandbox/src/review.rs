//! Human review requests for variables a reward wanted but the registry lacks.
//!
//! One TOML file per request under a reviews directory, e.g.
//! `reviews/lateral_accel-1a2b3c4d.toml`. A request is created `pending`; a
//! maintainer adds the variable to `observation_registry.toml` and accepts it
//! (`ogr review accept ID`), or rejects it with a reason. Files are written to a
//! temporary name and renamed, so a crash never leaves half a request.
//!
//! A script may propose what it wants with a comment line, which the request records:
//!
//! ```text
//! // @var lateral_accel: float [m/s^2] lateral acceleration of the ego
//! ```

use crate::analysis::ObsRead;
use crate::registry::{Registry, VarType};
use crate::source_text::escaped;
use crate::utc::utc_now;
use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};
use std::fmt;
use std::path::{Path, PathBuf};

/// Where a request stands.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ReviewStatus {
    /// Waiting for a maintainer.
    Pending,
    /// The registry now defines the variable.
    Accepted,
    /// The maintainer declined, with a reason.
    Rejected,
}

impl fmt::Display for ReviewStatus {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Self::Pending => "pending",
            Self::Accepted => "accepted",
            Self::Rejected => "rejected",
        })
    }
}

/// What a script proposed for a variable it wants (all optional).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Proposal {
    /// Proposed type: `float`, `int` or `bool`.
    #[serde(default, skip_serializing_if = "Option::is_none", rename = "type")]
    pub ty: Option<String>,
    /// Proposed unit.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub unit: Option<String>,
    /// Proposed meaning.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub meaning: Option<String>,
}

/// One request, as stored on disk.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ReviewRequest {
    /// `<variable>-<8 hex digits>`, stable for a (variable, script) pair.
    pub id: String,
    /// The variable wanted.
    pub variable: String,
    /// Where it stands.
    pub status: ReviewStatus,
    /// What the script proposed.
    #[serde(default)]
    pub proposed: Proposal,
    /// SHA-256 of the requesting script.
    pub script_hash: String,
    /// Path or label of the requesting script.
    pub script_path: String,
    /// Free text: where the request came from, e.g. `stage 2, branch 3`.
    pub origin: String,
    /// When it was filed (UTC, RFC 3339).
    pub created: String,
    /// When it last changed (UTC, RFC 3339).
    pub updated: String,
    /// The maintainer's comment, given on accept or reject.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub reviewer_comment: Option<String>,
}

/// A problem with the review store.
#[derive(Debug, thiserror::Error)]
pub enum ReviewError {
    /// A file could not be read or written.
    #[error("{path}: {source}")]
    Io {
        /// The file or directory.
        path: String,
        /// The I/O error.
        source: std::io::Error,
    },
    /// A request file is not a valid request.
    #[error("{path}: not a valid review request: {message}")]
    Malformed {
        /// The file.
        path: String,
        /// What is wrong.
        message: String,
    },
    /// No request has this id.
    #[error("no review request `{0}` (see `ogr review list`)")]
    NotFound(String),
    /// A name from a script (a variable) or from the command line or a request file
    /// (an id) cannot become a file name: it is not a plain identifier.
    #[error("{what} `{name}` cannot name a review request file: {rule}")]
    UnsafeName {
        /// `variable` or `request id`.
        what: &'static str,
        /// The name, escaped for printing.
        name: String,
        /// What a name may contain.
        rule: &'static str,
    },
    /// `accept` was asked before the registry defines the variable.
    #[error("cannot accept `{id}`: the registry ({registry}) does not define `{variable}` yet; add a [[variable]] named `{variable}` to it first")]
    NotInRegistry {
        /// The request.
        id: String,
        /// The variable.
        variable: String,
        /// The registry file consulted.
        registry: String,
    },
    /// The request was already decided.
    #[error("`{id}` is already {status}")]
    AlreadyDecided {
        /// The request.
        id: String,
        /// Its status.
        status: ReviewStatus,
    },
}

/// The outcome of accepting a request.
#[derive(Debug, Clone, PartialEq)]
pub struct Accepted {
    /// The updated request.
    pub request: ReviewRequest,
    /// Every script that asked for the same variable and can now be rechecked.
    pub recheck: Vec<String>,
}

/// The requests in one directory.
#[derive(Debug, Clone)]
pub struct ReviewStore {
    dir: PathBuf,
}

impl ReviewStore {
    /// The store in `dir` (created on the first request).
    pub fn new(dir: impl Into<PathBuf>) -> Self {
        Self { dir: dir.into() }
    }

    /// Its directory.
    pub fn dir(&self) -> &Path {
        &self.dir
    }

    /// Files a request for `read` by the script `script_path` (hash `script_hash`).
    /// Returns the request and whether it is new: asking twice for the same variable
    /// from the same script files nothing new.
    pub fn file(
        &self,
        read: &ObsRead,
        proposed: Proposal,
        script_path: &str,
        script_hash: &str,
        origin: &str,
    ) -> Result<(ReviewRequest, bool), ReviewError> {
        if !crate::registry::is_identifier(&read.name) {
            return Err(ReviewError::UnsafeName {
                what: "variable",
                name: escaped(&read.name).into_owned(),
                rule: "a registry variable is an ASCII letter or `_` followed by letters, digits or `_`",
            });
        }
        let id = request_id(&read.name, script_hash);
        match self.get(&id) {
            Ok(existing) => return Ok((existing, false)),
            Err(ReviewError::NotFound(_)) => {}
            Err(e) => return Err(e),
        }
        let now = utc_now();
        let request = ReviewRequest {
            id,
            variable: read.name.clone(),
            status: ReviewStatus::Pending,
            proposed,
            script_hash: script_hash.into(),
            script_path: script_path.into(),
            origin: origin.into(),
            created: now.clone(),
            updated: now,
            reviewer_comment: None,
        };
        self.write(&request)?;
        Ok((request, true))
    }

    /// Every request, oldest first, and the files that could not be read.
    pub fn list(&self) -> Result<(Vec<ReviewRequest>, Vec<ReviewError>), ReviewError> {
        let entries = match std::fs::read_dir(&self.dir) {
            Ok(e) => e,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
                return Ok((Vec::new(), Vec::new()))
            }
            Err(source) => {
                return Err(ReviewError::Io {
                    path: self.dir.display().to_string(),
                    source,
                })
            }
        };
        let mut requests = Vec::new();
        let mut problems = Vec::new();
        for entry in entries.flatten() {
            let path = entry.path();
            if path.extension().and_then(|e| e.to_str()) != Some("toml") {
                continue;
            }
            match read_request(&path) {
                Ok(r) => requests.push(r),
                Err(e) => problems.push(e),
            }
        }
        requests.sort_by(|a, b| (&a.created, &a.id).cmp(&(&b.created, &b.id)));
        Ok((requests, problems))
    }

    /// The pending requests.
    pub fn pending(&self) -> Result<Vec<ReviewRequest>, ReviewError> {
        Ok(self
            .list()?
            .0
            .into_iter()
            .filter(|r| r.status == ReviewStatus::Pending)
            .collect())
    }

    /// The request `id`.
    pub fn get(&self, id: &str) -> Result<ReviewRequest, ReviewError> {
        let path = self.path_of(id)?;
        if !path.exists() {
            return Err(ReviewError::NotFound(id.into()));
        }
        let request = read_request(&path)?;
        // The id inside names the file `write` replaces: it must be this file's.
        if request.id != id {
            return Err(ReviewError::Malformed {
                path: path.display().to_string(),
                message: format!(
                    "its id is `{}`, not the file's name `{id}`",
                    escaped(&request.id)
                ),
            });
        }
        Ok(request)
    }

    /// Accepts `id`: only once `registry` defines the variable.
    pub fn accept(
        &self,
        id: &str,
        registry: &Registry,
        comment: Option<&str>,
    ) -> Result<Accepted, ReviewError> {
        let mut request = self.get(id)?;
        if request.status != ReviewStatus::Pending {
            return Err(ReviewError::AlreadyDecided {
                id: id.into(),
                status: request.status,
            });
        }
        if registry.index_of(&request.variable).is_none() {
            return Err(ReviewError::NotInRegistry {
                id: id.into(),
                variable: request.variable.clone(),
                registry: registry.file().into(),
            });
        }
        request.status = ReviewStatus::Accepted;
        request.updated = utc_now();
        request.reviewer_comment = comment.map(str::to_string);
        self.write(&request)?;
        let mut recheck: Vec<String> = self
            .list()?
            .0
            .into_iter()
            .filter(|r| r.variable == request.variable)
            .map(|r| r.script_path)
            .collect();
        recheck.sort();
        recheck.dedup();
        Ok(Accepted { request, recheck })
    }

    /// Rejects `id` with the reason `why`.
    pub fn reject(&self, id: &str, why: &str) -> Result<ReviewRequest, ReviewError> {
        let mut request = self.get(id)?;
        if request.status != ReviewStatus::Pending {
            return Err(ReviewError::AlreadyDecided {
                id: id.into(),
                status: request.status,
            });
        }
        request.status = ReviewStatus::Rejected;
        request.updated = utc_now();
        request.reviewer_comment = Some(why.into());
        self.write(&request)?;
        Ok(request)
    }

    /// The file of request `id`, inside the store's directory: the one check every
    /// read and write goes through (an id is letters, digits, `_` and `-` only, so it
    /// has no separator, `..`, leading `/`, NUL or control character).
    fn path_of(&self, id: &str) -> Result<PathBuf, ReviewError> {
        if !is_safe_id(id) {
            return Err(ReviewError::UnsafeName {
                what: "request id",
                name: escaped(id).into_owned(),
                rule: "an id is ASCII letters, digits, `_` and `-`",
            });
        }
        Ok(self.dir.join(format!("{id}.toml")))
    }

    fn write(&self, request: &ReviewRequest) -> Result<(), ReviewError> {
        let io = |path: &Path| {
            let path = path.display().to_string();
            move |source| ReviewError::Io { path, source }
        };
        let path = self.path_of(&request.id)?;
        std::fs::create_dir_all(&self.dir).map_err(io(&self.dir))?;
        let text = toml::to_string(request).map_err(|e| ReviewError::Malformed {
            path: request.id.clone(),
            message: e.to_string(),
        })?;
        let tmp = path.with_extension("toml.tmp");
        std::fs::write(&tmp, text).map_err(io(&tmp))?;
        std::fs::rename(&tmp, &path).map_err(io(&path))
    }
}

fn read_request(path: &Path) -> Result<ReviewRequest, ReviewError> {
    let shown = path.display().to_string();
    let text = std::fs::read_to_string(path).map_err(|source| ReviewError::Io {
        path: shown.clone(),
        source,
    })?;
    toml::from_str(&text).map_err(|e| ReviewError::Malformed {
        path: shown,
        message: e.message().trim().to_string(),
    })
}

/// `<variable>-<first 8 hex digits of sha256(variable, script hash)>`.
pub fn request_id(variable: &str, script_hash: &str) -> String {
    let digest = Sha256::digest(format!("{variable}\n{script_hash}").as_bytes());
    let hex: String = digest.iter().take(4).map(|b| format!("{b:02x}")).collect();
    format!("{variable}-{hex}")
}

/// Ids are file names: only ASCII letters, digits, `_` and `-`, not starting with `-`.
fn is_safe_id(id: &str) -> bool {
    !id.is_empty()
        && !id.starts_with('-')
        && id
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-')
}

/// The `// @var name: type [unit] meaning` proposals in a script's comments.
pub fn proposals(script: &str) -> Vec<(String, Proposal)> {
    let mut out = Vec::new();
    for line in script.lines() {
        let Some(rest) = line.trim_start().strip_prefix("//") else {
            continue;
        };
        let Some(rest) = rest.trim_start().strip_prefix("@var") else {
            continue;
        };
        let Some((name, rest)) = rest.split_once(':') else {
            continue;
        };
        let name = name.trim();
        if !crate::registry::is_identifier(name) {
            continue;
        }
        let mut rest = rest.trim();
        let mut proposal = Proposal::default();
        if let Some((ty, tail)) = rest
            .split_once(|c: char| c.is_whitespace())
            .or(Some((rest, "")))
        {
            if VarType::parse(ty).is_some() {
                proposal.ty = Some(ty.into());
                rest = tail.trim();
            }
        }
        if let Some(tail) = rest.strip_prefix('[') {
            if let Some((unit, tail)) = tail.split_once(']') {
                proposal.unit = Some(unit.trim().into());
                rest = tail.trim();
            }
        }
        if !rest.is_empty() {
            proposal.meaning = Some(rest.into());
        }
        out.push((name.to_string(), proposal));
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reads_proposals_from_comments() {
        let p = proposals("// @var lateral_accel: float [m/s^2] lateral acceleration\nfn reward(obs) {}\n// @var bad name: float");
        assert_eq!(p.len(), 1);
        assert_eq!(p[0].0, "lateral_accel");
        assert_eq!(p[0].1.ty.as_deref(), Some("float"));
        assert_eq!(p[0].1.unit.as_deref(), Some("m/s^2"));
        assert_eq!(p[0].1.meaning.as_deref(), Some("lateral acceleration"));
    }
}

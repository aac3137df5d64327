//! Reading and writing a run's files, with errors that name the file.

use serde::de::DeserializeOwned;
use serde::Serialize;
use std::path::Path;

/// A file of a run that could not be read or written.
#[derive(Debug, thiserror::Error)]
#[error("{path}: {source}")]
pub struct FileError {
    /// The file.
    pub path: String,
    /// What failed.
    #[source]
    pub source: std::io::Error,
}

/// The error of `source` on `path`.
pub fn io(path: &Path, source: std::io::Error) -> FileError {
    FileError {
        path: path.display().to_string(),
        source,
    }
}

/// Writes `text` to `path`, creating its directory.
pub fn write_file(path: &Path, text: &str) -> Result<(), FileError> {
    if let Some(d) = path.parent() {
        std::fs::create_dir_all(d).map_err(|e| io(d, e))?;
    }
    std::fs::write(path, text).map_err(|e| io(path, e))
}

/// Writes `value` to `path` as pretty JSON, creating its directory.
pub fn write_json<T: Serialize>(path: &Path, value: &T) -> Result<(), FileError> {
    let text = serde_json::to_string_pretty(value).map_err(|e| io(path, e.into()))?;
    write_file(path, &text)
}

/// Reads the JSON file at `path`.
pub fn read_json<T: DeserializeOwned>(path: &Path) -> Result<T, FileError> {
    let text = std::fs::read_to_string(path).map_err(|e| io(path, e))?;
    serde_json::from_str(&text).map_err(|e| {
        io(
            path,
            std::io::Error::new(std::io::ErrorKind::InvalidData, e),
        )
    })
}

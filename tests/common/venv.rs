//! A Python venv an outside component's tests need, installed by the repo's own script
//! (cached under target/). Without Python or PyPI the tests say so loudly and skip,
//! unless the component's `OGR_REQUIRE_*` variable is set (scripts/test.sh sets them),
//! when they fail.

use std::path::{Path, PathBuf};
use std::process::Command;

/// What `script` (from the repository root) installs and prints — the venv's `python`,
/// or its `ray` — or None (said loudly) when it cannot; a failure when `require_var` is
/// set.
pub fn installed(script: &str, require_var: &str, what: &str) -> Option<PathBuf> {
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join(script);
    let out = Command::new(&script).output().unwrap();
    if !out.status.success() {
        let why = format!(
            "the {what} tests need Python and PyPI; {} failed ({}):\n{}",
            script.display(),
            out.status,
            String::from_utf8_lossy(&out.stderr)
        );
        assert!(
            std::env::var_os(require_var).is_none(),
            "{require_var} is set, but {why}"
        );
        eprintln!("\n*** SKIPPED: {why}\n");
        return None;
    }
    Some(PathBuf::from(String::from_utf8_lossy(&out.stdout).trim()))
}

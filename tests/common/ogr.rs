//! The `ogr` binary as the end-to-end tests run it: on the shipped registry, in a
//! directory of the test's.

use std::path::Path;
use std::process::Command;

/// Runs `ogr ARGS` in `cwd`: its exit status, stdout and stderr.
pub fn ogr(args: &[&str], cwd: &Path) -> (i32, String, String) {
    let root = env!("CARGO_MANIFEST_DIR");
    let out = Command::new(env!("CARGO_BIN_EXE_ogr"))
        .args(["--registry", &format!("{root}/observation_registry.toml")])
        .args(args)
        .current_dir(cwd)
        .output()
        .expect("the ogr binary runs");
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

//! Puts the commit the binary is built from into `ogr --version` (`OGR_COMMIT`):
//! `git rev-parse` when the source is a git checkout, else `unknown` (a source archive,
//! no git installed).

use std::process::Command;

fn git(args: &[&str]) -> Option<String> {
    let out = Command::new("git").args(args).output().ok()?;
    let text = String::from_utf8(out.stdout).ok()?;
    let text = text.trim();
    (out.status.success() && !text.is_empty()).then(|| text.to_string())
}

fn main() {
    let commit = git(&["rev-parse", "--short=12", "HEAD"]);
    println!(
        "cargo:rustc-env=OGR_COMMIT=commit {}",
        commit.as_deref().unwrap_or("unknown")
    );
    // Built again when HEAD moves (a commit, a checkout); the files exist only in a
    // checkout. (A path that does not exist would make every build run this again.)
    let branch = git(&["symbolic-ref", "-q", "HEAD"]);
    for name in std::iter::once("HEAD").chain(branch.as_deref()) {
        if let Some(p) = git(&["rev-parse", "--git-path", name]) {
            if std::path::Path::new(&p).exists() {
                println!("cargo:rerun-if-changed={p}");
            }
        }
    }
    println!("cargo:rerun-if-changed=build.rs");
}

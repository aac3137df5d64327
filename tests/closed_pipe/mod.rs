//! A check shared by the end-to-end tests: a command whose reader has gone ends
//! quietly (`ogr … | head`).

use std::path::Path;
use std::process::Command;

/// Runs `ogr ARGS` with stdout into a pipe whose reader is already gone (`ogr … | head
/// -0`), and checks that the process ended by SIGPIPE, quietly: no panic, no message.
#[cfg(unix)]
pub fn ends_quietly(args: &[&str], cwd: &Path) {
    use std::os::unix::process::ExitStatusExt;
    let (reader, writer) = std::io::pipe().unwrap();
    drop(reader);
    let root = env!("CARGO_MANIFEST_DIR");
    let out = Command::new(env!("CARGO_BIN_EXE_ogr"))
        .args(["--registry", &format!("{root}/observation_registry.toml")])
        .args(args)
        .current_dir(cwd)
        .stdout(writer)
        .output()
        .expect("the ogr binary runs");
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!err.contains("panicked"), "{args:?}: {err}");
    assert!(!err.contains("Broken pipe"), "{args:?}: {err}");
    assert_eq!(
        out.status.signal(),
        Some(libc::SIGPIPE),
        "{args:?}: {:?}: {err}",
        out.status
    );
}

//! SIGINT / SIGTERM during `ogr train`: say what the run kept and how to continue it,
//! then exit with status 130.
//!
//! [`hold`] blocks both signals on the calling thread before any other thread exists (so
//! every thread inherits the mask and none is ended by them); [`watch`] starts the one
//! thread that waits for them (`sigwait`). Child processes start with an empty mask
//! (the standard library resets it), so they are stopped by the signals as before.

use ogr_engine::memory::Memory;
use ogr_engine::run_dir::RunDir;
use std::path::{Path, PathBuf};

/// The status an interrupted `ogr train` exits with (128 + SIGINT, as a shell reports).
pub const INTERRUPTED: i32 = 130;

#[cfg(unix)]
fn signals() -> libc::sigset_t {
    // SAFETY: `sigemptyset` / `sigaddset` only write the set they are given, which is
    // a valid, owned `sigset_t`; the signal numbers are valid.
    unsafe {
        let mut set: libc::sigset_t = std::mem::zeroed();
        libc::sigemptyset(&mut set);
        libc::sigaddset(&mut set, libc::SIGINT);
        libc::sigaddset(&mut set, libc::SIGTERM);
        set
    }
}

/// Blocks SIGINT and SIGTERM on this thread and every thread it starts from now on;
/// call first, before any other thread is started.
pub fn hold() {
    #[cfg(unix)]
    {
        let set = signals();
        // SAFETY: `pthread_sigmask` changes only the calling thread's mask; the set is
        // valid and the old mask is not asked for.
        unsafe {
            libc::pthread_sigmask(libc::SIG_BLOCK, &set, std::ptr::null_mut());
        }
    }
}

/// Starts the thread that, on SIGINT or SIGTERM, prints what the run in `dir` kept and
/// the command that resumes it, then ends the process with [`INTERRUPTED`].
pub fn watch(dir: PathBuf) {
    #[cfg(unix)]
    std::thread::spawn(move || {
        let set = signals();
        let mut signal = 0;
        // SAFETY: both signals are blocked in every thread (`hold`), so `sigwait`
        // takes them from the pending set; `set` and `signal` are valid for the call.
        let rc = unsafe { libc::sigwait(&set, &mut signal) };
        if rc != 0 {
            return;
        }
        eprintln!("\n{}", kept(&dir));
        std::process::exit(INTERRUPTED);
    });
    #[cfg(not(unix))]
    let _ = dir;
}

/// What an interrupted run in `dir` keeps, read from its memory, and how to resume it.
pub fn kept(dir: &Path) -> String {
    let rd = RunDir::new(dir);
    let shown = dir.display();
    if !rd.memory().exists() {
        return format!("interrupted: the run in {shown} had not started; nothing was kept");
    }
    let stages = ogr_engine::stage_loop::read_config(dir)
        .ok()
        .map(|c| c.schedule.stages());
    let done = Memory::open(&rd.memory())
        .ok()
        .and_then(|m| {
            let run = ogr_engine::stage_loop::the_run(&m, dir).ok()?;
            m.last_completed_stage(run).ok()
        })
        .unwrap_or(0);
    let of = stages.map_or(String::new(), |n| format!(" of {n}"));
    let what = match done {
        d if stages.is_some_and(|n| d >= n) => {
            format!("all {d} stages are kept; the final evaluation will be made again")
        }
        0 => format!("no stage{of} was completed; stage 1 will run again"),
        1 => format!("stage 1{of} is kept; stage 2 will run from its start"),
        d => format!(
            "stages 1–{d}{of} are kept; stage {} will run from its start",
            d + 1
        ),
    };
    format!(
        "interrupted: {what} (in {shown})\nresume with: ogr train --resume {}",
        shell_word(&shown.to_string())
    )
}

/// `s` as one shell word: as it is when it needs no quoting, else in single quotes.
pub fn shell_word(s: &str) -> String {
    let plain = !s.is_empty()
        && s.chars()
            .all(|c| c.is_ascii_alphanumeric() || "/._-+:,=@%".contains(c));
    if plain {
        s.to_string()
    } else {
        format!("'{}'", s.replace('\'', r"'\''"))
    }
}

/// Starts the thread that sets `flag` on SIGINT or SIGTERM (after [`hold`]), for a
/// command that ends itself cleanly (`ogr ros drive` commands the vehicle to zero).
pub fn flag_on_signal(flag: std::sync::Arc<std::sync::atomic::AtomicBool>) {
    #[cfg(unix)]
    std::thread::spawn(move || {
        let set = signals();
        let mut signal = 0;
        // SAFETY: as in `watch`: both signals are blocked in every thread, `set` and
        // `signal` are valid for the call.
        if unsafe { libc::sigwait(&set, &mut signal) } == 0 {
            flag.store(true, std::sync::atomic::Ordering::Relaxed);
        }
    });
    #[cfg(not(unix))]
    let _ = flag;
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_path_with_spaces_or_quotes_is_one_shell_word() {
        assert_eq!(shell_word("runs/a-b_1.x"), "runs/a-b_1.x");
        assert_eq!(shell_word("my runs/x"), "'my runs/x'");
        assert_eq!(shell_word("it's"), r"'it'\''s'");
    }

    #[test]
    fn a_run_that_wrote_nothing_keeps_nothing() {
        let tmp = tempfile::tempdir().unwrap();
        let text = kept(&tmp.path().join("r"));
        assert!(text.contains("nothing was kept"), "{text}");
        assert!(!text.contains("resume with"), "{text}");
    }
}

//! The sandbox's two fuzzers, for as long as asked:
//!
//! * Rhai: random scripts of the whole grammar (`tests/common/grammar.rs`), every form
//!   of each run on random frames and compared (`tests/common/differential.rs`);
//! * WebAssembly: arbitrary valid modules from `wasm-smith`
//!   (`tests/common/wasm_fuzz.rs`), each refused with a message or run within its
//!   limits.
//!
//! ```sh
//! cargo run --release -p ogr-sandbox --example fuzz -- --seconds 60 [--out DIR] [--only rhai|wasm]
//! ```
//!
//! Prints cases per second; saves every failing input to DIR (default
//! `fuzz-failures`) and exits with status 1 if there was one.

#[path = "../tests/common/mod.rs"]
mod common;

use common::differential::{run_forms, Rng, Tally};
use common::grammar::{random_registry, rich_script};
use common::wasm_fuzz::{module, run};
use std::path::PathBuf;
use std::time::{Duration, Instant, SystemTime};

struct Args {
    seconds: f64,
    out: PathBuf,
    rhai: bool,
    wasm: bool,
}

fn args() -> Result<Args, String> {
    let mut a = Args {
        seconds: 10.0,
        out: PathBuf::from("fuzz-failures"),
        rhai: true,
        wasm: true,
    };
    let mut it = std::env::args().skip(1);
    while let Some(flag) = it.next() {
        let mut value = || it.next().ok_or(format!("{flag} needs a value"));
        match flag.as_str() {
            "--seconds" => a.seconds = value()?.parse().map_err(|e| format!("--seconds: {e}"))?,
            "--out" => a.out = PathBuf::from(value()?),
            "--only" => match value()?.as_str() {
                "rhai" => a.wasm = false,
                "wasm" => a.rhai = false,
                other => return Err(format!("--only rhai|wasm, not {other}")),
            },
            other => return Err(format!("unknown argument {other}")),
        }
    }
    Ok(a)
}

/// Writes a failing input and its report; returns the path.
fn save(out: &PathBuf, name: &str, bytes: &[u8], report: &str) -> PathBuf {
    let _ = std::fs::create_dir_all(out);
    let path = out.join(name);
    let _ = std::fs::write(&path, bytes);
    let _ = std::fs::write(path.with_extension("txt"), report);
    path
}

fn main() {
    let a = match args() {
        Ok(a) => a,
        Err(e) => {
            eprintln!("{e}");
            std::process::exit(2);
        }
    };
    let seed = SystemTime::now()
        .duration_since(SystemTime::UNIX_EPOCH)
        .map_or(1, |d| d.as_nanos() as u64);
    println!("seed {seed:#x}, {} s", a.seconds);
    let mut rng = Rng(seed | 1);
    let (rhai_registry, wasm_registry) = (random_registry(), common::registry());
    let wasm_frame = common::frame(&wasm_registry);
    let (mut rhai_cases, mut wasm_cases, mut rhai_time, mut wasm_time) =
        (0u64, 0u64, Duration::ZERO, Duration::ZERO);
    let mut tally = Tally::default();
    let mut failures = 0;
    let deadline = Instant::now() + Duration::from_secs_f64(a.seconds);
    let mut turn = 0u64;
    while Instant::now() < deadline {
        turn += 1;
        if a.rhai && (turn.is_multiple_of(2) || !a.wasm) {
            let case_seed = rng.next();
            let src = rich_script(&mut Rng(case_seed | 1));
            let before = tally.mismatches;
            let t = Instant::now();
            run_forms(&src, &rhai_registry, 200, case_seed, &mut tally);
            rhai_time += t.elapsed();
            rhai_cases += 1;
            if tally.mismatches > before {
                failures += 1;
                let report = tally.first.last().cloned().unwrap_or_default();
                let path = save(
                    &a.out,
                    &format!("rhai-{case_seed:016x}.rhai"),
                    src.as_bytes(),
                    &report,
                );
                println!("mismatch: {}", path.display());
            }
        } else if a.wasm {
            let case_seed = rng.next();
            let mut r = Rng(case_seed | 1);
            let data: Vec<u8> = (0..4096).map(|_| r.next() as u8).collect();
            let Some(bytes) = module(&data) else { continue };
            let t = Instant::now();
            let outcome = run(&bytes, &wasm_registry, &wasm_frame);
            wasm_time += t.elapsed();
            wasm_cases += 1;
            if let Err(violation) = outcome {
                failures += 1;
                let path = save(
                    &a.out,
                    &format!("wasm-{case_seed:016x}.wasm"),
                    &bytes,
                    &violation,
                );
                println!("violation: {} ({violation})", path.display());
            }
        }
    }
    let rate = |n: u64, t: Duration| n as f64 / t.as_secs_f64().max(1e-9);
    if a.rhai {
        println!(
            "rhai: {rhai_cases} scripts ({:.1} per second), {} compiled, {} evaluations in every form, {} mismatches",
            rate(rhai_cases, rhai_time),
            tally.compiled,
            tally.frames,
            tally.mismatches
        );
    }
    if a.wasm {
        println!(
            "wasm: {wasm_cases} modules ({:.1} per second)",
            rate(wasm_cases, wasm_time)
        );
    }
    println!("failing inputs: {failures}");
    if failures > 0 {
        std::process::exit(1);
    }
}

//! Evaluation times of the corpus of model-style rewards (`tests/corpus`), in each
//! form, measured side by side in one process on the registry's typical frame.
//!
//! ```sh
//! cargo run --release -p ogr-sandbox --example corpus [-- --seconds 0.2]
//! ```
//!
//! Prints, per script, the form it runs in and ns per evaluation compiled, lowered
//! and interpreted; then the share compiled and the medians.

#[path = "../tests/common/mod.rs"]
mod common;

use ogr_sandbox::{bench, Frame, FrameBuilder, Limits, RewardProgram, ScriptSource};

/// Nanoseconds per evaluation of `p` on `frame`, for about `seconds` (NaN for a script
/// that fails on the frame).
fn ns_per_eval(p: &mut RewardProgram, frame: &Frame, seconds: f64) -> f64 {
    bench::ns_per_eval(p, frame, seconds).unwrap_or(f64::NAN)
}

fn median(mut v: Vec<f64>) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(f64::total_cmp);
    let m = v.len() / 2;
    if v.len() % 2 == 1 {
        v[m]
    } else {
        (v[m - 1] + v[m]) / 2.0
    }
}

fn main() {
    let seconds: f64 = std::env::args()
        .skip_while(|a| a != "--seconds")
        .nth(1)
        .and_then(|s| s.parse().ok())
        .unwrap_or(0.2);
    let registry = common::shipped_registry();
    // Mid-range where the registry has no default, then the derived variables.
    let mut frame = bench::typical_frame(&registry);
    let _ = FrameBuilder::new(&registry).and_then(|mut b| b.compute_derived(&mut frame));
    let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/corpus");
    let mut paths: Vec<_> = std::fs::read_dir(dir)
        .expect("the corpus directory")
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|e| e == "rhai"))
        .collect();
    paths.sort();
    let (mut compiled, mut lowered, mut interpreted) = (Vec::new(), Vec::new(), Vec::new());
    let mut all = Vec::new();
    println!(
        "{:<32} {:<22} {:>10} {:>10} {:>10}",
        "script", "runs as", "compiled", "lowered", "interp."
    );
    for path in &paths {
        let name = path
            .file_stem()
            .map_or(String::new(), |s| s.to_string_lossy().into_owned());
        let Ok(source) = ScriptSource::load(path) else {
            continue;
        };
        let Ok(mut p) = RewardProgram::compile(&source, &registry, &Limits::default()) else {
            println!("{name:<32} does not compile");
            continue;
        };
        let form = p.runtime_name();
        let cell = |p: &mut RewardProgram, form: &str, out: &mut Vec<f64>| {
            if p.runtime_name() == form {
                let ns = ns_per_eval(p, &frame, seconds);
                out.push(ns);
                format!("{ns:.0}")
            } else {
                "-".to_string()
            }
        };
        let c = cell(&mut p, "rhai (compiled wasm)", &mut compiled);
        p.force_lowered();
        let l = cell(&mut p, "rhai (lowered)", &mut lowered);
        p.force_interpreter();
        let ns = ns_per_eval(&mut p, &frame, seconds);
        interpreted.push(ns);
        all.push(ns);
        println!("{name:<32} {form:<22} {c:>10} {l:>10} {ns:>10.0}");
    }
    println!(
        "compiled: {} of {} scripts ({:.0} %)",
        compiled.len(),
        all.len(),
        100.0 * compiled.len() as f64 / all.len().max(1) as f64
    );
    println!(
        "median ns per evaluation: compiled {:.0}, lowered {:.0}, interpreted {:.0}",
        median(compiled),
        median(lowered),
        median(interpreted)
    );
}

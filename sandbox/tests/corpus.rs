//! The corpus of model-style rewards (`tests/corpus/*.rhai`, see its README): the
//! share that compiles to WebAssembly, why the others do not, and every form of each
//! script on the same frames.
//!
//! ```sh
//! cargo test -p ogr-sandbox --test corpus -- --nocapture
//! cargo run --release -p ogr-sandbox --example corpus   # evaluation times
//! ```

mod common;
use common::differential::{run_forms, Tally};

/// Frames each script runs on in every form.
const FRAMES: usize = 1_000;

fn corpus() -> Vec<(String, String)> {
    let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/corpus");
    let mut scripts: Vec<(String, String)> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "rhai"))
        .map(|p| {
            let name = p.file_stem().unwrap().to_string_lossy().into_owned();
            (name, std::fs::read_to_string(&p).unwrap())
        })
        .collect();
    scripts.sort();
    scripts
}

#[test]
fn most_of_the_corpus_compiles_and_every_form_agrees() {
    let registry = common::shipped_registry();
    let scripts = corpus();
    assert!(scripts.len() >= 40, "{} scripts", scripts.len());
    let mut tally = Tally::default();
    let mut not_compiled = Vec::new();
    for (k, (name, src)) in scripts.iter().enumerate() {
        let program = run_forms(src, &registry, FRAMES, 0xC0FFEE + k as u64, &mut tally)
            .unwrap_or_else(|| panic!("{name} does not compile"));
        if let Some(why) = program.not_compiled() {
            not_compiled.push(format!("{name}: {} ({why})", program.runtime_name()));
        }
    }
    tally.assert_clean("corpus");
    let share = tally.compiled as f64 / tally.scripts as f64;
    eprintln!(
        "compiled to WebAssembly: {} of {} ({:.0} %); not compiled:\n  {}",
        tally.compiled,
        tally.scripts,
        100.0 * share,
        not_compiled.join("\n  ")
    );
    assert!(share >= 0.9, "only {:.0} % compiled", 100.0 * share);
}

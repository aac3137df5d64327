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

/// The two sets, by file-name prefix: the first one, and a second written later in
/// other models' styles (see the README).
const SETS: [(&str, &[&str]); 2] = [
    ("first set", &["gpt4o_", "open7b_", "engineer_", "unusual_"]),
    (
        "second set",
        &["qwen_", "llama_", "deepseek_", "mistral_", "phi3_"],
    ),
];

#[test]
fn most_of_the_corpus_compiles_and_every_form_agrees() {
    let registry = common::shipped_registry();
    let scripts = corpus();
    assert!(scripts.len() >= 70, "{} scripts", scripts.len());
    let mut tally = Tally::default();
    let mut shares = Vec::new();
    for (set, prefixes) in SETS {
        let (mut n, mut compiled, mut not_compiled) = (0, 0, Vec::new());
        for (k, (name, src)) in scripts.iter().enumerate() {
            if !prefixes.iter().any(|p| name.starts_with(p)) {
                continue;
            }
            let program = run_forms(src, &registry, FRAMES, 0xC0FFEE + k as u64, &mut tally)
                .unwrap_or_else(|| panic!("{name} does not compile"));
            n += 1;
            match program.not_compiled() {
                None => compiled += 1,
                Some(why) => {
                    not_compiled.push(format!("{name}: {} ({why})", program.runtime_name()))
                }
            }
        }
        let share = compiled as f64 / n as f64;
        eprintln!(
            "{set}: compiled to WebAssembly: {compiled} of {n} ({:.0} %); not compiled:\n  {}",
            100.0 * share,
            not_compiled.join("\n  ")
        );
        shares.push((set, share));
    }
    // Every script belongs to a set.
    assert_eq!(
        tally.scripts,
        scripts.len(),
        "a script outside the sets' prefixes"
    );
    tally.assert_clean("corpus");
    for (set, share) in shares {
        assert!(share >= 0.9, "{set}: only {:.0} % compiled", 100.0 * share);
    }
}

//! The grammar of `common::grammar::rich_script` as a differential fuzzer with a fixed
//! seed: random scripts using every construct the lowered subset has (and some it has
//! not), every form of each on random frames, bit-identical results and the same
//! error classes (see `common::differential`).
//!
//! The same generator runs longer, with fresh seeds, in
//! `cargo run --release -p ogr-sandbox --example fuzz -- --seconds N`.

mod common;
use common::differential::{run_forms, Rng, Tally};
use common::grammar::{random_registry, rich_script};

const SCRIPTS: usize = 160;
const FRAMES: usize = 400;

#[test]
fn random_scripts_of_the_whole_grammar_agree_in_every_form() {
    let registry = random_registry();
    let mut rng = Rng(0x5E_ED0F_6A11_u64);
    let scripts: Vec<String> = (0..SCRIPTS).map(|_| rich_script(&mut rng)).collect();
    let tallies: Vec<(Tally, Vec<String>)> = std::thread::scope(|s| {
        let workers: Vec<_> = (0..2)
            .map(|w| {
                let (scripts, registry) = (&scripts, &registry);
                s.spawn(move || {
                    let mut tally = Tally::default();
                    let mut reasons = Vec::new();
                    for (k, src) in scripts.iter().enumerate().filter(|(k, _)| k % 2 == w) {
                        if let Some(p) = run_forms(src, registry, FRAMES, 77 + k as u64, &mut tally)
                        {
                            reasons.extend(p.not_compiled().map(str::to_string));
                        }
                    }
                    (tally, reasons)
                })
            })
            .collect();
        workers.into_iter().map(|w| w.join().unwrap()).collect()
    });
    let mut tally = Tally::default();
    for (t, reasons) in tallies {
        tally.add(t);
        for r in reasons {
            eprintln!("not compiled: {r}");
        }
    }
    tally.assert_clean("rich scripts");
    // The generator must reach the compiler, and both outcomes of an evaluation.
    assert!(tally.compiled * 10 >= tally.scripts * 6, "{tally:?}");
    assert!(
        tally.failures > 0 && tally.failures < tally.frames,
        "{tally:?}"
    );
}

//! Rhai compiled to WebAssembly gives the interpreter's answers.
//!
//! For every example reward (10 000 frames each) and for at least 240 random scripts of the
//! compiled subset (5 000 frames each, to keep the suite fast), the compiled program,
//! the lowered program and the interpreter are run on the same frames — in-range
//! values, range ends, signed zeros, huge, tiny, infinite and NaN values. Results
//! must be bit-identical (the transcendentals are host calls into the same Rust
//! functions, so there is no tolerance anywhere) and failures must have the same
//! class and component; against the lowered form, the same message and position too.

mod common;
use common::differential::{run_forms, Rng, Tally};
use common::grammar::{random_registry, random_script};
use common::shipped_registry;

// ---------------------------------------------------------------- the examples

#[test]
fn every_example_reward_is_compiled_and_agrees_on_10000_frames() {
    let registry = shipped_registry();
    let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/../examples/rewards");
    let mut paths: Vec<_> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "rhai"))
        .collect();
    paths.sort();
    assert!(paths.len() >= 2);
    let mut tally = Tally::default();
    for (k, path) in paths.iter().enumerate() {
        let src = std::fs::read_to_string(path).unwrap();
        run_forms(
            &src,
            &registry,
            10_000,
            0x2545_F491_4F6C_DD1D + k as u64,
            &mut tally,
        );
    }
    assert_eq!(tally.scripts, paths.len(), "{:?}", tally.first);
    tally.assert_clean("examples");
    assert_eq!(tally.compiled, tally.scripts, "every example is compiled");
}

// ---------------------------------------------------------- random scripts

/// Scripts and frames per script for the random part.
const RANDOM_SCRIPTS: usize = 240;
const RANDOM_FRAMES: usize = 5_000;
/// Scripts drawn beyond those, for the few Rhai refuses.
const RANDOM_SPARE: usize = 20;

#[test]
fn random_scripts_of_the_subset_are_compiled_and_agree() {
    let registry = random_registry();
    let mut rng = Rng(0x9E37_79B9_7F4A_7C15);
    let scripts: Vec<String> = (0..RANDOM_SCRIPTS + RANDOM_SPARE)
        .map(|_| random_script(&mut rng))
        .collect();
    // Two workers: the interpreter is the slow part.
    let tallies: Vec<Tally> = std::thread::scope(|s| {
        let workers: Vec<_> = (0..2)
            .map(|w| {
                let (scripts, registry) = (&scripts, &registry);
                s.spawn(move || {
                    let mut tally = Tally::default();
                    for (k, src) in scripts.iter().enumerate().filter(|(k, _)| k % 2 == w) {
                        run_forms(src, registry, RANDOM_FRAMES, 1000 + k as u64, &mut tally);
                    }
                    tally
                })
            })
            .collect();
        workers.into_iter().map(|w| w.join().unwrap()).collect()
    });
    let mut tally = Tally::default();
    for t in tallies {
        tally.add(t);
    }
    tally.assert_clean("random scripts");
    assert_eq!(
        tally.compiled, tally.scripts,
        "every script of the subset is compiled"
    );
    assert!(tally.scripts >= RANDOM_SCRIPTS, "{tally:?}");
    // The generator must exercise both outcomes, or the comparison proves little.
    assert!(tally.failures > tally.frames / 100, "{tally:?}");
    assert!(tally.failures < tally.frames / 2, "{tally:?}");
}

// ------------------------------------------------------------ behaviour

#[test]
fn after_an_error_the_compiled_program_evaluates_normally_again() {
    let registry = common::registry();
    let mut p = common::compile_rhai(
        "fn reward(obs) { #{ q: 10 / (obs.lane - 1), big: obs.lane * 4611686018427387904, s: obs.speed } }",
    )
    .unwrap();
    assert_eq!(
        p.runtime_name(),
        "rhai (compiled wasm)",
        "{:?}",
        p.not_compiled()
    );
    assert_eq!(p.not_compiled(), None);
    let lane = registry.index_of("lane").unwrap();
    let mut f = common::frame(&registry);
    for (l, ok) in [
        (1.0, false),
        (0.0, true),
        (2.0, false),
        (3.0, false),
        (0.0, true),
    ] {
        f.set(lane, l);
        let r = p.evaluate(&f);
        assert_eq!(r.is_ok(), ok, "lane {l}: {r:?}");
        if let Err(e) = r {
            assert_eq!(e.kind, ogr_sandbox::EvalErrorKind::Arithmetic, "{e}");
            assert!(e.component.is_some(), "{e}");
        } else {
            assert_eq!(p.values(), [-10.0, 0.0, 10.0]);
        }
    }
}

#[test]
fn scripts_outside_the_subset_say_why_they_are_not_compiled() {
    for (src, why) in [
        (
            "fn reward(obs) { let s = 0.0; while s < obs.speed { s += 1.0; } #{ a: s } }",
            "not in lowered form: a `while` loop whose condition is not known at compile time",
        ),
        (
            "fn reward(obs) { let label = \"fast\"; #{ a: label.len() * 1.0 } }",
            "not in lowered form: a string at 1:30",
        ),
    ] {
        let mut p = common::compile_rhai(src).unwrap();
        assert_ne!(p.runtime_name(), "rhai (compiled wasm)");
        let reason = p
            .not_compiled()
            .unwrap_or_else(|| panic!("{src} was compiled"));
        assert!(reason.contains(why), "{src}: {reason}");
        // It still runs, on the interpreter.
        p.evaluate(&common::frame(&common::registry())).unwrap();
    }
    // WebAssembly modules need no compiling.
    let wat = common::compile_wat(
        "(module (import \"reward\" \"a\" (func $a (param f64))) (func (export \"reward\") (call $a (f64.const 1))))",
    )
    .unwrap();
    assert_eq!((wat.runtime_name(), wat.not_compiled()), ("wasm", None));
}

#[test]
fn forcing_a_slower_form_steps_down_and_keeps_the_answers() {
    let registry = common::registry();
    let src = "fn reward(obs) { #{ a: exp(-obs.gap / 10.0), b: obs.lane * 2 } }";
    let mut p = common::compile_rhai(src).unwrap();
    let f = common::frame(&registry);
    let compiled = p.evaluate(&f).unwrap();
    assert_eq!(p.runtime_name(), "rhai (compiled wasm)");
    p.force_lowered();
    assert_eq!(p.runtime_name(), "rhai (lowered)");
    assert!(p.not_compiled().is_some());
    assert_eq!(p.evaluate(&f).unwrap().to_bits(), compiled.to_bits());
    p.force_interpreter();
    assert_eq!(p.runtime_name(), "rhai (straight line)");
    assert_eq!(p.evaluate(&f).unwrap().to_bits(), compiled.to_bits());
    assert_eq!(p.components(), ["a", "b"]);
}

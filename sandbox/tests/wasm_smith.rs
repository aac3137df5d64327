//! Robustness against arbitrary valid WebAssembly, the way wasmtime tests itself:
//! modules from `wasm-smith` (offered the reward ABI's imports and required to export
//! `reward`), each refused with a message or run within its limits — never a panic,
//! a hang or an evaluation past its wall clock. A fixed seed and count here; the
//! `fuzz` example runs the same for as long as asked, with fresh seeds.

mod common;
use common::differential::Rng;
use common::wasm_fuzz::{costly_module, module, run, run_within, shape, Outcome};
use ogr_sandbox::Limits;
use std::time::{Duration, Instant};

const MODULES: usize = 300;

#[test]
fn arbitrary_modules_are_refused_or_run_within_their_limits() {
    let registry = common::registry();
    let frame = common::frame(&registry);
    let mut rng = Rng(0xA5A5_5A5A_1234_5678);
    let (mut refused, mut ran, mut failed, mut violations) = (0, 0, 0, Vec::new());
    let mut generated = 0;
    while generated < MODULES {
        let data: Vec<u8> = (0..4096).map(|_| rng.next() as u8).collect();
        let Some(bytes) = module(&data) else { continue };
        generated += 1;
        match run(&bytes, &registry, &frame) {
            Ok(Outcome::Refused(why)) => {
                refused += 1;
                if std::env::var_os("SMITH_VERBOSE").is_some() {
                    eprintln!("refused: {why}");
                }
            }
            Ok(Outcome::Ran(outcomes)) => {
                ran += 1;
                failed += outcomes.iter().filter(|r| r.is_err()).count();
            }
            Err(v) => violations.push(v),
        }
    }
    eprintln!("wasm-smith: {generated} modules, {refused} refused, {ran} ran ({failed} failing evaluations), {} violations", violations.len());
    assert!(violations.is_empty(), "{violations:#?}");
    // Both paths must be exercised, or the test proves little.
    assert!(refused > 0 && ran > 0, "refused {refused}, ran {ran}");
}

/// Modules generated toward many functions, long bodies, deep nesting and many
/// locals, under compile bounds low enough for them to bite: each is refused by a
/// bound (the message names it) or compiles, and then is within every bound; each
/// check and compile ends in well under 2 s.
#[test]
fn costly_modules_are_refused_by_the_compile_bounds_or_compile_within_them() {
    let registry = common::registry();
    let frame = common::frame(&registry);
    let limits = Limits {
        wasm_max_functions: 40,
        wasm_max_locals: 60,
        wasm_max_nesting: 8,
        wasm_max_body_bytes: 4 * 1024,
        ..Limits::default()
    };
    let mut rng = Rng(0x005E_ED0F_C057);
    let (mut by_bound, mut within, mut generated) = (0, 0, 0);
    while generated < 60 {
        let data: Vec<u8> = (0..32 * 1024).map(|_| rng.next() as u8).collect();
        let Some(bytes) = costly_module(&data) else {
            continue;
        };
        generated += 1;
        let (funcs, locals, nesting, body) = shape(&bytes);
        let beyond = funcs > limits.wasm_max_functions
            || locals > limits.wasm_max_locals
            || nesting > limits.wasm_max_nesting
            || body > limits.wasm_max_body_bytes;
        let t = Instant::now();
        let outcome = run_within(&bytes, &registry, &frame, &limits);
        let elapsed = t.elapsed();
        assert!(
            elapsed < Duration::from_secs(2) + limits.wall_clock() * 30,
            "{elapsed:?}"
        );
        match outcome {
            Ok(Outcome::Refused(why)) if why.contains("`wasm_max_") => {
                assert!(beyond, "refused by a bound it is within: {why}");
                by_bound += 1;
            }
            // Refused for another reason (the bounds are checked first, so it is within).
            Ok(Outcome::Refused(_)) => assert!(!beyond),
            Ok(outcome) => {
                assert!(
                    !beyond,
                    "({funcs} functions, {locals} locals, nesting {nesting}, body {body}) passed the bounds: {outcome:?}"
                );
                within += 1;
            }
            Err(v) => panic!("{v}"),
        }
    }
    eprintln!("costly wasm-smith modules: {generated}, {by_bound} refused by a compile bound, {within} within them");
    assert!(
        by_bound > 0 && within > 0,
        "refused {by_bound}, within {within}"
    );
}

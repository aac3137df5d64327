//! Robustness against arbitrary valid WebAssembly, the way wasmtime tests itself:
//! modules from `wasm-smith` (offered the reward ABI's imports and required to export
//! `reward`), each refused with a message or run within its limits — never a panic,
//! a hang or an evaluation past its wall clock. A fixed seed and count here; the
//! `fuzz` example runs the same for as long as asked, with fresh seeds.

mod common;
use common::differential::Rng;
use common::wasm_fuzz::{module, run, Outcome};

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

//! The sandbox's third pass (issue 32): one answer in every form for the classes it
//! names — a non-finite total, component names, module state across evaluations,
//! memory growth past the cap, long honest sums.

mod common;
use ogr_sandbox::{EvalError, EvalErrorKind as K, RewardProgram};

/// Every form a Rhai script runs in, each evaluated on the test registry's frame:
/// (form name, result).
fn every_rhai_form(src: &str) -> Vec<(&'static str, Result<f64, EvalError>)> {
    let frame = common::frame(&common::registry());
    let forms: [(&str, fn(&mut RewardProgram)); 4] = [
        ("compiled", |_| {}),
        ("lowered", RewardProgram::force_lowered),
        ("straight line", RewardProgram::force_interpreter),
        ("call", RewardProgram::force_call_plan),
    ];
    forms
        .into_iter()
        .map(|(name, force)| {
            let mut p = common::compile_rhai(src).unwrap_or_else(|e| panic!("{src}: {e}"));
            force(&mut p);
            (name, p.evaluate(&frame))
        })
        .collect()
}

#[test]
fn a_non_finite_total_of_finite_components_is_an_error_in_every_runtime() {
    // obs.speed is 10 on the test frame: two components of 1.7e308 each.
    let rhai = "fn reward(obs) { #{ a: obs.speed * 1.7e307, b: obs.speed * 1.7e307 } }";
    let p = common::compile_rhai(rhai).unwrap();
    assert_eq!(p.runtime_name(), "rhai (compiled wasm)", "{:?}", p.not_compiled());
    for (form, result) in every_rhai_form(rhai) {
        let e = result.expect_err(form);
        assert_eq!(e.kind, K::NonFinite, "{form}: {e}");
        assert!(e.message.contains("the total is inf"), "{form}: {e}");
    }
    // Hand-written WebAssembly, unmetered (straight line) and metered (a loop).
    let frame = common::frame(&common::registry());
    for body in [
        "(call $a (f64.const 1.7e308)) (call $b (f64.const 1.7e308))",
        "(loop $l (call $a (f64.const 1.7e308))) (call $b (f64.const 1.7e308))",
    ] {
        let wat = format!(
            "(module (import \"reward\" \"a\" (func $a (param f64))) (import \"reward\" \"b\" (func $b (param f64))) (func (export \"reward\") {body}))"
        );
        let e = common::compile_wat(&wat)
            .unwrap()
            .evaluate(&frame)
            .unwrap_err();
        assert_eq!(e.kind, K::NonFinite, "{body}: {e}");
        assert!(e.message.contains("the total is inf"), "{e}");
    }
    // A large finite total is still a total.
    let fine = "fn reward(obs) { #{ a: 1.0e308, b: -1.0e308, c: 1.0e308 } }";
    for (form, result) in every_rhai_form(fine) {
        assert_eq!(result, Ok(1.0e308), "{form}");
    }
}

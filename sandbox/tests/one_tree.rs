//! Every form runs the script's own parsed tree: what runs is what Rhai parsed, in
//! the compiled, lowered, straight-line and call forms alike (issue 15, part 1).
//!
//! Each test builds a script of one class that used to make the forms disagree (they
//! were compiled again from slices of the text), checks that every form gives Rhai's
//! own answer (a plain `rhai::Engine` running the script, see
//! `common::rhai_reference`), and runs every form on random frames.

mod common;
use common::differential::{run_forms, Tally};
use common::{named_values, registry, rhai_reference};
use ogr_sandbox::{EvalErrorKind as K, RewardProgram};

/// Components by name, or the class of the failure.
type Outcome = Result<Vec<(String, f64)>, K>;

/// Every form of `src`, each evaluated on the default frame: (form, outcome).
fn every_form(src: &str) -> Vec<(&'static str, Outcome)> {
    let r = registry();
    let f = common::frame(&r);
    let forms: [fn(&mut RewardProgram); 4] = [
        |_| {},
        |p| p.force_lowered(),
        |p| p.force_interpreter(),
        |p| p.force_call_plan(),
    ];
    forms
        .iter()
        .map(|force| {
            let mut p = common::compile_rhai(src).expect("compiles");
            force(&mut p);
            let out = p.evaluate(&f).map(|_| named_values(&p)).map_err(|e| e.kind);
            (p.runtime_name(), out)
        })
        .collect()
}

/// Asserts that every form gives `expected` (and, for a success, Rhai's own answer),
/// and that the forms agree on random frames.
fn all_forms_agree(src: &str, expected: Result<Vec<(&str, f64)>, K>) {
    let r = registry();
    let expected = expected.map(|v| {
        v.into_iter()
            .map(|(k, x)| (k.to_string(), x))
            .collect::<Vec<_>>()
    });
    if let Ok(values) = &expected {
        assert_eq!(
            rhai_reference(src, &r, &common::frame(&r)).as_ref(),
            Ok(values),
            "Rhai itself"
        );
    }
    for (form, out) in every_form(src) {
        assert_eq!(out, expected, "{form}");
    }
    let mut tally = Tally::default();
    run_forms(src, &r, 300, 7, &mut tally);
    tally.assert_clean("random frames");
}

/// Asserts that `src` runs compiled to WebAssembly.
fn assert_compiled(src: &str) {
    let p = common::compile_rhai(src).unwrap();
    assert_eq!(
        p.runtime_name(),
        "rhai (compiled wasm)",
        "{:?}",
        p.not_compiled()
    );
}

#[test]
fn a_comment_ended_by_a_lone_carriage_return_runs_what_follows() {
    // Rhai ends a `//` comment at a lone `\r`: the `return` is code.
    let src = "fn reward(obs) {\n    // tuned by hand\r return #{ a: 1000.0 };\n    #{ a: obs.speed }\n}\n";
    all_forms_agree(src, Ok(vec![("a", 1000.0)]));
    assert_compiled(src);
}

#[test]
fn a_helper_with_a_lone_carriage_return_comment_agrees_too() {
    let src = "fn bonus(x) {\n    // clamp it\r let x = 7.0;\n    x * 2.0\n}\nfn reward(obs) { #{ a: bonus(obs.speed) } }\n";
    all_forms_agree(src, Ok(vec![("a", 14.0)]));
}

#[test]
fn a_script_longer_than_65535_lines_runs_what_follows() {
    // Rhai's line numbers saturate at 65,535: positions past it cannot locate text.
    let src = format!(
        "fn reward(obs) {{\n{}    let k = 3.0;\n    #{{ a: helper(obs.speed) * k }}\n}}\n{}fn helper(x) {{ x + 1.0 }}\n",
        "\n".repeat(70_000),
        "// filler\n".repeat(2_000)
    );
    all_forms_agree(&src, Ok(vec![("a", 33.0)]));
}

#[test]
fn a_script_that_redefines_a_built_in_calls_its_own() {
    // A call finds the script's `abs`; the method form `x.abs()` looks for a script
    // function without parameters, so it finds the native one.
    let src = "fn abs(x) { 42.0 }\nfn reward(obs) { #{ a: abs(-1.0), b: (-1.0).abs(), c: abs(obs.speed - 100.0) } }";
    all_forms_agree(src, Ok(vec![("a", 42.0), ("b", 1.0), ("c", 42.0)]));
    assert_compiled(src);
}

#[test]
fn this_in_a_helper_called_as_a_method_is_the_receiver() {
    let src = "fn half() { this / 2.0 }\nfn scaled(k) { this * k }\nfn reward(obs) { #{ a: obs.speed.half(), b: obs.gap.scaled(0.1) } }";
    all_forms_agree(src, Ok(vec![("a", 5.0), ("b", 5.0)]));
    assert_compiled(src);
}

#[test]
fn closures_without_braces_run_and_their_refusal_is_stable() {
    let src = "fn reward(obs) { let sq = |x| x * x; #{ a: sq.call(obs.speed) } }";
    all_forms_agree(src, Ok(vec![("a", 100.0)]));
    // The refusal names the construct and its position, the same on every compile
    // (closures are functions with generated names; none appears in it).
    let reasons: Vec<String> = (0..3)
        .map(|_| {
            common::compile_rhai(src)
                .unwrap()
                .not_lowered()
                .unwrap()
                .to_string()
        })
        .collect();
    assert!(reasons.iter().all(|r| r == &reasons[0]), "{reasons:?}");
    assert!(!reasons[0].contains("anon"), "{}", reasons[0]);
    assert!(reasons[0].ends_with("at 1:27"), "{}", reasons[0]);
}

/// `h1` calls `h2` ... calls `h{n}`: `reward` plus `n` nested calls.
fn nested_helpers(n: usize) -> String {
    let mut src = String::new();
    for k in 1..n {
        src.push_str(&format!("fn h{k}(x) {{ h{}(x) + 1.0 }}\n", k + 1));
    }
    src.push_str(&format!("fn h{n}(x) {{ x }}\n"));
    src.push_str("fn reward(obs) { #{ a: h1(obs.speed) } }\n");
    src
}

#[test]
fn every_form_has_the_same_call_depth_limit() {
    // Limits::default() allows 16 call levels; `reward` itself is the first.
    all_forms_agree(&nested_helpers(15), Ok(vec![("a", 24.0)]));
    all_forms_agree(&nested_helpers(16), Err(K::StackDepth));
}

#[test]
fn recursion_agrees_in_every_form() {
    // Bounded by a constant: unrolled. Bounded by the observation: unrolled to the
    // depth limit, where every form fails alike.
    let src = "fn pow(x, n) { if n == 0 { 1.0 } else { x * pow(x, n - 1) } }\n\
               fn count(n) { if n <= 0 { 0 } else { 1 + count(n - 1) } }\n\
               fn reward(obs) { #{ a: pow(0.5, 3), b: count(obs.lane) } }";
    all_forms_agree(src, Ok(vec![("a", 0.125), ("b", 1.0)]));
    all_forms_agree(
        "fn f(n) { f(n + 1) } fn reward(obs) { #{ a: f(0) } }",
        Err(K::StackDepth),
    );
}

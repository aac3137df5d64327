//! The sandbox's third pass (issue 32): one answer in every form for the classes it
//! names — a non-finite total, component names, module state across evaluations,
//! memory growth past the cap, long honest sums.

mod common;
use ogr_sandbox::{EvalError, EvalErrorKind as K, RewardProgram};

/// A step down to a slower form.
type Force = fn(&mut RewardProgram);

/// Every form a Rhai script runs in, each evaluated on the test registry's frame:
/// (form name, result).
fn every_rhai_form(src: &str) -> Vec<(&'static str, Result<f64, EvalError>)> {
    let frame = common::frame(&common::registry());
    let forms: [(&str, Force); 4] = [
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
    assert_eq!(
        p.runtime_name(),
        "rhai (compiled wasm)",
        "{:?}",
        p.not_compiled()
    );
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

/// The compile error of a Rhai script or WebAssembly text.
fn refusal(
    compiled: Result<RewardProgram, ogr_sandbox::PrepareError>,
) -> ogr_sandbox::CompileError {
    match compiled {
        Err(ogr_sandbox::PrepareError::Compile(e)) => e,
        Err(e) => panic!("expected a compile error, got {e}"),
        Ok(p) => panic!(
            "expected a refusal, got a program with {:?}",
            p.components()
        ),
    }
}

#[test]
fn component_names_are_ascii_identifiers_other_than_total_in_every_runtime() {
    let cyrillic_a = "\u{430}";
    for bad in [
        cyrillic_a,
        "sp\u{430}ce",
        "a,b",
        "a\"b",
        "line\nbreak",
        "1st",
        "",
        "total",
    ] {
        let key = format!("{bad:?}");
        let why = if bad == "total" {
            "may not be named `total`"
        } else {
            "not an ASCII identifier"
        };
        // A map literal (straight line, lowered, compiled).
        let e = refusal(common::compile_rhai(&format!(
            "fn reward(obs) {{ #{{ a: 1.0, {key}: obs.speed }} }}"
        )));
        assert!(e.message.contains(why), "{bad:?}: {e}");
        assert!(e.pos.is_known(), "{bad:?}: {e}");
        // A map built at run time (the call plan): refused on the first evaluation.
        let src = format!(
            "fn reward(obs) {{ let m = #{{ a: 1.0 }}; let k = if obs.speed > 0.0 {{ {key} }} else {{ \"z\" }}; m[k] = obs.speed; m }}"
        );
        let mut p = common::compile_rhai(&src).unwrap();
        let e = p.evaluate(&common::frame(&common::registry())).unwrap_err();
        assert_eq!(e.kind, K::BadReturn, "{bad:?}: {e}");
        assert!(e.message.contains(why), "{bad:?}: {e}");
        // A WebAssembly component sink.
        let escaped: String = bad.bytes().map(|b| format!("\\{b:02x}")).collect();
        let e = refusal(common::compile_wat(&format!(
            "(module (import \"reward\" \"{escaped}\" (func (param f64))) (func (export \"reward\")))"
        )));
        assert!(e.message.contains(why), "{bad:?}: {e}");
    }
    // Printed names stay printable; honest names pass everywhere.
    let e = refusal(common::compile_rhai(
        "fn reward(obs) { #{ \"x\\u001b[2J\": 1.0 } }",
    ));
    assert!(!e.message.chars().any(char::is_control), "{e}");
    let mut p = common::compile_rhai("fn reward(obs) { #{ _a1: 1.0, Total_2: 2.0 } }").unwrap();
    assert_eq!(p.evaluate(&common::frame(&common::registry())), Ok(3.0));
}

#[test]
fn a_thrown_text_is_kept_in_every_form() {
    let src = r#"fn reward(obs) { if obs.speed > 5.0 { throw "speed sensor out of range"; } #{ a: 1.0 } }"#;
    let p = common::compile_rhai(src).unwrap();
    assert_eq!(
        p.runtime_name(),
        "rhai (compiled wasm)",
        "{:?}",
        p.not_compiled()
    );
    for (form, result) in every_rhai_form(src) {
        let e = result.expect_err(form);
        assert_eq!(e.kind, K::Runtime, "{form}: {e}");
        assert!(
            e.message
                .contains("Runtime error: speed sensor out of range"),
            "{form}: {e}"
        );
    }
}

#[test]
fn check_warns_of_a_bool_compared_with_a_number() {
    let registry = common::registry();
    let src = "fn reward(obs) {\n  let bonus = if obs.collision == 1 { 5.0 } else { 0.0 };\n  let b = if 0.0 != obs.collision { 1.0 } else { 0.0 };\n  let fine = if obs.collision == true && obs.lane == 1 && obs.speed > 1 { 1.0 } else { 0.0 };\n  #{ bonus: bonus + b + fine }\n}";
    let source = ogr_sandbox::ScriptSource::rhai("w.rhai", src);
    let checked = ogr_sandbox::check(&source, &registry, &ogr_sandbox::Limits::default()).unwrap();
    let w: Vec<String> = checked.warnings.iter().map(|w| w.to_string()).collect();
    assert_eq!(w.len(), 2, "{w:#?}");
    assert!(
        w[0].contains("w.rhai:2:") && w[0].contains("`obs.collision` is bool"),
        "{w:?}"
    );
    assert!(
        w[0].contains("`1` is int") && w[0].contains("makes it false"),
        "{w:?}"
    );
    assert!(
        w[1].contains("w.rhai:3:") && w[1].contains("makes it true"),
        "{w:?}"
    );
    // In a helper too.
    let src = "fn hit(obs) { obs.collision >= 1 }\nfn reward(obs) { #{ a: if hit(obs) { 1.0 } else { 0.0 } } }";
    let source = ogr_sandbox::ScriptSource::rhai("h.rhai", src);
    let checked = ogr_sandbox::check(&source, &registry, &ogr_sandbox::Limits::default()).unwrap();
    assert_eq!(checked.warnings.len(), 1, "{:?}", checked.warnings);
}

#[test]
fn a_module_keeps_no_state_in_mutable_globals_across_evaluations() {
    // A counter in a mutable global (set by the start function, then counted up by
    // each call): every evaluation sees the value instantiation left, metered or not.
    let frame = common::frame(&common::registry());
    for body in [
        "(global.set $n (f64.add (global.get $n) (f64.const 1)))",
        "(loop $l (global.set $n (f64.add (global.get $n) (f64.const 1))))",
    ] {
        let wat = format!(
            r#"(module (import "reward" "a" (func $a (param f64)))
                 (global $n (mut f64) (f64.const 0)) (global $k f64 (f64.const 0.5))
                 (func $init (global.set $n (f64.const 10))) (start $init)
                 (func (export "reward") {body} (call $a (f64.add (global.get $n) (global.get $k)))))"#
        );
        let mut p = common::compile_wat(&wat).unwrap();
        for _ in 0..3 {
            assert_eq!(p.evaluate(&frame), Ok(11.5), "{body}");
        }
    }
    // The names the sandbox exports them under are reserved.
    let e = refusal(common::compile_wat(
        r#"(module (global $g (mut i32) (i32.const 0)) (export "__ogr_global_0" (global $g)) (func (export "reward")))"#,
    ));
    assert!(e.message.contains("is reserved"), "{e}");
}

#[test]
fn unparsable_text_keeps_the_text_parser_message_and_position() {
    let e = refusal(common::compile_wat(
        "(module\n  (func (export \"reward\")\n    (f64.kaboom)))",
    ));
    assert!(e.message.contains("not valid WebAssembly text"), "{e}");
    assert!(!e.message.contains("magic header"), "{e}");
    assert!(
        e.message.contains("unknown operator") || e.message.contains("unexpected"),
        "{e}"
    );
    assert_eq!(e.pos.line, 3, "{e}");
    // A binary that is not a module is still the binary reader's business.
    let e = refusal(RewardProgram::compile(
        &ogr_sandbox::ScriptSource::wasm("x.wasm", b"\0asm\x02\0\0\0".to_vec()),
        &common::registry(),
        &ogr_sandbox::Limits::default(),
    ));
    assert!(e.message.contains("not a valid WebAssembly module"), "{e}");
}

#[test]
fn a_long_honest_sum_passes_and_a_nesting_bomb_stays_bounded() {
    let terms: Vec<String> = (0..200).map(|k| format!("obs.speed * {k}.0")).collect();
    let sum = terms.join(" + ");
    let expected: f64 = (0..200).map(|k| 10.0 * k as f64).sum();
    // Inside a helper, inside `reward`, and at the top of a map literal.
    for src in [
        format!("fn part(obs) {{ {sum} }}\nfn reward(obs) {{ #{{ a: part(obs) }} }}"),
        format!("fn reward(obs) {{ let s = {sum}; #{{ a: s }} }}"),
        format!("fn reward(obs) {{ #{{ a: {sum} }} }}"),
    ] {
        for (form, result) in every_rhai_form(&src) {
            assert_eq!(result, Ok(expected), "{form}");
        }
    }
    // Nesting far past any honest script is refused at parse time, not run; nesting
    // up to the limit neither overflows the (2 MiB) test thread's stack.
    for depth in [120, 250] {
        let deep = format!(
            "fn reward(obs) {{ #{{ a: {}obs.speed{} }} }}",
            "(".repeat(depth),
            ")".repeat(depth)
        );
        let _ = common::compile_rhai(&deep)
            .map(|mut p| p.evaluate(&common::frame(&common::registry())));
    }
    for depth in [1_000, 20_000] {
        let deep = format!(
            "fn reward(obs) {{ #{{ a: {}1.0{} }} }}",
            "(".repeat(depth),
            ")".repeat(depth)
        );
        let e = refusal(common::compile_rhai(&deep));
        assert!(
            e.message.contains("too deeply nested") || e.message.contains("complexity"),
            "{e}"
        );
    }
}

#[test]
fn a_stepped_range_near_the_end_of_i64_stops_where_rhai_stops_in_every_form() {
    // Rhai's StepRange stops when `item + step` overflows: the last item before the
    // overflow is not visited (step_by would visit it).
    let cases = [
        ("9223372036854775802", "9223372036854775807", "3", 1.0),
        ("9223372036854775800", "9223372036854775807", "2", 3.0),
        ("9223372036854775806", "9223372036854775807", "5", 0.0),
        (
            "(-9223372036854775807 - 1)",
            "9223372036854775807",
            "9223372036854775807",
            2.0,
        ),
        (
            "(-9223372036854775800)",
            "(-9223372036854775807 - 1)",
            "(-3)",
            2.0,
        ),
        ("10", "0", "(-3)", 4.0),
        ("0", "10", "(-3)", 0.0),
    ];
    for (from, to, step, visits) in cases {
        let src = format!(
            "fn reward(obs) {{ let k = {step}; let n = 0.0; for i in range({from}, {to}, k) {{ n += 1.0; }} #{{ a: n }} }}"
        );
        let p = common::compile_rhai(&src).unwrap();
        assert_eq!(
            p.runtime_name(),
            "rhai (compiled wasm)",
            "{src}: {:?}",
            p.not_compiled()
        );
        for (form, result) in every_rhai_form(&src) {
            assert_eq!(result, Ok(visits), "{form}: {src}");
        }
    }
}

#[test]
fn a_constant_stepped_range_folded_by_the_optimiser_compiles() {
    // All-constant arguments: Rhai's optimiser folds `range(...)` into one constant.
    for (src, visits) in [
        ("fn reward(obs) { let n = 0.0; for i in range(0, 10, 3) { n += i.to_float(); } #{ a: n } }", 18.0),
        ("fn reward(obs) { let n = 0.0; for i in range(9223372036854775800, 9223372036854775807, 2) { n += 1.0; } #{ a: n } }", 3.0),
    ] {
        let p = common::compile_rhai(src).unwrap();
        assert_eq!(p.runtime_name(), "rhai (compiled wasm)", "{src}: {:?}", p.not_compiled());
        for (form, result) in every_rhai_form(src) {
            assert_eq!(result, Ok(visits), "{form}: {src}");
        }
    }
    // A stepped range kept as a value is not lowered, and the reason names no Rust type.
    let p = common::compile_rhai(
        "fn reward(obs) { let r = range(0, 10, 3); let n = 0.0; for i in r { n += 1.0; } #{ a: n } }",
    )
    .unwrap();
    if let Some(why) = p.not_compiled() {
        assert!(!why.contains("::"), "{why}");
    }
}

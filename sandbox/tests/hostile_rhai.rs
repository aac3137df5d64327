//! Hostile Rhai scripts: each is contained with the right error class, never a panic.

mod common;
use ogr_sandbox::{EvalErrorKind as K, PrepareError};

/// Compiles `src` and evaluates it once on the default frame.
fn eval(src: &str) -> Result<f64, ogr_sandbox::EvalError> {
    let mut p =
        common::compile_rhai(src).unwrap_or_else(|e| panic!("expected {src:?} to compile: {e}"));
    p.evaluate(&common::frame(&common::registry()))
}

fn eval_kind(src: &str) -> K {
    eval(src).expect_err("expected an evaluation error").kind
}

fn compile_error(src: &str) -> String {
    match common::compile_rhai(src) {
        Err(PrepareError::Compile(e)) => e.to_string(),
        Err(e) => panic!("expected a compile error, got {e}"),
        Ok(_) => panic!("expected {src:?} to be rejected"),
    }
}

#[test]
fn infinite_loop_hits_the_operation_budget() {
    assert_eq!(
        eval_kind("fn reward(obs) { loop { } #{ a: 1.0 } }"),
        K::Budget
    );
    assert_eq!(
        eval_kind("fn reward(obs) { let x = 0; while true { x += 1; } #{ a: x } }"),
        K::Budget
    );
}

#[test]
fn deep_recursion_hits_the_call_depth() {
    assert_eq!(
        eval_kind("fn f(n) { f(n + 1) } fn reward(obs) { #{ a: f(0) } }"),
        K::StackDepth
    );
}

#[test]
fn mutual_recursion_hits_the_call_depth() {
    assert_eq!(
        eval_kind("fn a(n) { b(n) } fn b(n) { a(n) } fn reward(obs) { #{ x: a(1) } }"),
        K::StackDepth
    );
}

#[test]
fn exponential_string_growth_hits_the_size_limit() {
    assert_eq!(
        eval_kind(r#"fn reward(obs) { let s = "ab"; loop { s += s; } #{ a: 1.0 } }"#),
        K::Memory
    );
}

#[test]
fn huge_array_hits_the_size_limit() {
    assert_eq!(
        eval_kind("fn reward(obs) { let a = []; for i in 0..1000000 { a.push(i); } #{ a: 1.0 } }"),
        K::Memory
    );
}

#[test]
fn map_bomb_hits_the_size_limit() {
    // Each round doubles the nested size; the limit counts nested entries.
    let src = "fn reward(obs) { let m = #{ a: 1 }; loop { m = #{ a: m, b: m }; } #{ a: 1.0 } }";
    assert_eq!(eval_kind(src), K::Memory);
}

#[test]
fn import_is_not_even_syntax() {
    let e = compile_error(r#"import "os" as os; fn reward(obs) { #{ a: 1.0 } }"#);
    assert!(e.starts_with("test.rhai:1:"), "{e}");
}

#[test]
fn eval_is_disabled() {
    let e = compile_error(r#"fn reward(obs) { eval("40 + 2"); #{ a: 1.0 } }"#);
    assert!(e.contains("eval"), "{e}");
}

#[test]
fn sleep_and_time_are_not_available() {
    assert_eq!(
        eval_kind("fn reward(obs) { sleep(100); #{ a: 1.0 } }"),
        K::UndefinedFunction
    );
    assert_eq!(
        eval_kind("fn reward(obs) { let t = timestamp(); #{ a: 1.0 } }"),
        K::UndefinedFunction
    );
}

#[test]
fn undefined_function_is_reported_with_its_line() {
    let e = eval("fn reward(obs) {\n  #{ a: launch_missiles(1.0) }\n}").unwrap_err();
    assert_eq!(e.kind, K::UndefinedFunction);
    assert_eq!(e.component.as_deref(), Some("a"));
    assert_eq!(e.pos.line, 2);
}

#[test]
fn non_map_return_is_a_bad_return() {
    assert_eq!(eval_kind("fn reward(obs) { 42.0 }"), K::BadReturn);
    assert_eq!(
        eval_kind("fn reward(obs) { if obs.speed > 0.0 { return 1; } #{ a: 1.0 } }"),
        K::BadReturn
    );
}

#[test]
fn non_number_component_is_a_bad_return_naming_it() {
    let e = eval(r#"fn reward(obs) { #{ ok: 1.0, label: "fast" } }"#).unwrap_err();
    assert_eq!(
        (e.kind, e.component.as_deref()),
        (K::BadReturn, Some("label"))
    );
}

#[test]
fn nan_and_infinity_are_non_finite_naming_the_component() {
    let e = eval("fn reward(obs) { #{ fine: 1.0, broken: sqrt(-1.0) } }").unwrap_err();
    assert_eq!(
        (e.kind, e.component.as_deref()),
        (K::NonFinite, Some("broken"))
    );
    let e = eval("fn reward(obs) {\n let x = 1.0 / 0.0;\n #{ inf: x } }").unwrap_err();
    assert_eq!(
        (e.kind, e.component.as_deref(), e.pos.line),
        (K::NonFinite, Some("inf"), 3)
    );
}

#[test]
fn integer_division_by_zero_is_arithmetic() {
    assert_eq!(
        eval_kind("fn reward(obs) { #{ a: 1 / (obs.lane - 1) } }"),
        K::Arithmetic
    );
}

#[test]
fn integer_overflow_is_arithmetic() {
    assert_eq!(
        eval_kind("fn reward(obs) { #{ a: 9223372036854775807 + obs.lane } }"),
        K::Arithmetic
    );
}

#[test]
fn type_errors_are_type_or_undefined_function() {
    // Rhai resolves operators by argument types: `"a" - 1` has no function.
    assert_eq!(
        eval_kind(r#"fn reward(obs) { #{ a: "a" - 1 } }"#),
        K::UndefinedFunction
    );
    // A property of a number is a type error.
    assert_eq!(
        eval_kind("fn reward(obs) { let x = 1.0; #{ a: x.foo } }"),
        K::Type
    );
}

#[test]
fn a_one_megabyte_source_is_refused_before_parsing() {
    let src = format!(
        "fn reward(obs) {{ #{{ a: 1.0 }} }}\n// {}",
        "x".repeat(1 << 20)
    );
    let e = compile_error(&src);
    assert!(e.contains("the limit is 262144 bytes"), "{e}");
}

#[test]
fn odd_unicode_is_handled() {
    // Identifiers must be ASCII; strings and comments may hold anything.
    let e = compile_error("fn reward(obs) { let ⅹ = 1.0; #{ a: ⅹ } }");
    assert!(e.starts_with("test.rhai:1:"), "{e}");
    let total = eval("// ∑ 😀 \u{202e}RTL\u{202c} \u{0}\nfn reward(obs) { let s = \"🚗💥\"; #{ a: s.len() * 1.0 } }").unwrap();
    assert_eq!(total, 2.0);
}

#[test]
fn a_variable_read_only_in_a_rare_branch_is_still_checked() {
    let src = "fn reward(obs) { if obs.speed > 1000.0 { #{ a: obs.lateral_accel } } else { #{ a: 0.0 } } }";
    match common::compile_rhai(src) {
        Err(PrepareError::Missing { missing, .. }) => {
            assert_eq!(missing.len(), 1);
            assert_eq!(missing[0].name, "lateral_accel");
        }
        other => panic!("expected a missing variable, got {:?}", other.err()),
    }
}

#[test]
fn dynamic_obs_indexing_and_aliasing_are_refused() {
    assert!(compile_error(r#"fn reward(obs) { #{ a: obs["speed"] } }"#).contains("obs[...]"));
    assert!(
        compile_error("fn reward(obs) { let o = obs; #{ a: o.speed } }")
            .contains("may only be read as")
    );
    assert!(
        compile_error("fn h(o) { o.speed } fn reward(obs) { #{ a: h(obs) } }")
            .contains("name that parameter `obs`")
    );
    assert!(compile_error("fn reward(obs) { #{ a: obs.speed() } }").contains("only `obs.<name>`"));
}

#[test]
fn a_script_without_reward_is_refused() {
    assert!(compile_error("fn rewards(obs) { #{ a: 1.0 } }").contains("no `fn reward(obs)`"));
    assert!(compile_error("fn reward(o) { #{ a: 1.0 } }").contains("`fn reward(obs)`"));
}

#[test]
fn too_many_functions_and_deep_expressions_are_refused_at_compile_time() {
    let many: String = (0..100).map(|i| format!("fn f{i}() {{ {i} }}\n")).collect();
    compile_error(&format!("{many}fn reward(obs) {{ #{{ a: 1.0 }} }}"));
    let deep = format!(
        "fn reward(obs) {{ #{{ a: {}1.0{} }} }}",
        "(".repeat(200),
        ")".repeat(200)
    );
    compile_error(&deep);
}

#[test]
fn print_is_captured_and_bounded() {
    let mut p = common::compile_rhai(
        "fn reward(obs) { for i in 0..1000 { print(`line ${i}`); } #{ a: 1.0 } }",
    )
    .unwrap();
    // The compiled form drops the log (nothing on the training path reads it) but
    // runs the script; the log is the interpreter's.
    assert_eq!(p.not_compiled(), None);
    p.evaluate(&common::frame(&common::registry())).unwrap();
    assert!(p.log().is_empty());
    p.force_interpreter();
    p.evaluate(&common::frame(&common::registry())).unwrap();
    let log = p.log();
    assert_eq!(log.len(), 64);
    assert_eq!(log[0], "line 0");
}

#[test]
fn throw_is_a_runtime_error() {
    assert_eq!(eval_kind(r#"fn reward(obs) { throw "nope"; }"#), K::Runtime);
}

#[test]
fn a_slow_native_loop_hits_the_wall_clock() {
    let limits = ogr_sandbox::Limits {
        max_operations: 0,
        wall_clock_ms: 20,
        ..Default::default()
    };
    let mut p = ogr_sandbox::RewardProgram::compile(
        &ogr_sandbox::ScriptSource::rhai("slow.rhai", "fn reward(obs) { loop { } #{ a: 1.0 } }"),
        &common::registry(),
        &limits,
    )
    .unwrap();
    let t = std::time::Instant::now();
    let e = p.evaluate(&common::frame(&common::registry())).unwrap_err();
    assert_eq!(e.kind, K::Timeout);
    assert!(t.elapsed() < std::time::Duration::from_secs(2));
}

#[test]
fn after_an_error_the_program_evaluates_normally_again() {
    let mut p =
        common::compile_rhai("fn reward(obs) { if obs.collision { loop {} } #{ a: obs.speed } }")
            .unwrap();
    let r = common::registry();
    let mut f = common::frame(&r);
    f.set(r.index_of("collision").unwrap(), 1.0);
    assert_eq!(p.evaluate(&f).unwrap_err().kind, K::Budget);
    f.set(r.index_of("collision").unwrap(), 0.0);
    assert_eq!(p.evaluate(&f).unwrap(), 10.0);
}

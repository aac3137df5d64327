//! Hostile WebAssembly modules: contained with the same error classes as Rhai.

mod common;
use ogr_sandbox::{EvalErrorKind as K, PrepareError};

fn eval(wat: &str) -> Result<f64, ogr_sandbox::EvalError> {
    let mut p =
        common::compile_wat(wat).unwrap_or_else(|e| panic!("expected the module to compile: {e}"));
    p.evaluate(&common::frame(&common::registry()))
}

fn compile_error(wat: &str) -> String {
    match common::compile_wat(wat) {
        Err(PrepareError::Compile(e)) => e.message,
        Err(e) => panic!("expected a compile error, got {e}"),
        Ok(_) => panic!("expected the module to be rejected"),
    }
}

const SINK: &str = r#"(import "reward" "a" (func $a (param f64)))"#;

#[test]
fn a_well_formed_module_emits_named_components() {
    let wat = format!(
        r#"(module (import "obs" "speed" (func $speed (result f64))) (import "obs" "collision" (func $c (result f64)))
           {SINK} (import "reward" "b" (func $b (param f64)))
           (func (export "reward") (call $a (call $speed)) (call $b (f64.const 0.5)) (call $b (call $c))))"#
    );
    let mut p = common::compile_wat(&wat).unwrap();
    assert_eq!(p.components(), ["a", "b"]);
    assert_eq!(
        p.evaluate(&common::frame(&common::registry())).unwrap(),
        10.5
    );
    assert_eq!(p.values(), [10.0, 0.5]);
}

#[test]
fn infinite_loop_runs_out_of_fuel() {
    let e = eval(&format!(
        r#"(module {SINK} (func (export "reward") (loop $l (br $l))))"#
    ))
    .unwrap_err();
    assert_eq!(e.kind, K::Budget);
}

#[test]
fn loop_free_call_fan_out_past_the_budget_still_runs_out_of_fuel() {
    // No loop and no recursion, but 10^7 calls: the static bound exceeds the budget, so
    // this module keeps fuel metering (only modules bounded within it run without).
    let mut wat = format!("(module {SINK} (func $f0 (nop))\n");
    for k in 1..=7 {
        wat.push_str(&format!(
            "(func $f{k} {})\n",
            format!("(call $f{}) ", k - 1).repeat(10)
        ));
    }
    wat.push_str("(func (export \"reward\") (call $f7)))");
    assert_eq!(eval(&wat).unwrap_err().kind, K::Budget);
}

#[test]
fn memory_grow_past_the_cap_returns_minus_one_and_a_grow_bomb_stays_within_it() {
    // 1 page, then 16 at a time: 15 grows fit the 16 MiB cap (241 pages), the 16th
    // would reach 257 pages and returns -1, as WebAssembly says, without a trap.
    let wat = format!(
        r#"(module {SINK} (import "reward" "b" (func $b (param f64))) (memory 1)
           (func (export "reward") (local $r i32)
             (block $done (loop $l
               (local.set $r (memory.grow (i32.const 16)))
               (br_if $done (i32.eq (local.get $r) (i32.const -1)))
               (call $a (f64.const 1)) (br $l)))
             (call $b (f64.convert_i32_s (local.get $r)))))"#
    );
    let mut p = common::compile_wat(&wat).unwrap();
    let frame = common::frame(&common::registry());
    assert_eq!(p.evaluate(&frame), Ok(14.0));
    assert_eq!(p.values(), [15.0, -1.0]);
    // Growing without end cannot pass the cap either: the fuel runs out first.
    let bomb = format!(
        r#"(module {SINK} (memory 1)
           (func (export "reward") (loop $l (drop (memory.grow (i32.const 16))) (br $l))))"#
    );
    assert_eq!(eval(&bomb).unwrap_err().kind, K::Budget);
}

#[test]
fn stack_overflow_is_stack_depth() {
    let wat = format!(r#"(module {SINK} (func $f (call $f)) (func (export "reward") (call $f)))"#);
    assert_eq!(eval(&wat).unwrap_err().kind, K::StackDepth);
}

#[test]
fn missing_export_is_refused() {
    assert!(
        compile_error(&format!(r#"(module {SINK} (func (export "rewards")))"#))
            .starts_with("missing export")
    );
}

#[test]
fn a_wrong_import_signature_is_refused() {
    let e = compile_error(
        r#"(module (import "obs" "speed" (func (param i32) (result f64))) (func (export "reward")))"#,
    );
    assert!(e.contains("wrong signature"), "{e}");
    let e = compile_error(
        r#"(module (import "reward" "a" (func (param i32))) (func (export "reward")))"#,
    );
    assert!(e.contains("wrong signature"), "{e}");
}

#[test]
fn an_import_outside_obs_is_refused() {
    let e = compile_error(
        r#"(module (import "wasi_snapshot_preview1" "fd_write" (func (param i32 i32 i32 i32) (result i32))) (func (export "reward")))"#,
    );
    assert!(e.contains("outside `obs` and `reward`"), "{e}");
    let e = compile_error(r#"(module (import "obs" "mem" (memory 1)) (func (export "reward")))"#);
    assert!(e.contains("not a function"), "{e}");
}

#[test]
fn an_import_the_registry_lacks_is_a_missing_variable() {
    let wat = format!(
        r#"(module (import "obs" "lateral_accel" (func (result f64))) {SINK} (func (export "reward")))"#
    );
    match common::compile_wat(&wat) {
        Err(PrepareError::Missing { missing, .. }) => assert_eq!(missing[0].name, "lateral_accel"),
        other => panic!("expected a missing variable, got {:?}", other.err()),
    }
}

#[test]
fn non_finite_components_are_reported_by_name() {
    let wat = format!(
        r#"(module {SINK} (func (export "reward") (call $a (f64.div (f64.const 0) (f64.const 0)))))"#
    );
    let e = eval(&wat).unwrap_err();
    assert_eq!((e.kind, e.component.as_deref()), (K::NonFinite, Some("a")));
}

#[test]
fn integer_division_by_zero_and_unreachable_trap() {
    let wat = format!(
        r#"(module {SINK} (func (export "reward") (drop (i32.div_s (i32.const 1) (i32.const 0)))))"#
    );
    assert_eq!(eval(&wat).unwrap_err().kind, K::Arithmetic);
    let wat = format!(r#"(module {SINK} (func (export "reward") unreachable))"#);
    assert_eq!(eval(&wat).unwrap_err().kind, K::Runtime);
}

#[test]
fn garbage_bytes_and_bad_text_are_compile_errors() {
    let e = match common::compile_wat("\0asm\u{1}\0\0\0garbage") {
        Err(PrepareError::Compile(e)) => e.message,
        _ => panic!("expected a compile error"),
    };
    assert!(e.starts_with("not a valid WebAssembly module"), "{e}");
    compile_error("(module (func (export \"reward\") (i32.add)))");
}

#[test]
fn a_trapped_instance_is_rebuilt_and_works_again() {
    let wat = format!(
        r#"(module (import "obs" "collision" (func $c (result f64))) {SINK}
           (func (export "reward") (if (f64.gt (call $c) (f64.const 0)) (then unreachable)) (call $a (f64.const 1))))"#
    );
    let mut p = common::compile_wat(&wat).unwrap();
    let r = common::registry();
    let mut f = common::frame(&r);
    f.set(r.index_of("collision").unwrap(), 1.0);
    assert!(p.evaluate(&f).is_err());
    f.set(r.index_of("collision").unwrap(), 0.0);
    assert_eq!(p.evaluate(&f).unwrap(), 1.0);
}

//! Hand-written modules are rewritten to import nothing (their getters and sinks
//! inlined as loads and stores of a slot memory): the rewrite must keep every index
//! space and every observable result. The test frame has speed 10, limit 25, gap 50,
//! lane 1, collision 0.

mod common;
use ogr_sandbox::{EvalErrorKind as K, PrepareError, RewardProgram};

fn compile(wat: &str) -> RewardProgram {
    common::compile_wat(wat).unwrap_or_else(|e| panic!("expected the module to compile: {e}"))
}

/// Evaluates twice (the second shows the component slots start from zero again) and
/// returns the total and the components.
fn eval(wat: &str) -> (f64, Vec<f64>) {
    let mut p = compile(wat);
    let frame = common::frame(&common::registry());
    let first = p.evaluate(&frame).expect("the module evaluates");
    let values = p.values().to_vec();
    assert_eq!(p.evaluate(&frame).expect("and again"), first);
    assert_eq!(p.values(), values.as_slice());
    (first, values)
}

#[test]
fn helpers_that_call_each_other_and_the_getters_keep_their_indices() {
    // Helpers with parameters and several local groups, called from the entry and from
    // each other; a sink called from a helper (its scratch local goes after them all).
    let wat = r#"(module
      (import "obs" "speed" (func $speed (result f64)))
      (import "obs" "gap" (func $gap (result f64)))
      (import "reward" "a" (func $a (param f64)))
      (import "reward" "b" (func $b (param f64)))
      (func $twice (param f64) (result f64) (f64.add (local.get 0) (local.get 0)))
      (func $speed2 (result f64) (call $twice (call $speed)))
      (func $emit (param $x f64) (param $n i32) (local $i i64) (local $y f64) (local $z f32) (local f32 i32)
        (local.set $y (f64.mul (local.get $x) (f64.const 3)))
        (local.set $z (f32.const 2))
        (call $b (local.get $y))
        (call $a (f64.add (local.get $x) (f64.promote_f32 (local.get $z)))))
      (func (export "reward")
        (call $emit (call $speed2) (i32.const 7))
        (call $a (call $gap))
        (call $b (f64.const 1))))"#;
    // speed2 = 20; emit: b += 60, a += 22; then a += 50, b += 1.
    assert_eq!(eval(wat), (133.0, vec![72.0, 61.0]));
}

#[test]
fn a_module_with_its_own_memory_and_data_keeps_them_apart_from_the_slots() {
    // Memory 0 is the module's: writing where the slots would be (bytes 0..16) must not
    // touch the observations or components, and the data segment lands in memory 0.
    let wat = r#"(module
      (import "obs" "speed" (func $speed (result f64)))
      (import "reward" "a" (func $a (param f64)))
      (memory (export "memory") 1)
      (data (i32.const 16) "\00\00\00\00\00\00\f0\3f")
      (func (export "reward")
        (f64.store (i32.const 0) (f64.const 1000))
        (f64.store (i32.const 8) (f64.const 2000))
        (call $a (f64.add (f64.load (i32.const 0)) (f64.load (i32.const 16))))
        (call $a (call $speed))
        (f64.store (i32.const 0) (call $speed))))"#;
    // a = 1000 + 1 + 10.
    assert_eq!(eval(wat), (1011.0, vec![1011.0]));
}

#[test]
fn tables_and_ref_func_reach_the_replaced_imports() {
    // Import-replaced function indices in an active segment, set into the table by
    // `ref.func` at run time, and called through `call_indirect`.
    let wat = r#"(module
      (type $get (func (result f64)))
      (type $put (func (param f64)))
      (import "obs" "speed" (func $speed (type $get)))
      (import "obs" "gap" (func $gap (type $get)))
      (import "reward" "a" (func $a (type $put)))
      (import "reward" "b" (func $b (type $put)))
      (table 4 funcref)
      (elem (i32.const 0) func $speed)
      (elem (i32.const 2) func $a)
      (elem declare func $gap $b)
      (export "speed_too" (func $speed))
      (func (export "reward")
        (table.set (i32.const 1) (ref.func $gap))
        (table.set (i32.const 3) (ref.func $b))
        (call_indirect (type $put)
          (f64.add (call_indirect (type $get) (i32.const 0)) (call_indirect (type $get) (i32.const 1)))
          (i32.const 2))
        (call_indirect (type $put) (f64.const 0.5) (i32.const 3))
        (call $b (f64.const 0.25))))"#;
    // a = 10 + 50; b = 0.5 + 0.25.
    assert_eq!(eval(wat), (60.75, vec![60.0, 0.75]));
}

#[test]
fn an_indirect_call_of_a_replaced_import_with_the_wrong_type_is_a_type_error() {
    let wat = r#"(module
      (type $get (func (result f64)))
      (import "reward" "a" (func $a (param f64)))
      (table 1 funcref)
      (elem (i32.const 0) func $a)
      (func (export "reward") (drop (call_indirect (type $get) (i32.const 0)))))"#;
    let mut p = compile(wat);
    let e = p.evaluate(&common::frame(&common::registry())).unwrap_err();
    assert_eq!(e.kind, K::Type);
}

#[test]
fn tail_calls_of_replaced_imports_work() {
    let wat = r#"(module
      (import "obs" "gap" (func $gap (result f64)))
      (import "reward" "a" (func $a (param f64)))
      (func $emit (param f64) (return_call $a (local.get 0)))
      (func $read (result f64) (return_call $gap))
      (func (export "reward") (call $emit (call $read)) (call $emit (f64.const 2))))"#;
    assert_eq!(eval(wat), (52.0, vec![52.0]));
}

#[test]
fn what_the_start_function_emits_is_not_counted() {
    // The start function runs at instantiation; each evaluation starts from zero.
    let wat = r#"(module
      (import "obs" "speed" (func $speed (result f64)))
      (import "reward" "a" (func $a (param f64)))
      (import "reward" "b" (func $b (param f64)))
      (func $init (call $a (f64.const 100)) (call $b (call $speed)))
      (start $init)
      (func (export "reward") (call $a (f64.const 1))))"#;
    assert_eq!(eval(wat), (1.0, vec![1.0, 0.0]));
}

#[test]
fn sinks_after_a_return_and_never_called_components_are_zero() {
    let wat = r#"(module
      (import "reward" "a" (func $a (param f64)))
      (import "reward" "b" (func $b (param f64)))
      (func (export "reward") (call $a (f64.const 1)) (return) (call $a (f64.const 5)) (call $b (f64.const 5))))"#;
    assert_eq!(eval(wat), (1.0, vec![1.0, 0.0]));
}

#[test]
fn a_module_exporting_the_slot_memory_name_is_refused() {
    for export in [
        r#"(memory (export "__ogr_slots") 1)"#,
        r#"(func (export "__ogr_slots"))"#,
    ] {
        let wat = format!(
            r#"(module (import "reward" "a" (func (param f64))) {export} (func (export "reward")))"#
        );
        match common::compile_wat(&wat) {
            Err(PrepareError::Compile(e)) => {
                assert!(
                    e.message.contains("`__ogr_slots` is reserved"),
                    "{}",
                    e.message
                )
            }
            Err(e) => panic!("expected a compile error, got {e}"),
            Ok(_) => panic!("expected the module to be refused"),
        }
    }
}

#[test]
fn a_module_that_imports_nothing_still_runs() {
    let wat = r#"(module (func (export "reward") (drop (f64.const 1))))"#;
    assert_eq!(eval(wat), (0.0, vec![]));
}

#[test]
fn a_non_finite_component_is_named_and_later_components_keep_their_values() {
    let wat = r#"(module
      (import "obs" "speed" (func $speed (result f64)))
      (import "obs" "collision" (func $collision (result f64)))
      (import "reward" "a" (func $a (param f64)))
      (import "reward" "b" (func $b (param f64)))
      (import "reward" "c" (func $c (param f64)))
      (func (export "reward")
        (call $a (call $speed))
        (call $b (if (result f64) (f64.ne (call $collision) (f64.const 0))
          (then (f64.div (f64.const 0) (f64.const 0))) (else (f64.const 2))))
        (call $c (f64.mul (call $speed) (f64.const 3)))))"#;
    let mut p = compile(wat);
    let r = common::registry();
    let mut f = common::frame(&r);
    assert_eq!(p.evaluate(&f).unwrap(), 42.0);
    assert_eq!(p.values(), [10.0, 2.0, 30.0]);
    f.set(r.index_of("speed").unwrap(), 20.0);
    f.set(r.index_of("collision").unwrap(), 1.0);
    let e = p.evaluate(&f).unwrap_err();
    assert_eq!((e.kind, e.component.as_deref()), (K::NonFinite, Some("b")));
    assert_eq!(e.message, "component `b` is NaN");
    // Components before the non-finite one are updated, the others kept.
    assert_eq!(p.values(), [20.0, 2.0, 30.0]);
    f.set(r.index_of("collision").unwrap(), 0.0);
    assert_eq!(p.evaluate(&f).unwrap(), 82.0);
    assert_eq!(p.values(), [20.0, 2.0, 60.0]);
}

#[test]
fn finite_components_whose_sum_overflows_are_a_non_finite_total() {
    let wat = r#"(module
      (import "reward" "a" (func $a (param f64)))
      (import "reward" "b" (func $b (param f64)))
      (func (export "reward") (call $a (f64.const 1e308)) (call $b (f64.const 1e308))))"#;
    let mut p = compile(wat);
    let e = p.evaluate(&common::frame(&common::registry())).unwrap_err();
    assert_eq!(e.kind, ogr_sandbox::EvalErrorKind::NonFinite, "{e}");
    // A failed evaluation leaves the components of the last successful one.
    assert_eq!(p.values(), [0.0, 0.0]);
}

//! A script judged on recorded frames (`check_on`): the mean cost per evaluation is
//! counted deterministically and held to the budget in Rhai (whatever form runs it)
//! and WebAssembly alike, and the knob moves the budget. The engine's tests judge on
//! the simulator's reference episodes (`engine/src/tests/reward_trial.rs`).

mod common;

use ogr_sandbox::{check, check_on, FrameSite, Limits, ScriptSource, Trial, TrialFrame};

/// Frames of the test registry, varied so that no two evaluations see the same values.
fn trial(n: usize) -> Trial {
    let registry = common::registry();
    let speed = registry.index_of("speed").unwrap();
    let gap = registry.index_of("gap").unwrap();
    Trial {
        frames: (0..n)
            .map(|k| {
                let mut frame = common::frame(&registry);
                frame.set(speed, 1.0 + k as f64);
                frame.set(gap, 60.0);
                TrialFrame {
                    site: FrameSite {
                        task: "test".into(),
                        episode: "ramp".into(),
                        step: k + 1,
                    },
                    frame,
                }
            })
            .collect(),
    }
}

/// A Rhai reward of about `n` loop rounds; `compiled` unrolls a constant range (the
/// compiled subset), otherwise a `while` loop whose bound is read at run time runs in
/// the interpreter.
fn rhai_loop(n: u64, compiled: bool) -> String {
    if compiled {
        format!("fn reward(obs) {{\n  let s = 0.0;\n  for i in 0..{n} {{ s += obs.speed; }}\n  #{{ s: s * 1e-6 }}\n}}")
    } else {
        format!("fn reward(obs) {{\n  let s = 0.0;\n  let i = 0;\n  while i < {n} + obs.lane * 0 {{ s += obs.speed; i += 1; }}\n  #{{ s: s * 1e-6 }}\n}}")
    }
}

/// A module looping `n` times per evaluation (metered: it has a loop).
fn wasm_loop(n: u64) -> String {
    format!(
        r#"(module
  (import "obs" "speed" (func $speed (result f64)))
  (import "reward" "s" (func $s (param f64)))
  (func (export "reward") (local $i i64) (local $acc f64)
    (loop $l
      (local.set $acc (f64.add (local.get $acc) (call $speed)))
      (local.set $i (i64.add (local.get $i) (i64.const 1)))
      (br_if $l (i64.lt_s (local.get $i) (i64.const {n}))))
    (call $s (f64.mul (local.get $acc) (f64.const 1e-6)))))"#
    )
}

fn judged(source: &ScriptSource, limits: &Limits) -> Result<ogr_sandbox::ScriptCheck, String> {
    check_on(source, &common::registry(), limits, &trial(200)).map_err(|e| e.to_string())
}

#[test]
fn a_reward_within_every_per_evaluation_limit_is_refused_over_the_mean_cost_budget() {
    let limits = Limits::default();
    let costly: [(ScriptSource, &str, u64); 3] = [
        // ~1,000 rounds: a few thousand operations a step, far within max_operations.
        (
            ScriptSource::rhai("while.rhai", rhai_loop(1_000, false)),
            "Rhai operations",
            limits.max_mean_operations,
        ),
        (
            ScriptSource::rhai("for.rhai", rhai_loop(1_000, true)),
            "Rhai operations",
            limits.max_mean_operations,
        ),
        // ~20,000 rounds: well within the fuel of one evaluation.
        (
            ScriptSource::wasm("loop.wat", wasm_loop(20_000).into_bytes()),
            "units of WebAssembly fuel",
            limits.wasm_max_mean_fuel,
        ),
    ];
    for (source, unit, budget) in costly {
        // One evaluation is within its limits (no recorded frames: the defaults alone
        // are evaluated once, which the budget allows once too).
        let once = check(
            &source,
            &common::registry(),
            &Limits {
                max_mean_operations: u64::MAX,
                wasm_max_mean_fuel: u64::MAX,
                ..Limits::default()
            },
        )
        .unwrap_or_else(|e| panic!("{}: {e}", source.origin));
        let per_eval = once.cost.unwrap().mean;
        assert!(per_eval > budget as f64, "{}: {per_eval}", source.origin);
        let e = judged(&source, &limits).unwrap_err();
        assert!(
            e.contains(&format!("{unit} per evaluation on average"))
                && e.contains(&format!("the budget is {budget}"))
                && e.contains(&format!("default {budget}"))
                && e.contains("[limits]"),
            "{}: {e}",
            source.origin
        );
        // The measured mean is in the message, and it is reproducible.
        assert_eq!(e, judged(&source, &limits).unwrap_err());
        // The knob moves the budget: twice the cost per evaluation admits it.
        let raised = Limits {
            max_mean_operations: 2 * per_eval as u64,
            wasm_max_mean_fuel: 2 * per_eval as u64,
            ..Limits::default()
        };
        let cost = judged(&source, &raised).unwrap().cost.unwrap();
        assert!(
            (cost.mean - per_eval).abs() <= 0.01 * per_eval && cost.frames == 200,
            "{}: {cost}",
            source.origin
        );
    }
}

#[test]
fn the_cost_of_rhai_is_the_interpreters_count_in_every_form() {
    let limits = Limits::default();
    let interpreted = judged(&ScriptSource::rhai("w.rhai", rhai_loop(50, false)), &limits)
        .unwrap()
        .cost
        .unwrap();
    let source = ScriptSource::rhai("f.rhai", rhai_loop(50, true));
    let compiled = judged(&source, &limits).unwrap().cost.unwrap();
    let (_, program) =
        ogr_sandbox::check_and_compile(&source, &common::registry(), &limits).unwrap();
    assert_eq!(program.unwrap().runtime_name(), "rhai (compiled wasm)");
    let w = ScriptSource::rhai("w.rhai", rhai_loop(50, false));
    let (_, program) = ogr_sandbox::check_and_compile(&w, &common::registry(), &limits).unwrap();
    assert_ne!(program.unwrap().runtime_name(), "rhai (compiled wasm)");
    // Both are counted; the `while` loop spends a comparison and an increment more
    // per round than the range.
    assert!(
        compiled.mean > 50.0 && interpreted.mean > compiled.mean,
        "{compiled} / {interpreted}"
    );
    // A module bounded within the budget (no loop) counts its static bound.
    let bounded = r#"(module
  (import "obs" "speed" (func $speed (result f64)))
  (import "reward" "s" (func $s (param f64)))
  (func (export "reward") (call $s (f64.mul (call $speed) (f64.const 0.5)))))"#;
    let cost = judged(&ScriptSource::wasm("b.wat", bounded), &limits)
        .unwrap()
        .cost
        .unwrap();
    assert!(
        cost.mean > 0.0 && cost.mean < 20.0 && cost.max as f64 == cost.mean,
        "{cost}"
    );
}

#[test]
fn a_failure_on_a_recorded_frame_names_it_and_one_on_the_defaults_alone_warns() {
    // Fails where speed > 150: from the 151st frame of the trial, never on the defaults.
    let late = ScriptSource::rhai(
        "late.rhai",
        "fn reward(obs) {\n  if obs.speed > 150.0 { throw \"too fast\"; }\n  #{ s: 1.0 }\n}",
    );
    let e = judged(&late, &Limits::default()).unwrap_err();
    assert!(
        e.contains("on the recorded frame at task `test`, episode `ramp`, step 151")
            && e.contains("too fast")
            && e.contains("late.rhai:2:"),
        "{e}"
    );
    // Fails only where the gap is 50 (its default), never on a recorded frame.
    let zero = ScriptSource::rhai(
        "zero.rhai",
        "fn reward(obs) { #{ s: 1.0 / (obs.gap - 50.0) } }",
    );
    let c = judged(&zero, &Limits::default()).unwrap();
    assert_eq!(c.warnings.len(), 1, "{:?}", c.warnings);
    let w = c.warnings[0].to_string();
    assert!(
        w.contains("on the registry's defaults the script fails")
            && w.contains("component `s` is inf")
            && w.contains("read at their defaults: `gap` = 50, range 0 to 200)")
            && w.contains("all 200 recorded frames"),
        "{w}"
    );
}

/// A module doing one bulk operation of `len` bytes (or table entries) per evaluation,
/// and nothing else that costs.
fn wasm_bulk(op: &str, len: u32) -> String {
    let (decl, call) = match op {
        "memory.fill" => (
            String::new(),
            format!("(memory.fill (i32.const 0) (i32.const 7) (i32.const {len}))"),
        ),
        "memory.copy" => (
            String::new(),
            format!("(memory.copy (i32.const 0) (i32.const 8) (i32.const {len}))"),
        ),
        "memory.init" => (
            format!("(data $d \"{}\")", "x".repeat(len as usize)),
            format!("(memory.init $d (i32.const 0) (i32.const 0) (i32.const {len}))"),
        ),
        "table.fill" => (
            "(table 9000 9000 funcref)".into(),
            format!("(table.fill 0 (i32.const 0) (ref.null func) (i32.const {len}))"),
        ),
        other => panic!("no case for {other}"),
    };
    format!(
        r#"(module
  (import "reward" "s" (func $s (param f64)))
  (memory 4 4) {decl}
  (func (export "reward") {call} (call $s (f64.const 1))))"#
    )
}

#[test]
fn bulk_operations_cost_their_length_in_the_mean_cost() {
    // One instruction that works on a length is not one unit of work: wasmtime charges
    // fuel per byte (per entry for tables), so a reward built on one big `memory.fill`
    // is held to the budget like a loop of the same length.
    let limits = Limits {
        wasm_max_mean_fuel: 5_000,
        ..Limits::default()
    };
    for op in ["memory.fill", "memory.copy", "memory.init", "table.fill"] {
        let small = ScriptSource::wasm("bulk.wat", wasm_bulk(op, 100).as_bytes());
        judged(&small, &limits).unwrap_or_else(|e| panic!("{op} of 100: {e}"));
        let big = ScriptSource::wasm("bulk.wat", wasm_bulk(op, 8_000).as_bytes());
        let e = judged(&big, &limits).expect_err(op);
        assert!(
            e.contains("per evaluation on average") && e.contains("the budget is 5000"),
            "{op} of 8000: {e}"
        );
    }
}

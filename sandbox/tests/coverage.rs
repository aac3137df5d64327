//! The constructs models write that the lowered subset covers (issue 32, item 7):
//! each class compiles to WebAssembly and gives the interpreter's answer on random
//! and extreme frames of the shipped registry; where the answer would depend on
//! something known only at run time (a loop's trip count, a value's type), the
//! script stays in the interpreter and the reason says so.

mod common;
use common::differential::{run_forms, Tally};

const FRAMES: usize = 600;

/// Runs every form of `src`; asserts it compiled and that the forms agree.
fn compiles_and_agrees(what: &str, src: &str) {
    let registry = common::shipped_registry();
    let mut tally = Tally::default();
    let p = run_forms(src, &registry, FRAMES, 0xC0DE, &mut tally)
        .unwrap_or_else(|| panic!("{what}: Rhai refused it"));
    tally.assert_clean(what);
    assert_eq!(p.not_compiled(), None, "{what} is not compiled:\n{src}");
}

/// Asserts `src` runs (in the interpreter) and is not lowered, for a reason naming `why`.
fn stays_interpreted(src: &str, why: &str) {
    let registry = common::shipped_registry();
    let mut tally = Tally::default();
    let p = run_forms(src, &registry, 50, 7, &mut tally).expect("Rhai runs it");
    tally.assert_clean(why);
    let reason = p.not_compiled().unwrap_or("(compiled)");
    assert!(reason.contains(why), "expected `{why}` in: {reason}");
}

#[test]
fn push_onto_a_local_array_then_a_loop_over_it() {
    compiles_and_agrees(
        "push",
        "fn reward(obs) {
            let terms = [];
            terms.push(obs.ego_speed * 0.1);
            terms.push(-abs(obs.lane_offset));
            if obs.collision { terms.push(-10); } else { terms.push(0.0 * 1); }
            let s = 0.0;
            for t in terms { s += t; }
            #{ shaped: s, n: terms.len() }
        }",
    );
    // An empty array iterated, and pushes in a helper.
    compiles_and_agrees(
        "push (empty, in a helper)",
        "fn parts(obs) { let a = []; for i in 0..3 { a.push(obs.ego_speed * i); } a }
         fn reward(obs) {
            let none = [];
            let s = 0.0;
            for t in none { s += t; }
            for t in parts(obs) { s += t; }
            #{ s: s }
        }",
    );
}

#[test]
fn print_and_debug_are_evaluated_for_their_faults_and_dropped() {
    compiles_and_agrees(
        "print",
        "fn reward(obs) {
            debug(obs.ego_speed);
            print(\"speed \" + obs.ego_speed + \" lane \" + obs.lane_index);
            print(`gap ${obs.front_gap} ok ${obs.collision}`);
            print(obs.lane_index * 4611686018427387904);
            #{ speed: obs.ego_speed * 0.1 }
        }",
    );
}

#[test]
fn while_and_loop_with_a_constant_trip_count_are_unrolled() {
    compiles_and_agrees(
        "while",
        "fn reward(obs) {
            let i = 0;
            let s = 0.0;
            while i < 3 { s += obs.ego_speed * 0.01; i += 1; }
            let k = 0;
            loop { k += 2; if k >= 6 { break; } s -= 0.1; }
            #{ speed: s }
        }",
    );
    stays_interpreted(
        "fn reward(obs) { let s = 0.0; while s < obs.ego_speed { s += 1.0; } #{ s: s } }",
        "a `while` loop whose condition is not known at compile time",
    );
    stays_interpreted(
        "fn reward(obs) { let i = 0; while i < 5000 { i += 1; } #{ s: i } }",
        "not known to end within 1024 iterations",
    );
}

#[test]
fn continue_and_break_in_unrolled_loops() {
    compiles_and_agrees(
        "continue",
        "fn reward(obs) {
            let s = 0.0;
            for i in 0..4 { if i == 2 { continue; } s += obs.ego_speed * 0.01; }
            for w in [0.5, -1.0, 2.0] {
                if obs.lane_offset * w > 0.5 { continue; }
                if obs.min_ttc < w { break; }
                s += w;
            }
            let n = 0;
            while n < 5 { n += 1; if obs.lane_index == n { continue; } s += 0.25; }
            #{ speed: s }
        }",
    );
}

#[test]
fn an_early_return_inside_a_loop_or_a_switch_case() {
    compiles_and_agrees(
        "return in a loop",
        "fn pick(obs) {
            for i in 0..3 { if obs.lane_index == i { return i * 1.0; } }
            0.0
        }
        fn band(obs) {
            switch obs.lane_index { 0 => { return 1.0; }, 1 => { return 0.5; }, _ => {} }
            -1.0
        }
        fn reward(obs) {
            for w in [1.0, 2.0] { if obs.collision && w > 1.5 { return #{ crash: -w }; } }
            #{ lane: pick(obs) * 0.1 + band(obs) }
        }",
    );
}

#[test]
fn switch_on_a_bool() {
    compiles_and_agrees(
        "switch on a bool",
        "fn reward(obs) {
            let c = switch obs.collision { true => -10.0, false => 0.0 };
            let g = switch obs.success { true => 5.0, _ => 0.0 };
            #{ crash: c, goal: g, speed: obs.ego_speed * 0.1 }
        }",
    );
}

#[test]
fn the_in_operator_on_a_constant_array() {
    compiles_and_agrees(
        "in",
        "fn reward(obs) {
            let good = [0, 1];
            let r = if obs.lane_index in good { 0.5 } else { 0.0 };
            let f = if obs.lane_index in [1.0, 2.5] { 1.0 } else { 0.0 };
            let e = if obs.lane_index in [] { 1.0 } else { 0.0 };
            let b = if obs.collision in [true] { -1.0 } else { 0.0 };
            #{ lane: r + f + e + b }
        }",
    );
}

#[test]
fn an_int_and_a_float_on_two_paths() {
    compiles_and_agrees(
        "int / float",
        "fn bonus(obs) { if obs.success { return 10; } 0.0 }
         fn reward(obs) {
            let p = max(0, obs.progress_step);
            let b = if obs.success { 10 } else { 0.0 };
            let c = 0.0;
            if obs.collision { c = -100; }
            #{ progress: p, bonus: b * 1.0 + bonus(obs), crash: c, m: min(c, 0.5) }
        }",
    );
    // Beside ints, each path computes with its own type (int division, checked int
    // arithmetic near i64's edges, `abs`, comparisons).
    compiles_and_agrees(
        "int / float with ints",
        "fn reward(obs) {
            let r = 0;
            if obs.ego_speed > 10.0 { r = r + 1; }
            if obs.ego_speed > 25.0 { r = r + 0.5; }
            if obs.collision == true { r = r - 10; }
            let b = if obs.success { 9223372036854775807 } else { 0.5 };
            let c = if obs.lane_index > 1 { b + obs.lane_index } else { 0 };
            #{ r: r, third: r / 3, big: c, a: abs(r) * 1.0, more: if r > 0 { 1.0 } else { 0.0 } }
        }",
    );
    // Two such values together: the type depends on both paths; refused.
    stays_interpreted(
        "fn reward(obs) {
            let b = if obs.success { 10 } else { 0.5 };
            let d = if obs.collision { 1 } else { 0.25 };
            #{ b: b - d }
        }",
        "an int on some paths and a float on others",
    );
}

#[test]
fn plus_on_two_maps_merges_them() {
    compiles_and_agrees(
        "map +",
        "fn reward(obs) {
            let a = #{ speed: obs.ego_speed * 0.1, lane: 0.0 };
            let b = #{ lane: -abs(obs.lane_offset) };
            let c = a + b;
            c += #{ crash: if obs.collision { -5.0 } else { 0.0 } };
            c
        }",
    );
}

#[test]
fn a_constant_function_pointer_called() {
    compiles_and_agrees(
        "Fn",
        "fn shape(x) { x * 0.5 }
         fn reward(obs) {
            let f = Fn(\"shape\");
            let g = Fn(\"abs\");
            #{ speed: f.call(obs.ego_speed), lane: -call(g, obs.lane_offset) }
        }",
    );
}

#[test]
fn a_chains_arguments_are_evaluated_before_its_base_as_in_rhai() {
    // Both the base (a helper that throws) and the argument (`to_int` of ∞) fault
    // on some frames: Rhai evaluates the argument first (found by the fuzzer).
    compiles_and_agrees(
        "chain order",
        "fn h(obs) { if obs.collision { throw \"rejected\"; } obs.lane_index }
         fn reward(obs) {
            let a = [1.0, 2.0];
            #{
                m: h(obs).max((obs.ego_speed / obs.ego_accel).to_int()),
                i: a[obs.lane_index % 2].min((1.0 / obs.ego_accel).to_int()),
                k: (obs.lane_offset).clamp(-(obs.ego_jerk * 1e17).to_int().to_float(), 3.0)
            }
        }",
    );
}

//! Every bound holds (issue 15, part 2): WebAssembly bulk operations and start
//! functions run within fuel and the wall clock, built-ins given hostile sizes fail
//! before they allocate, trap messages give the reason, `check` means the script
//! runs, and names that could drive a terminal are escaped.

mod common;
use ogr_sandbox::{check, EvalErrorKind as K, Limits, PrepareError, RewardProgram, ScriptSource};
use std::time::{Duration, Instant};

/// Functions `$f0` (one fill of the whole 16 MiB memory) to `$f{levels}`, each calling
/// the one below ten times: 10^levels fills, and no loop anywhere.
fn fill_fan_out(levels: usize) -> String {
    let mut wat = String::from(
        "(memory 256 256)\n(func $f0 (memory.fill (i32.const 0) (i32.const 7) (i32.const 16777216)))\n",
    );
    for k in 1..=levels {
        wat.push_str(&format!(
            "(func $f{k} {})\n",
            format!("(call $f{}) ", k - 1).repeat(10)
        ));
    }
    wat
}

#[test]
fn a_loop_free_fan_out_of_memory_fills_stays_within_the_wall_clock() {
    // 1000 fills of 16 MiB: seconds of work for 4 111 instructions of "bound".
    let wat = format!(
        "(module (import \"reward\" \"a\" (func $a (param f64))) {} (func (export \"reward\") (call $f3) (call $a (f64.const 1))))",
        fill_fan_out(3)
    );
    let mut p = common::compile_wat(&wat).unwrap();
    let t = Instant::now();
    let e = p.evaluate(&common::frame(&common::registry())).unwrap_err();
    // Stopped by fuel (wasmtime charges bulk operations by length) or by the wall
    // clock, whichever comes first; never left to run.
    assert!(matches!(e.kind, K::Budget | K::Timeout), "{e}");
    assert!(t.elapsed() < Duration::from_secs(2), "{:?}", t.elapsed());
    // The next evaluation is fresh and fails the same way, as quickly.
    let t = Instant::now();
    assert_eq!(
        p.evaluate(&common::frame(&common::registry()))
            .unwrap_err()
            .kind,
        e.kind
    );
    assert!(t.elapsed() < Duration::from_secs(2));
}

#[test]
fn metered_modules_stop_at_the_wall_clock_when_fuel_would_last() {
    let limits = Limits {
        wasm_fuel: 1 << 50,
        wall_clock_ms: 20,
        ..Limits::default()
    };
    let wat = "(module (import \"reward\" \"a\" (func $a (param f64))) (func (export \"reward\") (loop $l (br $l))))";
    let source = ScriptSource::wasm("spin.wat", wat.as_bytes());
    let mut p = RewardProgram::compile(&source, &common::registry(), &limits).unwrap();
    for _ in 0..2 {
        let t = Instant::now();
        let e = p.evaluate(&common::frame(&common::registry())).unwrap_err();
        assert_eq!(e.kind, K::Timeout, "{e}");
        assert!(e.message.contains("interrupt"), "{}", e.message);
        assert!(t.elapsed() < Duration::from_secs(1), "{:?}", t.elapsed());
    }
}

#[test]
fn a_start_function_that_fills_memory_cannot_hang_check_or_compile() {
    let wat = format!(
        "(module (import \"reward\" \"a\" (func $a (param f64))) {} (start $f3) (func (export \"reward\") (call $a (f64.const 1))))",
        fill_fan_out(3)
    );
    let source = ScriptSource::wasm("start.wat", wat.as_bytes());
    let t = Instant::now();
    let e = check(&source, &common::registry(), &Limits::default()).unwrap_err();
    assert!(t.elapsed() < Duration::from_secs(2), "{:?}", t.elapsed());
    assert!(e.message.contains("instantiate"), "{e}");
    let t = Instant::now();
    match RewardProgram::compile(&source, &common::registry(), &Limits::default()) {
        Err(PrepareError::Compile(e)) => {
            assert!(
                e.message.contains("fuel") || e.message.contains("interrupt"),
                "{e}"
            )
        }
        other => panic!(
            "expected the start function to be stopped: {:?}",
            other.err()
        ),
    }
    assert!(t.elapsed() < Duration::from_secs(2), "{:?}", t.elapsed());
}

#[test]
fn trap_messages_give_the_reason() {
    let mut p = common::compile_wat(
        "(module (import \"reward\" \"a\" (func $a (param f64))) (func (export \"reward\") unreachable))",
    )
    .unwrap();
    let e = p.evaluate(&common::frame(&common::registry())).unwrap_err();
    assert_eq!(e.kind, K::Runtime);
    assert!(e.message.contains("unreachable"), "{}", e.message);
    assert!(!e.message.contains("backtrace"), "{}", e.message);
}

/// Built-ins given sizes near the limits of `i64`: each evaluation ends with an error
/// (or an answer), never a panic or an allocation failure.
#[test]
fn built_ins_given_hostile_sizes_fail_before_allocating() {
    let huge = "4611686018427387904";
    let max = "9223372036854775807";
    let cases = [
        (
            format!("let a = [1]; a.pad({huge}, 0); a.len()"),
            Some(K::Memory),
        ),
        (
            "let a = [[1, 2, 3]]; a.pad(400, [1, 2, 3]); a.len()".to_string(),
            Some(K::Memory),
        ),
        (
            format!("let a = [#{{ x: 1 }}]; a.pad({huge}, #{{ y: 2 }}); a.len()"),
            Some(K::Memory),
        ),
        (
            format!("let s = \"x\"; s.pad({huge}, 'y'); s.len()"),
            Some(K::Memory),
        ),
        (
            "let s = \"x\"; s.pad(1000000, \"abc\"); s.len()".to_string(),
            Some(K::Memory),
        ),
        (
            format!("let a = [1, 2, 3]; a.extract(0, {huge}).len()"),
            None,
        ),
        (
            format!("let a = [1, 2]; a.splice(0, {max}, [3]); a.len()"),
            None,
        ),
        (format!("let a = [1]; a.insert({huge}, 2); a.len()"), None),
        (
            format!("let a = [1, 2]; a.chop({max}); a.truncate(-1); a.len()"),
            None,
        ),
        (format!("let a = [1, 2, 3]; a.split(-{max}).len()"), None),
        (format!("let a = [1, 2, 3]; a.drain(0, {max}).len()"), None),
        (format!("\"abc\".sub_string(-{max}, {max}).len()"), None),
        (format!("let s = \"abc\"; s.crop({max}); s.len()"), None),
        (format!("\"abc\".index_of(\"b\", -{max})"), None),
        (format!("\"a,b\".split(\",\", -{max}).len()"), None),
        (
            format!("let n = 0; for i in range(0, {max}, 0) {{ n += 1; }} n"),
            Some(K::Arithmetic),
        ),
        (format!("[1, 2, 3][{max}]"), Some(K::Runtime)),
        (format!("let a = [1]; a.get(-{max} - 1)"), None),
        (
            "let m = #{}; for i in 0..300 { m[`k${i}`] = i; } m.len()".to_string(),
            Some(K::Memory),
        ),
        (
            "let a = []; for i in 0..2000 { a.push(i); } a.len()".to_string(),
            Some(K::Memory),
        ),
        (
            "let a = [1]; loop { a = [a, a]; }".to_string(),
            Some(K::Memory),
        ),
        // Closures share what they capture: values that could hold themselves.
        (
            "let a = [1]; let f = || a; a.push(a); a.push(f); a.len()".to_string(),
            None,
        ),
        (
            "let m = #{}; let f = || m; m.self = m; m.f = f; m.len()".to_string(),
            None,
        ),
        (
            "let a = [1]; let f = || a; a.pad(10, a); a.len()".to_string(),
            None,
        ),
    ];
    for (body, expected) in cases {
        let src = format!("fn reward(obs) {{ let v = {{ {body} }}; #{{ a: 1.0 }} }}");
        let mut p = common::compile_rhai(&src).unwrap_or_else(|e| panic!("{body}: {e}"));
        let t = Instant::now();
        let r = p.evaluate(&common::frame(&common::registry()));
        assert!(
            t.elapsed() < Duration::from_secs(2),
            "{body}: {:?}",
            t.elapsed()
        );
        match expected {
            Some(kind) => assert_eq!(r.map_err(|e| e.kind), Err(kind), "{body}"),
            None => assert!(
                r.as_ref()
                    .err()
                    .is_none_or(|e| e.kind != K::Runtime || !e.message.contains("failed")),
                "{body}: {r:?}"
            ),
        }
    }
}

#[test]
fn check_evaluates_the_script_once_and_reports_where_it_fails() {
    let registry = common::registry();
    let check_error = |src: &str| {
        check(
            &ScriptSource::rhai("t.rhai", src),
            &registry,
            &Limits::default(),
        )
        .unwrap_err()
    };
    // A top-level `const` is not visible inside a function.
    let e = check_error("const K = 2.0;\nfn reward(obs) {\n    #{ a: K * obs.speed }\n}");
    assert_eq!((e.pos.line, e.pos.col), (3, 11), "{e}");
    assert!(e.message.contains("Variable not found: K"), "{e}");
    assert!(e.message.contains("registry's defaults"), "{e}");
    // Method syntax passes the receiver as `this`, not as the first parameter.
    let e = check_error("fn sat(x) { min(x, 1.0) }\nfn reward(obs) { #{ a: obs.speed.sat() } }");
    assert_eq!(e.pos.line, 2, "{e}");
    assert!(e.message.contains("undefined-function"), "{e}");
    assert!(e.message.contains("component `a`"), "{e}");
    // A script that runs is fine, and `check` still lists its reads.
    let ok = check(
        &ScriptSource::rhai("t.rhai", "fn reward(obs) { #{ a: obs.speed } }"),
        &registry,
        &Limits::default(),
    )
    .unwrap();
    assert_eq!(ok.reads.len(), 1);
}

#[test]
fn check_never_runs_unbounded_rhai() {
    let t = Instant::now();
    let e = check(
        &ScriptSource::rhai("t.rhai", "fn reward(obs) { loop { } }"),
        &common::registry(),
        &Limits::default(),
    )
    .unwrap_err();
    assert!(e.message.contains("budget"), "{e}");
    assert!(t.elapsed() < Duration::from_secs(2));
}

#[test]
fn component_names_that_could_drive_a_terminal_are_escaped() {
    // Such a component name is refused (names are ASCII identifiers); the refusal
    // prints it escaped.
    let src = "fn reward(obs) { #{ \"ok\\u001b[31m\\u202egnp.exe\\nsecond\": 1.0 / 0.0 } }";
    let e = match common::compile_rhai(src) {
        Err(PrepareError::Compile(e)) => e,
        other => panic!("expected a refusal, got {:?}", other.err()),
    };
    for text in [e.to_string(), e.message.clone()] {
        assert!(
            !text.chars().any(|c| c.is_control() || c == '\u{202e}'),
            "{text:?}"
        );
        assert!(
            text.contains("ok\\u{1b}[31m\\u{202e}gnp.exe\\u{a}second"),
            "{text:?}"
        );
    }
    // WebAssembly import names too.
    let wat =
        "(module (import \"obs\" \"x\\1b[2J\" (func (result f64))) (func (export \"reward\")))";
    match common::compile_wat(wat) {
        Err(e @ PrepareError::Missing { .. }) => {
            let text = e.to_string();
            assert!(text.contains("x\\u{1b}[2J"), "{text:?}");
            assert!(!text.chars().any(|c| c.is_control()), "{text:?}");
        }
        other => panic!("expected a missing variable, got {:?}", other.err()),
    }
}

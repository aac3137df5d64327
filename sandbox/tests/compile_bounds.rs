//! Bounded compile cost (issue 32, item 1): a module within the size limit but
//! shaped to make Cranelift slow — thousands of locals under deep nesting, tens of
//! thousands of nested loops or functions, a huge element segment — is refused by
//! the static bounds of `Limits` before wasmtime compiles it, quickly and with a
//! message naming the bound; the worst module the bounds admit compiles in bounded
//! time (the figure is in docs/COMPILER.md).
//!
//! ```sh
//! cargo test -p ogr-sandbox --test compile_bounds -- --nocapture
//! ```

mod common;
use ogr_sandbox::{check_and_compile, Limits, ScriptSource};
use std::time::{Duration, Instant};
use wasm_encoder::{
    CodeSection, ConstExpr, ElementSection, Elements, EntityType, ExportKind, ExportSection,
    Function, FunctionSection, ImportSection, InstructionSink, Module, RefType, TableSection,
    TableType, TypeSection, ValType,
};

/// A reward module: `reward.a` imported, `functions` copies of `body` defined (the
/// first exported as `reward`), optionally a table of `table` entries all filled by
/// one element segment.
fn module(functions: u32, body: &Function, table: Option<u64>) -> Vec<u8> {
    let mut types = TypeSection::new();
    types.ty().function([], []);
    types.ty().function([ValType::F64], []);
    let mut imports = ImportSection::new();
    imports.import("reward", "a", EntityType::Function(1));
    let mut funcs = FunctionSection::new();
    let mut code = CodeSection::new();
    for _ in 0..functions {
        funcs.function(0);
        code.function(body);
    }
    let mut exports = ExportSection::new();
    exports.export("reward", ExportKind::Func, 1);
    let mut m = Module::new();
    m.section(&types).section(&imports).section(&funcs);
    if let Some(entries) = table {
        let mut tables = TableSection::new();
        tables.table(TableType {
            element_type: RefType::FUNCREF,
            table64: false,
            minimum: entries,
            maximum: None,
            shared: false,
        });
        m.section(&tables);
    }
    m.section(&exports);
    if let Some(entries) = table {
        let mut elements = ElementSection::new();
        let items: Vec<u32> = vec![1; entries as usize];
        elements.active(
            Some(0),
            &ConstExpr::i32_const(0),
            Elements::Functions(items.into()),
        );
        m.section(&elements);
    }
    m.section(&code);
    m.finish()
}

/// A body with `locals` f64 locals, `depth` nested blocks (`loop`s when `looped`),
/// and in the innermost block `uses` reads and writes cycling through the locals.
fn nested_body(locals: u32, depth: u32, looped: bool, uses: u32) -> Function {
    let mut f = Function::new([(locals, ValType::F64)]);
    let mut sink: InstructionSink = f.instructions();
    for _ in 0..depth {
        if looped {
            sink.loop_(wasm_encoder::BlockType::Empty);
        } else {
            sink.block(wasm_encoder::BlockType::Empty);
        }
    }
    for k in 0..uses {
        let (a, b) = (k % locals.max(1), (k * 7 + 3) % locals.max(1));
        if locals > 0 {
            sink.local_get(a).local_get(b).f64_add().local_set(b);
        }
    }
    for _ in 0..depth {
        sink.end();
    }
    sink.end();
    f
}

/// Refused before compiling, within 2 s, with a message naming `bound`.
fn refused_quickly(bytes: Vec<u8>, bound: &str) {
    assert!(bytes.len() <= 256 * 1024, "{} bytes", bytes.len());
    let t = Instant::now();
    let source = ScriptSource::wasm("hostile.wasm", bytes);
    let e = check_and_compile(&source, &common::registry(), &Limits::default())
        .err()
        .unwrap_or_else(|| panic!("expected `{bound}` to refuse the module"));
    let elapsed = t.elapsed();
    assert!(e.message.contains(bound), "{bound}: {e}");
    assert!(e.message.contains("the limit is"), "{e}");
    assert!(elapsed < Duration::from_secs(2), "{bound}: {elapsed:?}");
}

#[test]
fn modules_shaped_to_slow_the_compiler_are_refused_quickly() {
    // 10,000 locals under 10,000 nested blocks (the SSA builder's worst case).
    refused_quickly(
        module(1, &nested_body(10_000, 10_000, false, 2_000), None),
        "wasm_max_locals",
    );
    // Within each bound alone, not together: 2,000 locals under 50 nested loops.
    refused_quickly(
        module(1, &nested_body(2_000, 50, true, 2_000), None),
        "wasm_max_locals_nesting",
    );
    // Few locals, 80,000 nested loops: a body that large is refused first.
    refused_quickly(
        module(1, &nested_body(4, 80_000, true, 10), None),
        "wasm_max_body_bytes",
    );
    // 40,000 nested loops in a smaller body.
    refused_quickly(
        module(1, &nested_body(4, 40_000, true, 10), None),
        "wasm_max_nesting",
    );
    // 30,000 functions.
    refused_quickly(
        module(30_000, &nested_body(0, 0, false, 0), None),
        "wasm_max_functions",
    );
    // A table and an element segment of 200,000 entries.
    refused_quickly(
        module(1, &nested_body(0, 0, false, 0), Some(200_000)),
        "wasm_max_table_entries",
    );
    // One body of 175 KB.
    refused_quickly(
        module(1, &nested_body(8, 1, false, 25_000), None),
        "wasm_max_body_bytes",
    );
    // Many types, globals and data segments, in text.
    let types: String = (0..1_500)
        .map(|k| format!("(type (func (param {})))", "i32 ".repeat(k % 7 + 1)))
        .collect();
    refused_quickly(
        wat::parse_str(format!("(module {types} (func (export \"reward\")))")).unwrap(),
        "wasm_max_types",
    );
    let globals: String = (0..1_500)
        .map(|k| format!("(global f64 (f64.const {k}))"))
        .collect();
    refused_quickly(
        wat::parse_str(format!("(module {globals} (func (export \"reward\")))")).unwrap(),
        "wasm_max_globals",
    );
    let data: String = (0..1_500)
        .map(|k| format!("(data (i32.const {k}) \"x\")"))
        .collect();
    refused_quickly(
        wat::parse_str(format!(
            "(module (memory 1) {data} (func (export \"reward\")))"
        ))
        .unwrap(),
        "wasm_max_data_segments",
    );
}

#[test]
fn the_worst_modules_within_the_bounds_compile_in_bounded_time() {
    // What one evaluation of these modules costs (tens of thousands of fuel units,
    // over the mean budget) is not what this test bounds: the budget is lifted.
    let limits = Limits {
        wasm_max_mean_fuel: u64::MAX,
        ..Limits::default()
    };
    let product = limits.wasm_max_locals_nesting as u32;
    // Each per-body bound at its limit together with the product of locals and
    // nesting: nested loops (the SSA builder's worst case) around a body as large as
    // allowed of reads and writes across all the locals, twice in one module.
    let max_locals = limits.wasm_max_locals as u32;
    let max_depth = limits.wasm_max_nesting as u32;
    for (locals, depth) in [
        (max_locals, (product / max_locals).max(1)),
        (product / max_depth, max_depth),
        (product / 32, 32),
    ] {
        let mut uses = 1_000;
        let body = loop {
            let next = nested_body(locals, depth, true, uses + 1_000);
            if next.byte_len() > limits.wasm_max_body_bytes {
                break nested_body(locals, depth, true, uses);
            }
            uses += 1_000;
        };
        let bytes = module(2, &body, None);
        assert!(bytes.len() <= limits.max_source_bytes, "{}", bytes.len());
        let source = ScriptSource::wasm("worst.wasm", bytes);
        let t = Instant::now();
        let (checked, program) = check_and_compile(&source, &common::registry(), &limits)
            .unwrap_or_else(|e| panic!("the module within the bounds is refused: {e}"));
        let elapsed = t.elapsed();
        eprintln!(
            "within the bounds: {} bytes, {locals} locals under {depth} nested loops, {uses} uses per body, 2 bodies: checked and compiled in {elapsed:?}",
            source.bytes.len()
        );
        assert!(checked.missing.is_empty() && program.is_some());
        assert!(elapsed < Duration::from_secs(2), "{elapsed:?}");
    }
}

#[test]
fn check_and_compile_gives_the_checked_program_from_one_compilation() {
    let wat = include_str!("../../examples/rewards/overtaking.wat");
    let source = ScriptSource::wasm("overtaking.wat", wat.as_bytes());
    let registry = common::shipped_registry();
    let (checked, program) = check_and_compile(&source, &registry, &Limits::default()).unwrap();
    assert!(checked.missing.is_empty());
    let mut program = program.expect("nothing is missing");
    let frame = ogr_sandbox::Frame::defaults(&registry);
    assert!(program.evaluate(&frame).is_ok());
    // A missing variable gives the check and no program.
    let needs = ScriptSource::wasm(
        "needs.wat",
        "(module (import \"obs\" \"not_there\" (func (result f64))) (func (export \"reward\")))",
    );
    let (checked, program) = check_and_compile(&needs, &registry, &Limits::default()).unwrap();
    assert_eq!(checked.missing.len(), 1);
    assert!(program.is_none());
}

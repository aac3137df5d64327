//! Static bounds on what a WebAssembly module may cost to compile.
//!
//! Cranelift's time and memory grow with the shape of the code, not only its size: a
//! module within the 256 KiB size limit took 20–54 s and 2–5 GiB with 10,000 locals
//! under 10,000 nested blocks (SSA construction walks the nesting for every local),
//! with 87,358 nested `loop`s, and seconds with 65,518 functions or a 262,050-entry
//! element segment. So before wasmtime compiles anything, one streaming pass of
//! `wasmparser` over the binary measures the module against the `wasm_max_*` bounds
//! of [`Limits`] — functions, types, globals, data segments, table and element
//! entries, and per function body its size, its declared locals and its block
//! nesting — and refuses it with a message naming the bound and the value. The pass
//! allocates nothing per item; a module it cannot read is left to the validator,
//! which names the problem.
//!
//! Both hand-written modules and the ones the Rhai compiler generates pass through
//! here; a generated module beyond the bounds simply stays in lowered form.

use crate::limits::Limits;
use wasmparser::{Operator, Parser, Payload, TypeRef};

/// `Err(message)` when `binary` exceeds one of the `wasm_max_*` bounds of `limits`
/// (the message names the bound, the value and the limit); `Ok` otherwise, also for
/// a binary that does not parse (validation reports that).
pub(crate) fn within_compile_bounds(binary: &[u8], limits: &Limits) -> Result<(), String> {
    match measure(binary, limits) {
        Ok(Ok(())) | Err(_) => Ok(()),
        Ok(Err(refusal)) => Err(refusal),
    }
}

/// One bound: `Err` names it when `value` exceeds `max`.
fn bound(what: &str, value: u64, max: usize, field: &str) -> Result<(), String> {
    if value > max as u64 {
        Err(format!(
            "{what} is {value}; the limit is {max} (`{field}`): it bounds the time and memory compiling the module takes"
        ))
    } else {
        Ok(())
    }
}

/// The outer `Result` is the reader's (a malformed binary), the inner the refusal.
fn measure(binary: &[u8], limits: &Limits) -> wasmparser::Result<Result<(), String>> {
    let mut functions = 0u64;
    let mut table_entries = 0u64;
    let mut element_entries = 0u64;
    let mut body = 0u64;
    for payload in Parser::new(0).parse_all(binary) {
        let refused = match payload? {
            Payload::TypeSection(reader) => {
                let mut types = 0u64;
                for group in reader {
                    types += group?.types().len() as u64;
                }
                bound(
                    "the number of types",
                    types,
                    limits.wasm_max_types,
                    "wasm_max_types",
                )
            }
            Payload::ImportSection(reader) => {
                for import in reader.into_imports() {
                    if matches!(import?.ty, TypeRef::Func(_) | TypeRef::FuncExact(_)) {
                        functions += 1;
                    }
                }
                bound(
                    "the number of functions",
                    functions,
                    limits.wasm_max_functions,
                    "wasm_max_functions",
                )
            }
            Payload::FunctionSection(reader) => {
                functions += u64::from(reader.count());
                bound(
                    "the number of functions",
                    functions,
                    limits.wasm_max_functions,
                    "wasm_max_functions",
                )
            }
            Payload::TableSection(reader) => {
                for table in reader {
                    table_entries = table_entries.saturating_add(table?.ty.initial);
                }
                bound(
                    "the tables' initial size",
                    table_entries,
                    limits.wasm_max_table_entries,
                    "wasm_max_table_entries",
                )
            }
            Payload::GlobalSection(reader) => bound(
                "the number of globals",
                reader.count().into(),
                limits.wasm_max_globals,
                "wasm_max_globals",
            ),
            Payload::ElementSection(reader) => {
                for element in reader {
                    element_entries += u64::from(match element?.items {
                        wasmparser::ElementItems::Functions(f) => f.count(),
                        wasmparser::ElementItems::Expressions(_, e) => e.count(),
                    });
                }
                bound(
                    "the number of element segment entries",
                    element_entries,
                    limits.wasm_max_table_entries,
                    "wasm_max_table_entries",
                )
            }
            Payload::DataSection(reader) => bound(
                "the number of data segments",
                reader.count().into(),
                limits.wasm_max_data_segments,
                "wasm_max_data_segments",
            ),
            Payload::CodeSectionEntry(code) => {
                let at = format!("function body {body}");
                body += 1;
                function_body(&code, limits, &at)?
            }
            _ => Ok(()),
        };
        if refused.is_err() {
            return Ok(refused);
        }
    }
    Ok(Ok(()))
}

/// The bounds of one function body: its size, declared locals and block nesting.
fn function_body(
    code: &wasmparser::FunctionBody<'_>,
    limits: &Limits,
    at: &str,
) -> wasmparser::Result<Result<(), String>> {
    let size = code.range().end - code.range().start;
    let refused = bound(
        &format!("the size in bytes of {at}"),
        size as u64,
        limits.wasm_max_body_bytes,
        "wasm_max_body_bytes",
    );
    if refused.is_err() {
        return Ok(refused);
    }
    let mut locals = 0u64;
    for group in code.get_locals_reader()? {
        locals += u64::from(group?.0);
    }
    let refused = bound(
        &format!("the number of locals declared in {at}"),
        locals,
        limits.wasm_max_locals,
        "wasm_max_locals",
    );
    if refused.is_err() {
        return Ok(refused);
    }
    let (mut depth, mut deepest) = (0u64, 0u64);
    let mut ops = code.get_operators_reader()?;
    while !ops.eof() {
        match ops.read()? {
            Operator::Block { .. }
            | Operator::Loop { .. }
            | Operator::If { .. }
            | Operator::TryTable { .. }
            | Operator::Try { .. } => {
                depth += 1;
                deepest = deepest.max(depth);
                if deepest > limits.wasm_max_nesting as u64 {
                    break;
                }
            }
            Operator::End => depth = depth.saturating_sub(1),
            _ => {}
        }
    }
    let refused = bound(
        &format!("the block nesting depth of {at}"),
        deepest,
        limits.wasm_max_nesting,
        "wasm_max_nesting",
    );
    if refused.is_err() {
        return Ok(refused);
    }
    Ok(bound(
        &format!("the declared locals ({locals}) times the nesting depth ({deepest}) of {at}"),
        locals * deepest,
        limits.wasm_max_locals_nesting,
        "wasm_max_locals_nesting",
    ))
}

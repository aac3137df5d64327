//! A static bound on how many instructions one call of a WebAssembly reward can run.
//!
//! Fuel metering costs a counter update in every basic block of the guest. It is only
//! needed for modules that could run long: a module without `loop`, without indirect
//! or tail calls and without recursion executes each function body at most once per
//! call of it, so the instructions one call of `reward` can run are bounded by
//!
//! ```text
//! cost(f) = instructions(f) + Σ over call sites in f of cost(callee)      (imports: 4)
//! ```
//!
//! over the (acyclic) call graph. When that bound — for `reward` plus any start
//! function — is within the fuel budget, the budget can never run out, and the module
//! runs on an engine without fuel; every other module keeps fuel. The bound counts
//! call fan-out exactly, so a module that calls a helper a thousand times from a helper
//! called a thousand times is (correctly) judged unbounded for any sane budget.
//!
//! An instruction is not a unit of time when it works on a length: `memory.fill`,
//! `memory.copy`, `memory.init`, `table.fill`, `table.copy`, `table.init` and
//! `table.grow` touch as many bytes or elements as their operand says (wasmtime
//! charges their fuel by that length, which no static count knows). A module with any
//! of them is therefore not bounded here; it keeps fuel *and* the wall-clock deadline
//! of metered engines (see `wasm_runtime`).

use wasmparser::{Operator, Parser, Payload};

/// What a call of an import counts for. Reward modules are bounded after the rewrite
/// that inlines their imports (`wasm_rewrite`), so none is left in them; this only
/// serves modules read as they are (as in the tests below).
const IMPORT_COST: u64 = 4;

/// The most instructions one call of the export `entry` (plus the start function) can
/// execute, or `None` when the module may loop, recurse, call indirectly, or is not
/// readable.
pub(crate) fn instruction_bound(binary: &[u8], entry: &str) -> Option<u64> {
    let mut imported = 0u32;
    let mut bodies: Vec<(u64, Vec<u32>)> = Vec::new();
    let mut entry_index = None;
    let mut start = None;
    for payload in Parser::new(0).parse_all(binary) {
        match payload.ok()? {
            Payload::ImportSection(reader) => {
                for import in reader.into_imports() {
                    if matches!(import.ok()?.ty, wasmparser::TypeRef::Func(_)) {
                        imported += 1;
                    }
                }
            }
            Payload::ExportSection(reader) => {
                for export in reader {
                    let export = export.ok()?;
                    if export.name == entry && export.kind == wasmparser::ExternalKind::Func {
                        entry_index = Some(export.index);
                    }
                }
            }
            Payload::StartSection { func, .. } => start = Some(func),
            Payload::CodeSectionEntry(body) => {
                let mut count = 0u64;
                let mut calls = Vec::new();
                let mut ops = body.get_operators_reader().ok()?;
                while !ops.eof() {
                    match ops.read().ok()? {
                        Operator::Loop { .. }
                        | Operator::CallIndirect { .. }
                        | Operator::ReturnCall { .. }
                        | Operator::ReturnCallIndirect { .. }
                        | Operator::CallRef { .. }
                        | Operator::ReturnCallRef { .. }
                        | Operator::MemoryFill { .. }
                        | Operator::MemoryCopy { .. }
                        | Operator::MemoryInit { .. }
                        | Operator::TableFill { .. }
                        | Operator::TableCopy { .. }
                        | Operator::TableInit { .. }
                        | Operator::TableGrow { .. } => return None,
                        Operator::Call { function_index } => calls.push(function_index),
                        _ => {}
                    }
                    count += 1;
                }
                bodies.push((count, calls));
            }
            _ => {}
        }
    }
    let mut memo: Vec<Option<u64>> = vec![None; bodies.len()];
    let mut visiting = vec![false; bodies.len()];
    let mut total = cost(entry_index?, imported, &bodies, &mut memo, &mut visiting)?;
    if let Some(s) = start {
        total = total.checked_add(cost(s, imported, &bodies, &mut memo, &mut visiting)?)?;
    }
    Some(total)
}

/// The bound of function `index` (imports first in the index space); None on a cycle
/// or an overflow.
fn cost(
    index: u32,
    imported: u32,
    bodies: &[(u64, Vec<u32>)],
    memo: &mut [Option<u64>],
    visiting: &mut [bool],
) -> Option<u64> {
    if index < imported {
        return Some(IMPORT_COST);
    }
    let i = (index - imported) as usize;
    if let Some(c) = *memo.get(i)? {
        return Some(c);
    }
    if visiting[i] {
        return None; // recursion
    }
    visiting[i] = true;
    let (own, calls) = &bodies[i];
    let mut total = *own;
    for &callee in calls {
        total = total.checked_add(cost(callee, imported, bodies, memo, visiting)?)?;
    }
    visiting[i] = false;
    memo[i] = Some(total);
    Some(total)
}

#[cfg(test)]
mod tests {
    use super::instruction_bound;

    fn bound(wat: &str) -> Option<u64> {
        instruction_bound(&wat::parse_str(wat).unwrap(), "reward")
    }

    #[test]
    fn straight_line_code_is_bounded_by_its_size() {
        let b = bound(
            r#"(module (import "obs" "v" (func $v (result f64)))
              (import "reward" "c" (func $c (param f64)))
              (func (export "reward") (call $c (f64.mul (call $v) (f64.const 2)))))"#,
        );
        // 4 instructions + `end`, and two import calls.
        assert_eq!(b, Some(5 + 2 * 4));
    }

    #[test]
    fn helpers_count_once_per_call_site() {
        let b = bound(
            r#"(module (func $h (drop (i32.const 1)))
              (func (export "reward") (call $h) (call $h) (call $h)))"#,
        );
        assert_eq!(b, Some(4 + 3 * 3));
    }

    #[test]
    fn loops_recursion_and_indirect_calls_are_unbounded() {
        assert_eq!(
            bound(r#"(module (func (export "reward") (loop $l (br $l))))"#),
            None
        );
        assert_eq!(
            bound(r#"(module (func $f (call $f)) (func (export "reward") (call $f)))"#),
            None
        );
        assert_eq!(
            bound(
                r#"(module (type $t (func)) (table 1 funcref)
              (func (export "reward") (call_indirect (type $t) (i32.const 0))))"#
            ),
            None
        );
        assert_eq!(bound(r#"(module (func (export "other")))"#), None);
    }

    #[test]
    fn bulk_memory_and_table_operations_are_not_bounded() {
        for op in [
            "(memory.fill (i32.const 0) (i32.const 0) (i32.const 65536))",
            "(memory.copy (i32.const 0) (i32.const 1) (i32.const 65535))",
            "(memory.init $d (i32.const 0) (i32.const 0) (i32.const 1))",
            "(table.fill $t (i32.const 0) (ref.null func) (i32.const 1))",
            "(table.copy $t $t (i32.const 0) (i32.const 0) (i32.const 1))",
            "(table.init $t $e (i32.const 0) (i32.const 0) (i32.const 1))",
            "(drop (table.grow $t (ref.null func) (i32.const 1)))",
        ] {
            let wat = format!(
                r#"(module (memory 1) (table $t 1 funcref) (data $d "x") (elem $e func $f)
                  (func $f) (func (export "reward") {op}))"#
            );
            assert_eq!(bound(&wat), None, "{op}");
        }
    }

    #[test]
    fn fan_out_multiplies() {
        // Each level calls the next ten times: 10^6 calls of the innermost function.
        let mut wat = String::from("(module (func $f0 (nop))\n");
        for k in 1..=6 {
            wat.push_str(&format!(
                "(func $f{k} {})\n",
                format!("(call $f{}) ", k - 1).repeat(10)
            ));
        }
        wat.push_str("(func (export \"reward\") (call $f6)))");
        assert!(bound(&wat).unwrap() > 1_000_000);
    }
}

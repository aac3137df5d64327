//! Rewriting a hand-written reward module so that it imports nothing.
//!
//! A reward module imports one getter per observation and one sink per component (see
//! [`crate::wasm_runtime`]). Serving each of them by a call — into the host or into
//! another instance — costs more than the reward's own arithmetic, so at compile time
//! the module is rewritten:
//!
//! * one memory is appended to the module's own ones (index `S` = their number), one
//!   fixed page, exported as [`SLOTS_EXPORT`]: observation `k` is the f64 at byte
//!   `8 k`, component `j` the f64 at `8 (reads + j)`;
//! * the function imports are dropped and one *defined* function per import, of the
//!   same type, is prepended to the function and code sections. Imported functions
//!   occupied indices `0..k` of the function index space and the definitions take the
//!   same indices, so no other index in the module changes; the definitions still
//!   serve `ref.func`, tables, exports and tail calls;
//! * in every body, a direct `call` of a former import is replaced by its body inline:
//!   a getter by `i32.const 0; f64.load S offset=8k`, a sink by
//!   `local.set $t; i32.const 0; i32.const 0; f64.load S; local.get $t; f64.add;
//!   f64.store S` at its slot, with `$t` one f64 local appended to the function.
//!
//! The original module is validated before the rewrite, so its code cannot name memory
//! `S` (it did not exist): only the inlined sequences and the host touch the slots.
//! Everything else is re-encoded as it is; of the custom sections only `name` is kept
//! (copied as it is: function and local indices are unchanged).

use crate::wasm_page::{PAGE, SLOTS_EXPORT};
use std::collections::HashSet;
use wasm_encoder::reencode::{utils, Error as ReencodeError, Reencode};
use wasm_encoder::{
    CodeSection, ExportKind, ExportSection, Function, FunctionSection, Instruction, MemArg,
    MemorySection, MemoryType, SectionId, ValType as EncValType,
};
use wasmparser::{ExternalKind, FuncType, Operator, Parser, Payload, TypeRef};

/// A module's imports, exports and function types, as the ABI checks need them.
pub(crate) struct Interface<'a> {
    /// Every import, in order: its module, its name, and its type index if it is a
    /// function (`None` for any other kind).
    pub imports: Vec<(&'a str, &'a str, Option<u32>)>,
    /// Every export: its name, kind and index.
    pub exports: Vec<(&'a str, ExternalKind, u32)>,
    /// The type section, by type index (`None` for a type that is not a function).
    types: Vec<Option<FuncType>>,
    /// The type index of each defined function, in order.
    defined: Vec<u32>,
    /// The number of memories the module defines.
    pub memories: u32,
    /// The indices of the mutable globals the module defines (reset before every
    /// evaluation through the exports [`global_export`] names).
    pub mutable_globals: Vec<u32>,
}

/// The export the rewrite gives mutable global `index`, so the host can reset it.
pub(crate) fn global_export(index: u32) -> String {
    format!("{GLOBAL_EXPORT_PREFIX}{index}")
}

/// The prefix of [`global_export`]; a module may not export names starting with it.
pub(crate) const GLOBAL_EXPORT_PREFIX: &str = "__ogr_global_";

impl Interface<'_> {
    /// The function type at `type_index`, if it is one.
    pub fn func_type(&self, type_index: u32) -> Option<&FuncType> {
        self.types.get(type_index as usize)?.as_ref()
    }

    /// The type of function `index` (imports first in the index space).
    pub fn function_type(&self, index: u32) -> Option<&FuncType> {
        let imported = self.function_imports();
        let ty = match imported.get(index as usize) {
            Some(&ty) => ty,
            None => *self
                .defined
                .get((index as usize).checked_sub(imported.len())?)?,
        };
        self.func_type(ty)
    }

    /// The type index of each function import, in order (the first function indices).
    fn function_imports(&self) -> Vec<u32> {
        self.imports.iter().filter_map(|i| i.2).collect()
    }
}

/// Reads the interface of a module (which should be validated already).
pub(crate) fn interface(binary: &[u8]) -> Result<Interface<'_>, String> {
    let mut iface = Interface {
        imports: Vec::new(),
        exports: Vec::new(),
        types: Vec::new(),
        defined: Vec::new(),
        memories: 0,
        mutable_globals: Vec::new(),
    };
    let err = |e: wasmparser::BinaryReaderError| e.to_string();
    for payload in Parser::new(0).parse_all(binary) {
        match payload.map_err(err)? {
            Payload::Version {
                encoding: wasmparser::Encoding::Component,
                ..
            } => return Err("a component, not a core module".into()),
            Payload::TypeSection(reader) => {
                for group in reader {
                    for sub in group.map_err(err)?.types() {
                        iface.types.push(match &sub.composite_type.inner {
                            wasmparser::CompositeInnerType::Func(f) => Some(f.clone()),
                            _ => None,
                        });
                    }
                }
            }
            Payload::ImportSection(reader) => {
                for import in reader.into_imports() {
                    let import = import.map_err(err)?;
                    let ty = match import.ty {
                        TypeRef::Func(t) | TypeRef::FuncExact(t) => Some(t),
                        _ => None,
                    };
                    iface.imports.push((import.module, import.name, ty));
                }
            }
            Payload::FunctionSection(reader) => {
                for ty in reader {
                    iface.defined.push(ty.map_err(err)?);
                }
            }
            Payload::MemorySection(reader) => iface.memories = reader.count(),
            Payload::GlobalSection(reader) => {
                // Imports are functions only: defined globals start at index 0.
                for (k, global) in reader.into_iter().enumerate() {
                    if global.map_err(err)?.ty.mutable {
                        iface.mutable_globals.push(k as u32);
                    }
                }
            }
            Payload::ExportSection(reader) => {
                for export in reader {
                    let export = export.map_err(err)?;
                    iface.exports.push((export.name, export.kind, export.index));
                }
            }
            _ => {}
        }
    }
    Ok(iface)
}

/// What replaces a call of one function import.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Inline {
    /// An observation getter: loads the f64 at this byte of the slot memory.
    Load(u32),
    /// A component sink: adds its argument to the f64 at this byte of the slot memory.
    Add(u32),
}

/// Rewrites `binary` (validated, its interface `iface`, every import a function) so it
/// imports nothing: `inlines[i]` replaces function import `i`. See the module
/// documentation.
pub(crate) fn rewrite(
    binary: &[u8],
    iface: &Interface<'_>,
    inlines: &[Inline],
) -> Result<Vec<u8>, String> {
    let imports = iface.function_imports();
    if imports.len() != iface.imports.len() || imports.len() != inlines.len() {
        return Err("every import must be a function with a replacement".into());
    }
    if inlines.iter().any(|i| match i {
        Inline::Load(at) | Inline::Add(at) => *at as usize + 8 > PAGE,
    }) {
        return Err("a slot lies outside the slot page".into());
    }
    let mut inliner = Inliner {
        replaced: imports.into_iter().zip(inlines.iter().copied()).collect(),
        param_counts: iface
            .types
            .iter()
            .map(|t| t.as_ref().map(|f| f.params().len() as u32))
            .collect(),
        defined: &iface.defined,
        next_body: 0,
        slot_memory: iface.memories,
        mutable_globals: &iface.mutable_globals,
        pending: [
            SectionId::Function,
            SectionId::Memory,
            SectionId::Export,
            SectionId::Code,
        ]
        .into_iter()
        .map(|s| s as u8)
        .collect(),
    };
    // The module is validated and every operator has an encoding, so re-encoding is
    // not expected to panic; if it ever did on some input, that input is refused.
    let encoded = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
        let mut module = wasm_encoder::Module::new();
        inliner
            .parse_core_module(&mut module, Parser::new(0), binary)
            .map(|()| module.finish())
    }))
    .map_err(|_| "the rewrite failed on this module".to_string())?;
    encoded.map_err(|e| match e {
        ReencodeError::ParseError(e) => e.to_string(),
        e => e.to_string(),
    })
}

/// The slot memory: one fixed page.
fn slot_memory_type() -> MemoryType {
    MemoryType {
        minimum: 1,
        maximum: Some(1),
        memory64: false,
        shared: false,
        page_size_log2: None,
    }
}

/// Where a section goes in a module (the binary format's order, not its ids).
fn rank(id: u8) -> u8 {
    const ORDER: [SectionId; 13] = [
        SectionId::Type,
        SectionId::Import,
        SectionId::Function,
        SectionId::Table,
        SectionId::Memory,
        SectionId::Tag,
        SectionId::Global,
        SectionId::Export,
        SectionId::Start,
        SectionId::Element,
        SectionId::DataCount,
        SectionId::Code,
        SectionId::Data,
    ];
    ORDER
        .iter()
        .position(|s| *s as u8 == id)
        .map_or(u8::MAX, |p| p as u8)
}

/// The re-encoder doing the rewrite.
struct Inliner<'a> {
    /// Per function import (index `i`): its type index and what replaces its calls.
    replaced: Vec<(u32, Inline)>,
    /// The parameter count of each function type, by type index.
    param_counts: Vec<Option<u32>>,
    /// The type index of each defined function.
    defined: &'a [u32],
    /// The defined function whose body comes next.
    next_body: usize,
    /// The index of the slot memory.
    slot_memory: u32,
    /// Mutable globals, exported for the host to reset.
    mutable_globals: &'a [u32],
    /// The sections (ids) with additions not yet written: a section the module lacks is
    /// written before the first section that follows it.
    pending: HashSet<u8>,
}

/// The result of a re-encoding step.
type Step<T> = std::result::Result<T, ReencodeError<String>>;

fn fail<T>(message: &str) -> Step<T> {
    Err(ReencodeError::UserError(message.to_string()))
}

impl Inliner<'_> {
    fn slot(&self, at: u32) -> MemArg {
        MemArg {
            offset: u64::from(at),
            align: 3,
            memory_index: self.slot_memory,
        }
    }

    /// Emits a getter: pushes the f64 at byte `at` of the slot memory.
    fn load(&self, f: &mut Function, at: u32) {
        f.instruction(&Instruction::I32Const(0));
        f.instruction(&Instruction::F64Load(self.slot(at)));
    }

    /// Emits a sink: adds local `value` to the f64 at byte `at` of the slot memory.
    fn add(&self, f: &mut Function, at: u32, value: u32) {
        f.instruction(&Instruction::I32Const(0));
        self.load(f, at);
        f.instruction(&Instruction::LocalGet(value));
        f.instruction(&Instruction::F64Add);
        f.instruction(&Instruction::F64Store(self.slot(at)));
    }

    /// Emits the inline replacement of a call of a former import; a sink's argument
    /// goes through local `scratch` (f64).
    fn inline(&self, f: &mut Function, inline: Inline, scratch: u32) {
        match inline {
            Inline::Load(at) => self.load(f, at),
            Inline::Add(at) => {
                f.instruction(&Instruction::LocalSet(scratch));
                self.add(f, at, scratch);
            }
        }
    }

    /// The defined functions replacing the imports, first in the code section.
    fn replacement_bodies(&self, code: &mut CodeSection) {
        for &(_, inline) in &self.replaced {
            let mut f = Function::new([]);
            match inline {
                Inline::Load(at) => self.load(&mut f, at),
                // A sink's parameter is local 0.
                Inline::Add(at) => self.add(&mut f, at, 0),
            }
            f.instruction(&Instruction::End);
            code.function(&f);
        }
    }

    fn replaced_call(&self, op: &Operator<'_>) -> Option<Inline> {
        match op {
            Operator::Call { function_index } => self
                .replaced
                .get(*function_index as usize)
                .map(|&(_, inline)| inline),
            _ => None,
        }
    }

    /// Writes the additions to section `id` when the module has no such section.
    fn write_missing(&mut self, module: &mut wasm_encoder::Module, id: SectionId) {
        match id {
            SectionId::Function => {
                let mut functions = FunctionSection::new();
                for &(ty, _) in &self.replaced {
                    functions.function(ty);
                }
                module.section(&functions);
            }
            SectionId::Memory => {
                let mut memories = MemorySection::new();
                memories.memory(slot_memory_type());
                module.section(&memories);
            }
            SectionId::Export => {
                let mut exports = ExportSection::new();
                self.added_exports(&mut exports);
                module.section(&exports);
            }
            SectionId::Code => {
                let mut code = CodeSection::new();
                self.replacement_bodies(&mut code);
                module.section(&code);
            }
            _ => {}
        }
    }
}

impl Inliner<'_> {
    /// The slot memory and the mutable globals, exported.
    fn added_exports(&self, exports: &mut ExportSection) {
        exports.export(SLOTS_EXPORT, ExportKind::Memory, self.slot_memory);
        for &g in self.mutable_globals {
            exports.export(&global_export(g), ExportKind::Global, g);
        }
    }
}

impl Reencode for Inliner<'_> {
    type Error = String;

    fn parse_import_section(
        &mut self,
        _imports: &mut wasm_encoder::ImportSection,
        section: wasmparser::ImportSectionReader<'_>,
    ) -> Step<()> {
        // Every import is dropped (the section is written empty).
        for import in section.into_imports() {
            match import?.ty {
                TypeRef::Func(_) | TypeRef::FuncExact(_) => {}
                _ => return fail("an import that is not a function"),
            }
        }
        Ok(())
    }

    fn parse_function_section(
        &mut self,
        functions: &mut FunctionSection,
        section: wasmparser::FunctionSectionReader<'_>,
    ) -> Step<()> {
        self.pending.remove(&(SectionId::Function as u8));
        for &(ty, _) in &self.replaced {
            functions.function(ty);
        }
        utils::parse_function_section(self, functions, section)
    }

    fn parse_memory_section(
        &mut self,
        memories: &mut MemorySection,
        section: wasmparser::MemorySectionReader<'_>,
    ) -> Step<()> {
        self.pending.remove(&(SectionId::Memory as u8));
        utils::parse_memory_section(self, memories, section)?;
        memories.memory(slot_memory_type());
        Ok(())
    }

    fn parse_export_section(
        &mut self,
        exports: &mut ExportSection,
        section: wasmparser::ExportSectionReader<'_>,
    ) -> Step<()> {
        self.pending.remove(&(SectionId::Export as u8));
        for export in section {
            let export = export?;
            if export.name == SLOTS_EXPORT {
                return fail("the module exports the reserved name of the slot memory");
            }
            if export.name.starts_with(GLOBAL_EXPORT_PREFIX) {
                return fail("the module exports a name reserved for its globals");
            }
            utils::parse_export(self, exports, export)?;
        }
        self.added_exports(exports);
        Ok(())
    }

    fn parse_code_section(
        &mut self,
        code: &mut CodeSection,
        section: wasmparser::CodeSectionReader<'_>,
    ) -> Step<()> {
        self.pending.remove(&(SectionId::Code as u8));
        self.replacement_bodies(code);
        utils::parse_code_section(self, code, section)
    }

    fn parse_function_body(
        &mut self,
        code: &mut CodeSection,
        func: wasmparser::FunctionBody<'_>,
    ) -> Step<()> {
        let Some(&ty) = self.defined.get(self.next_body) else {
            return fail("more function bodies than functions");
        };
        self.next_body += 1;
        let Some(Some(params)) = self.param_counts.get(ty as usize).copied() else {
            return fail("a function whose type is not a function type");
        };
        let mut locals = Vec::new();
        let mut count = params;
        for pair in func.get_locals_reader()? {
            let (n, ty) = pair?;
            count = match count.checked_add(n) {
                Some(c) => c,
                None => return fail("too many locals"),
            };
            locals.push((n, self.val_type(ty)?));
        }
        // A sink's replacement needs one f64 scratch local, after all the others.
        let mut scan = func.get_operators_reader()?;
        let mut needs_scratch = false;
        while !scan.eof() {
            if let Some(Inline::Add(_)) = self.replaced_call(&scan.read()?) {
                needs_scratch = true;
                break;
            }
        }
        if needs_scratch {
            locals.push((1, EncValType::F64));
        }
        let mut f = Function::new(locals);
        let mut reader = func.get_operators_reader()?;
        while !reader.eof() {
            let op = reader.read()?;
            match self.replaced_call(&op) {
                Some(inline) => self.inline(&mut f, inline, count),
                None => {
                    f.instruction(&self.instruction(op)?);
                }
            }
        }
        code.function(&f);
        Ok(())
    }

    fn parse_custom_section(
        &mut self,
        module: &mut wasm_encoder::Module,
        section: wasmparser::CustomSectionReader<'_>,
    ) -> Step<()> {
        // Names stay valid (no function or local index changes), so they are copied as
        // they are; other custom sections (debug information: code offsets change) go.
        if section.name() == "name" {
            module.section(&self.custom_section(section)?);
        }
        Ok(())
    }

    fn intersperse_section_hook(
        &mut self,
        module: &mut wasm_encoder::Module,
        _after: Option<SectionId>,
        before: Option<SectionId>,
    ) -> Step<()> {
        let next = before.map_or(u8::MAX, |s| rank(s as u8));
        for id in [
            SectionId::Function,
            SectionId::Memory,
            SectionId::Export,
            SectionId::Code,
        ] {
            if rank(id as u8) < next && self.pending.remove(&(id as u8)) {
                self.write_missing(module, id);
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::{interface, rewrite, Inline, SLOTS_EXPORT};
    use wasmparser::{ExternalKind, Operator, Parser, Payload, Validator};

    /// Rewrites `wat` with getters then sinks in import order, slots `8 k`.
    fn rewritten(wat: &str) -> Vec<u8> {
        let binary = wat::parse_str(wat).unwrap();
        let iface = interface(&binary).unwrap();
        let inlines: Vec<Inline> = iface
            .imports
            .iter()
            .enumerate()
            .map(|(k, (m, ..))| match *m {
                "obs" => Inline::Load(8 * k as u32),
                _ => Inline::Add(8 * k as u32),
            })
            .collect();
        let out = rewrite(&binary, &iface, &inlines).unwrap();
        Validator::new()
            .validate_all(&out)
            .expect("the rewrite is valid");
        out
    }

    /// The imports, memories, slot-memory export and the `call` targets of each body.
    fn summary(binary: &[u8]) -> (usize, u32, Option<u32>, Vec<Vec<u32>>) {
        let (mut imports, mut memories, mut export, mut calls) = (0, 0, None, Vec::new());
        for payload in Parser::new(0).parse_all(binary) {
            match payload.unwrap() {
                Payload::ImportSection(r) => imports += r.into_imports().count(),
                Payload::MemorySection(r) => memories = r.count(),
                Payload::ExportSection(r) => {
                    for e in r {
                        let e = e.unwrap();
                        if e.name == SLOTS_EXPORT {
                            assert_eq!(e.kind, ExternalKind::Memory);
                            export = Some(e.index);
                        }
                    }
                }
                Payload::CodeSectionEntry(body) => {
                    let mut ops = body.get_operators_reader().unwrap();
                    let mut targets = Vec::new();
                    while !ops.eof() {
                        if let Operator::Call { function_index } = ops.read().unwrap() {
                            targets.push(function_index);
                        }
                    }
                    calls.push(targets);
                }
                _ => {}
            }
        }
        (imports, memories, export, calls)
    }

    #[test]
    fn imports_become_prepended_definitions_and_direct_calls_are_inlined() {
        let out = rewritten(
            r#"(module
              (import "obs" "v" (func $v (result f64)))
              (import "reward" "c" (func $c (param f64)))
              (func $h (result f64) (call $v))
              (func (export "reward") (call $c (call $h)) (call $c (call $v))))"#,
        );
        let (imports, memories, export, calls) = summary(&out);
        assert_eq!((imports, memories, export), (0, 1, Some(0)));
        // Two replacement bodies, then `$h` and `reward`: only the call of `$h` (still
        // index 2) is left.
        assert_eq!(calls, vec![vec![], vec![], vec![], vec![2]]);
    }

    #[test]
    fn the_slot_memory_follows_the_modules_own_memories() {
        let out = rewritten(
            r#"(module (import "reward" "c" (func (param f64)))
              (memory 1) (memory 2)
              (func (export "reward") (call 0 (f64.const 1))))"#,
        );
        let (_, memories, export, _) = summary(&out);
        assert_eq!((memories, export), (3, Some(2)));
    }

    #[test]
    fn a_module_without_imports_gains_only_the_slot_memory() {
        let out = rewritten(r#"(module (func (export "reward")))"#);
        let (imports, memories, export, calls) = summary(&out);
        assert_eq!((imports, memories, export, calls.len()), (0, 1, Some(0), 1));
        // Sections the module lacks are added in their place.
        let out = rewritten("(module)");
        assert_eq!(summary(&out), (0, 1, Some(0), vec![]));
    }

    #[test]
    fn a_misaligned_plan_is_an_error_not_a_panic() {
        let binary = wat::parse_str(
            r#"(module (import "obs" "v" (func (result f64))) (func (export "reward")))"#,
        )
        .unwrap();
        let iface = interface(&binary).unwrap();
        assert!(rewrite(&binary, &iface, &[]).is_err());
        assert!(rewrite(&binary, &iface, &[Inline::Load(65_536)]).is_err());
        assert!(interface(b"\0asm\x01\0\0\0\x01\xff").is_err());
    }
}

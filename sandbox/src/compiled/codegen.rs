//! Code generation: a lowered reward (typed trees) to one WebAssembly function.
//!
//! Every node is emitted in the order the lowered evaluator visits it, so the first
//! fault found is the same one. Checked integer operations and the finiteness test
//! of each component branch to one outer block with a *status code* (see
//! [`Site`]); nothing traps on script input. Float comparisons are Rhai's
//! relative-epsilon ones, emitted inline; `min`, `max`, `clamp` and `round` are
//! emitted as the exact comparisons and selects the Rust code they stand for
//! compiles to; the transcendentals (and float `%`, `**`) are calls to host imports
//! that run the same Rust `f64` functions as the interpreter.

use super::abi::{self, Import};
use crate::error::EvalErrorKind;
use crate::lowered::ir::{Cmp, FOp, FTest, IOp, ITest, Lowered, Output, Step, Unary, B, F, I};
use crate::lowered::messages;
use crate::source_text::LineCol;
use std::collections::HashMap;
use wasm_encoder::{
    BlockType, CodeSection, EntityType, ExportKind, ExportSection, Function, FunctionSection,
    ImportSection, InstructionSink, MemArg, MemorySection, MemoryType, Module, TypeSection,
    ValType,
};

/// Where an evaluation can fail: status code `k + 1` means `sites[k]`.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Site {
    /// The class of the failure.
    pub kind: EvalErrorKind,
    /// The message the lowered evaluator gives for it.
    pub message: String,
    /// Where in the script.
    pub pos: LineCol,
    /// The component being computed (`None` outside a component).
    pub component: Option<usize>,
}

/// A generated module and what the host needs to run it.
#[derive(Debug, Clone)]
pub(crate) struct Generated {
    /// The module's binary.
    pub bytes: Vec<u8>,
    /// The registry index of each observation slot, in slot order.
    pub reads: Vec<usize>,
    /// The failure sites, by status code minus one.
    pub sites: Vec<Site>,
    /// The component names, in slot order.
    pub components: Vec<String>,
}

/// Why a lowered program was not compiled.
pub(crate) type Refused = String;

/// Emits the module for `program`.
pub(crate) fn generate(program: &Lowered) -> Result<Generated, Refused> {
    let components: Vec<String> = program.outputs.iter().map(|o| o.name.clone()).collect();
    let slots = program.slots;
    let scratch_f = (slots.f + slots.i + slots.b) as u32;
    let layout = Locals {
        f: 0,
        i: slots.f as u32,
        b: (slots.f + slots.i) as u32,
        sf: scratch_f,
        si: scratch_f + SCRATCH_F,
        sb: scratch_f + SCRATCH_F + SCRATCH_I,
    };
    let total_locals = u64::from(layout.sb) + u64::from(SCRATCH_B);
    if total_locals > MAX_LOCALS {
        return Err(format!(
            "{total_locals} locals; a compiled function may have {MAX_LOCALS}"
        ));
    }
    let mut func = Function::new([
        (slots.f as u32, ValType::F64),
        (slots.i as u32, ValType::I64),
        (slots.b as u32, ValType::I32),
        (SCRATCH_F, ValType::F64),
        (SCRATCH_I, ValType::I64),
        (SCRATCH_B, ValType::I32),
    ]);
    let mut g = Gen {
        sink: func.instructions(),
        l: layout,
        out_base: 8 * components.len() as u64,
        outputs: &program.outputs,
        reads: Vec::new(),
        slot_of: HashMap::new(),
        sites: Vec::new(),
        component: None,
        depth: 0,
    };
    g.sink.block(BlockType::Result(ValType::I32));
    g.steps(&program.steps)?;
    g.sink.i32_const(0).end().end();
    let (reads, sites) = (g.reads, g.sites);
    if 8 * (components.len() + reads.len()) > abi::PAGE {
        return Err(format!(
            "{} components and {} observations do not fit one page of memory",
            components.len(),
            reads.len()
        ));
    }
    if sites.len() >= i32::MAX as usize {
        return Err("too many failure sites".into());
    }
    Ok(Generated {
        bytes: module(&func),
        reads,
        sites,
        components,
    })
}

/// The module around the one function: math imports, one page of memory, exports.
fn module(func: &Function) -> Vec<u8> {
    let mut types = TypeSection::new();
    types.ty().function([ValType::F64], [ValType::F64]); // 0: unary
    types
        .ty()
        .function([ValType::F64, ValType::F64], [ValType::F64]); // 1: binary
    types
        .ty()
        .function([ValType::I64, ValType::I64], [ValType::I64, ValType::I32]); // 2: ipow
    types.ty().function([], [ValType::I32]); // 3: the entry point
    let mut imports = ImportSection::new();
    let mut count = 0u32;
    for import in abi::imports() {
        let ty = match import {
            Import::Unary(_) => 0,
            Import::Binary(_) => 1,
            Import::IntPow => 2,
        };
        imports.import(abi::MATH_MODULE, import.name(), EntityType::Function(ty));
        count += 1;
    }
    let mut functions = FunctionSection::new();
    functions.function(3);
    let mut memories = MemorySection::new();
    memories.memory(MemoryType {
        minimum: 1,
        maximum: Some(1),
        memory64: false,
        shared: false,
        page_size_log2: None,
    });
    let mut exports = ExportSection::new();
    exports.export(abi::ENTRY, ExportKind::Func, count);
    exports.export(abi::MEMORY, ExportKind::Memory, 0);
    let mut code = CodeSection::new();
    code.function(func);
    let mut m = Module::new();
    m.section(&types)
        .section(&imports)
        .section(&functions)
        .section(&memories)
        .section(&exports)
        .section(&code);
    m.finish()
}

/// Scratch locals of each type (used only between evaluating operands and pushing a result).
const SCRATCH_F: u32 = 3;
const SCRATCH_I: u32 = 3;
const SCRATCH_B: u32 = 1;
/// wasmtime's limit on the locals of one function.
const MAX_LOCALS: u64 = 50_000;

/// Where the typed slots and the scratch locals start.
#[derive(Debug, Clone, Copy)]
struct Locals {
    f: u32,
    i: u32,
    b: u32,
    sf: u32,
    si: u32,
    sb: u32,
}

fn mem(offset: u64) -> MemArg {
    MemArg {
        offset,
        align: 3,
        memory_index: 0,
    }
}

struct Gen<'a> {
    sink: InstructionSink<'a>,
    l: Locals,
    /// Byte offset of observation slot 0 (components come first).
    out_base: u64,
    outputs: &'a [Output],
    reads: Vec<usize>,
    slot_of: HashMap<usize, u64>,
    sites: Vec<Site>,
    component: Option<usize>,
    /// Structured blocks open inside the status block (the `br` depth to leave it).
    depth: u32,
}

type R = Result<(), Refused>;

impl Gen<'_> {
    /// Pushes observation `index` as an f64.
    fn obs(&mut self, index: usize) {
        let next = self.reads.len() as u64;
        let slot = *self.slot_of.entry(index).or_insert(next);
        if slot == next {
            self.reads.push(index);
        }
        self.sink
            .i32_const(0)
            .f64_load(mem(self.out_base + 8 * slot));
    }

    /// A new failure site of the current component; returns its status code.
    fn site(
        &mut self,
        kind: EvalErrorKind,
        message: &str,
        pos: LineCol,
        component: Option<usize>,
    ) -> i32 {
        self.sites.push(Site {
            kind,
            message: message.to_string(),
            pos,
            component,
        });
        self.sites.len() as i32
    }

    /// Consumes an i32 condition; when it is true, leaves with the status of a new site.
    fn fail_if(&mut self, kind: EvalErrorKind, message: &str, pos: LineCol) {
        let code = self.site(kind, message, pos, self.component);
        self.sink.if_(BlockType::Empty);
        self.sink.i32_const(code).br(self.depth + 1).end();
    }

    /// Opens an `if` with a result (for branches and short-circuits).
    fn open_if(&mut self, ty: BlockType) {
        self.sink.if_(ty);
        self.depth += 1;
    }

    fn close_if(&mut self) {
        self.sink.end();
        self.depth -= 1;
    }

    fn steps(&mut self, steps: &[Step]) -> R {
        for s in steps {
            self.step(s)?;
        }
        Ok(())
    }

    fn step(&mut self, s: &Step) -> R {
        match s {
            Step::F(slot, f) => {
                self.f(f)?;
                self.sink.local_set(self.l.f + *slot as u32);
            }
            Step::I(slot, i) => {
                self.i(i)?;
                self.sink.local_set(self.l.i + *slot as u32);
            }
            Step::B(slot, b) => {
                self.b(b)?;
                self.sink.local_set(self.l.b + *slot as u32);
            }
            Step::If(c, a, b) => {
                self.b(c)?;
                self.open_if(BlockType::Empty);
                self.steps(a)?;
                self.sink.else_();
                self.steps(b)?;
                self.close_if();
            }
            Step::Fail(fault) => {
                let code = self.site(fault.kind, &fault.message, fault.pos, self.component);
                self.sink.i32_const(code).br(self.depth);
            }
            Step::Enter(k) => self.component = *k,
            Step::Check(k) => {
                let output = &self.outputs[*k];
                let (slot, pos) = (output.slot, output.pos);
                let v = self.l.sf;
                self.sink
                    .i32_const(0)
                    .local_get(self.l.f + slot as u32)
                    .local_tee(v)
                    .f64_store(mem(8 * *k as u64));
                // Not finite: |v| < inf is false for NaN and both infinities.
                self.sink
                    .local_get(v)
                    .f64_abs()
                    .f64_const(f64::INFINITY.into())
                    .f64_lt()
                    .i32_eqz();
                let code = self.site(
                    EvalErrorKind::NonFinite,
                    "non-finite component",
                    pos,
                    Some(*k),
                );
                self.sink.if_(BlockType::Empty);
                self.sink.i32_const(code).br(self.depth + 1).end();
            }
        }
        Ok(())
    }

    fn f(&mut self, n: &F) -> R {
        match n {
            F::Const(v) => {
                self.sink.f64_const((*v).into());
            }
            F::Obs(i) => self.obs(*i),
            F::Local(s) => {
                self.sink.local_get(self.l.f + *s as u32);
            }
            F::FromInt(i) => {
                self.i(i)?;
                self.sink.f64_convert_i64_s();
            }
            F::Neg(x) => {
                self.f(x)?;
                self.sink.f64_neg();
            }
            F::Bin(op, x, y) => {
                self.f(x)?;
                self.f(y)?;
                match op {
                    FOp::Add => self.sink.f64_add(),
                    FOp::Sub => self.sink.f64_sub(),
                    FOp::Mul => self.sink.f64_mul(),
                    FOp::Div => self.sink.f64_div(),
                    op => self.sink.call(abi::index(Import::Binary(*op))),
                };
            }
            F::Call1(u, x) => {
                self.f(x)?;
                match u {
                    Unary::Abs => {
                        self.sink.f64_abs();
                    }
                    Unary::Sqrt => {
                        self.sink.f64_sqrt();
                    }
                    Unary::Floor => {
                        self.sink.f64_floor();
                    }
                    Unary::Ceil => {
                        self.sink.f64_ceil();
                    }
                    Unary::Trunc => {
                        self.sink.f64_trunc();
                    }
                    Unary::Round => self.round(),
                    Unary::Fract => {
                        // Rust's `fract`: `x - x.trunc()`.
                        let x = self.l.sf;
                        self.sink.local_tee(x).local_get(x).f64_trunc().f64_sub();
                    }
                    u => {
                        self.sink.call(abi::index(Import::Unary(*u)));
                    }
                }
            }
            F::Min(x, y) | F::Max(x, y) => {
                let (a, b) = (self.l.sf, self.l.sf + 1);
                self.f(x)?;
                self.f(y)?;
                // Rhai: `if x <= y { x } else { y }` / `if x >= y { x } else { y }`.
                self.sink.local_set(b).local_set(a);
                self.sink
                    .local_get(a)
                    .local_get(b)
                    .local_get(a)
                    .local_get(b);
                if matches!(n, F::Min(..)) {
                    self.sink.f64_le();
                } else {
                    self.sink.f64_ge();
                }
                self.sink.select();
            }
            F::Clamp(args) => {
                let [x, lo, hi] = &**args;
                self.f(x)?;
                self.f(lo)?;
                self.rust_minmax(false);
                self.f(hi)?;
                self.rust_minmax(true);
            }
            F::If(c, x, y) => {
                self.b(c)?;
                self.open_if(BlockType::Result(ValType::F64));
                self.f(x)?;
                self.sink.else_();
                self.f(y)?;
                self.close_if();
            }
        }
        Ok(())
    }

    /// Rust's `f64::round` (half away from zero): `t = trunc(x)`, then one step away
    /// from zero when the (exact) fraction is at least one half.
    fn round(&mut self) {
        let (x, t) = (self.l.sf, self.l.sf + 1);
        self.sink.local_tee(x).f64_trunc().local_set(t);
        self.sink
            .local_get(t)
            .f64_const(1.0.into())
            .local_get(x)
            .f64_copysign()
            .f64_add();
        self.sink.local_get(t);
        self.sink
            .local_get(x)
            .local_get(t)
            .f64_sub()
            .f64_abs()
            .f64_const(0.5.into())
            .f64_ge();
        self.sink.select();
    }

    /// Rust's `a.max(b)` / `a.min(b)` on x86-64 (what the interpreter's `clamp` runs):
    /// `b` when `a` is NaN or `b` is strictly greater (smaller), else `a` — ties,
    /// signed zeros included, give `a`.
    fn rust_minmax(&mut self, min: bool) {
        let (a, b) = (self.l.sf, self.l.sf + 1);
        self.sink.local_set(b).local_set(a);
        self.sink.local_get(b).local_get(a);
        self.sink.local_get(b).local_get(a);
        if min {
            self.sink.f64_lt();
        } else {
            self.sink.f64_gt();
        }
        self.sink.local_get(a).local_get(a).f64_ne().i32_or();
        self.sink.select();
    }

    /// Rhai's float comparison (see `lowered::float_cmp`), on the two f64 operands.
    fn float_cmp(&mut self, c: Cmp) {
        let (x, y, m) = (self.l.sf, self.l.sf + 1, self.l.sf + 2);
        self.sink.local_set(y).local_set(x);
        // m = if x * y == 0 { 1 } else { |x|.max(|y|) }
        self.sink.f64_const(1.0.into());
        self.sink.local_get(y).f64_abs().local_get(x).f64_abs();
        self.sink
            .local_get(y)
            .f64_abs()
            .local_get(x)
            .f64_abs()
            .f64_gt();
        self.sink
            .local_get(x)
            .local_get(x)
            .f64_ne()
            .i32_or()
            .select();
        self.sink
            .local_get(x)
            .local_get(y)
            .f64_mul()
            .f64_const(0.0.into())
            .f64_eq()
            .select()
            .local_set(m);
        // When m == 0 the answer is fixed; otherwise the scaled difference decides.
        let at_zero = matches!(c, Cmp::Eq | Cmp::Ge | Cmp::Le);
        self.sink.i32_const(i32::from(at_zero));
        let eps = f64::EPSILON;
        let (lhs, rhs) = match c {
            Cmp::Eq | Cmp::Ne | Cmp::Gt | Cmp::Ge => (x, y),
            Cmp::Lt | Cmp::Le => (y, x),
        };
        self.sink.local_get(lhs).local_get(rhs).f64_sub();
        if matches!(c, Cmp::Eq | Cmp::Ne) {
            self.sink.f64_abs();
        }
        self.sink.local_get(m).f64_div();
        match c {
            Cmp::Eq => self.sink.f64_const(eps.into()).f64_le(),
            Cmp::Ne | Cmp::Gt | Cmp::Lt => self.sink.f64_const(eps.into()).f64_gt(),
            Cmp::Ge | Cmp::Le => self.sink.f64_const((-eps).into()).f64_gt(),
        };
        self.sink
            .local_get(m)
            .f64_const(0.0.into())
            .f64_eq()
            .select();
    }

    fn i(&mut self, n: &I) -> R {
        let a = self.l.si;
        match n {
            I::Const(v) => {
                self.sink.i64_const(*v);
            }
            I::Obs(i) => {
                // Rust's `as i64`: saturating, NaN to 0.
                self.obs(*i);
                self.sink.i64_trunc_sat_f64_s();
            }
            I::Local(s) => {
                self.sink.local_get(self.l.i + *s as u32);
            }
            I::Neg(x, pos) => {
                self.i(x)?;
                self.sink.local_tee(a).i64_const(i64::MIN).i64_eq();
                self.fail_if(EvalErrorKind::Arithmetic, messages::NEGATION, *pos);
                self.sink.i64_const(0).local_get(a).i64_sub();
            }
            I::Abs(x, pos) => {
                self.i(x)?;
                self.sink.local_tee(a).i64_const(i64::MIN).i64_eq();
                self.fail_if(EvalErrorKind::Arithmetic, messages::ABS, *pos);
                self.sink.i64_const(0).local_get(a).i64_sub().local_get(a);
                self.sink.local_get(a).i64_const(0).i64_lt_s().select();
            }
            I::Bin(IOp::Pow, x, y, pos) => {
                self.i(x)?;
                self.i(y)?;
                let ok = self.l.sb;
                self.sink.call(abi::index(Import::IntPow));
                self.sink.local_set(ok).local_set(a);
                self.sink.local_get(ok).i32_eqz();
                self.fail_if(EvalErrorKind::Arithmetic, messages::POWER, *pos);
                self.sink.local_get(a);
            }
            I::Bin(op, x, y, pos) => {
                self.i(x)?;
                self.i(y)?;
                self.sink.local_set(self.l.si + 1).local_set(a);
                self.checked(*op, *pos);
            }
            I::Min(x, y) | I::Max(x, y) => {
                self.i(x)?;
                self.i(y)?;
                self.int_minmax(matches!(n, I::Min(..)));
            }
            I::Clamp(args) => {
                let [x, lo, hi] = &**args;
                self.i(x)?;
                self.i(lo)?;
                self.int_minmax(false);
                self.i(hi)?;
                self.int_minmax(true);
            }
            I::Sign(x) => {
                // `signum`: (x > 0) - (x < 0).
                self.i(x)?;
                self.sink
                    .local_tee(a)
                    .i64_const(0)
                    .i64_gt_s()
                    .i64_extend_i32_u();
                self.sink
                    .local_get(a)
                    .i64_const(0)
                    .i64_lt_s()
                    .i64_extend_i32_u();
                self.sink.i64_sub();
            }
            I::SignF(x, pos) => {
                // 0 for zeros, a fault for NaN, else 1 or -1.
                let v = self.l.sf;
                self.f(x)?;
                self.sink.local_tee(v).local_get(v).f64_ne();
                self.fail_if(EvalErrorKind::Arithmetic, messages::SIGN_OF_NAN, *pos);
                // select(a, b, c) is `if c { a } else { b }`.
                self.sink.i64_const(0);
                self.sink.i64_const(1).i64_const(-1);
                self.sink
                    .local_get(v)
                    .f64_const(0.0.into())
                    .f64_gt()
                    .select();
                self.sink
                    .local_get(v)
                    .f64_const(0.0.into())
                    .f64_eq()
                    .select();
            }
            I::ToInt(x, pos) => {
                // A fault beyond the int range (NaN passes and becomes 0).
                let v = self.l.sf;
                self.f(x)?;
                self.sink
                    .local_tee(v)
                    .f64_const((i64::MAX as f64).into())
                    .f64_gt();
                self.sink
                    .local_get(v)
                    .f64_const((i64::MIN as f64).into())
                    .f64_lt()
                    .i32_or();
                self.fail_if(EvalErrorKind::Arithmetic, messages::TO_INT, *pos);
                self.sink.local_get(v).f64_trunc().i64_trunc_sat_f64_s();
            }
            I::If(c, x, y) => {
                self.b(c)?;
                self.open_if(BlockType::Result(ValType::I64));
                self.i(x)?;
                self.sink.else_();
                self.i(y)?;
                self.close_if();
            }
        }
        Ok(())
    }

    fn int_minmax(&mut self, min: bool) {
        let (a, b) = (self.l.si, self.l.si + 1);
        self.sink.local_set(b).local_set(a);
        self.sink
            .local_get(a)
            .local_get(b)
            .local_get(a)
            .local_get(b);
        if min {
            self.sink.i64_le_s();
        } else {
            self.sink.i64_ge_s();
        }
        self.sink.select();
    }

    /// A checked integer operation on the scratch operands `a` and `b`; pushes the result.
    fn checked(&mut self, op: IOp, pos: LineCol) {
        let (a, b, r) = (self.l.si, self.l.si + 1, self.l.si + 2);
        let overflow = messages::OVERFLOW;
        match op {
            // A host call (see `I::Bin(IOp::Pow, ..)`), never emitted here.
            IOp::Pow => {}
            IOp::Add | IOp::Sub => {
                self.sink.local_get(a).local_get(b);
                if matches!(op, IOp::Add) {
                    // Overflow iff both operands differ in sign from the result.
                    self.sink.i64_add().local_set(r);
                    self.sink.local_get(a).local_get(r).i64_xor();
                    self.sink.local_get(b).local_get(r).i64_xor();
                } else {
                    // Overflow iff the operands differ in sign and the result's sign is b's.
                    self.sink.i64_sub().local_set(r);
                    self.sink.local_get(a).local_get(b).i64_xor();
                    self.sink.local_get(a).local_get(r).i64_xor();
                }
                self.sink.i64_and().i64_const(0).i64_lt_s();
                self.fail_if(EvalErrorKind::Arithmetic, overflow, pos);
                self.sink.local_get(r);
            }
            IOp::Mul => {
                self.sink.local_get(a).local_get(b).i64_mul().local_set(r);
                // a == -1: overflow iff b == MIN. a == 0: none. Otherwise r / a != b.
                self.sink.local_get(a).i64_const(-1).i64_eq();
                self.sink
                    .local_get(b)
                    .i64_const(i64::MIN)
                    .i64_eq()
                    .i32_and();
                self.sink.local_get(r);
                self.sink.local_get(a).i64_const(1);
                self.ok_divisor(a);
                self.sink.select().i64_div_s().local_get(b).i64_ne();
                self.ok_divisor(a);
                self.sink.i32_and().i32_or();
                self.fail_if(EvalErrorKind::Arithmetic, overflow, pos);
                self.sink.local_get(r);
            }
            IOp::Div | IOp::Rem => {
                let by_zero = if matches!(op, IOp::Div) {
                    messages::DIVISION_BY_ZERO
                } else {
                    messages::MODULO_BY_ZERO
                };
                self.sink.local_get(b).i64_eqz();
                self.fail_if(EvalErrorKind::Arithmetic, by_zero, pos);
                self.sink.local_get(a).i64_const(i64::MIN).i64_eq();
                self.sink.local_get(b).i64_const(-1).i64_eq().i32_and();
                self.fail_if(EvalErrorKind::Arithmetic, overflow, pos);
                self.sink.local_get(a).local_get(b);
                if matches!(op, IOp::Div) {
                    self.sink.i64_div_s();
                } else {
                    self.sink.i64_rem_s();
                }
            }
        }
    }

    /// Pushes `local ∉ {0, -1}` (a divisor that can neither trap nor overflow).
    fn ok_divisor(&mut self, local: u32) {
        self.sink.local_get(local).i64_const(0).i64_ne();
        self.sink.local_get(local).i64_const(-1).i64_ne().i32_and();
    }

    fn b(&mut self, n: &B) -> R {
        match n {
            B::Const(v) => {
                self.sink.i32_const(i32::from(*v));
            }
            B::Obs(i) => {
                self.obs(*i);
                self.sink.f64_const(0.0.into()).f64_ne();
            }
            B::Local(s) => {
                self.sink.local_get(self.l.b + *s as u32);
            }
            B::Not(x) => {
                self.b(x)?;
                self.sink.i32_eqz();
            }
            B::And(x, y) => {
                self.b(x)?;
                self.open_if(BlockType::Result(ValType::I32));
                self.b(y)?;
                self.sink.else_().i32_const(0);
                self.close_if();
            }
            B::Or(x, y) => {
                self.b(x)?;
                self.open_if(BlockType::Result(ValType::I32));
                self.sink.i32_const(1).else_();
                self.b(y)?;
                self.close_if();
            }
            B::CmpF(c, x, y) => {
                self.f(x)?;
                self.f(y)?;
                self.float_cmp(*c);
            }
            B::CmpI(c, x, y) => {
                self.i(x)?;
                self.i(y)?;
                match c {
                    Cmp::Eq => self.sink.i64_eq(),
                    Cmp::Ne => self.sink.i64_ne(),
                    Cmp::Lt => self.sink.i64_lt_s(),
                    Cmp::Le => self.sink.i64_le_s(),
                    Cmp::Gt => self.sink.i64_gt_s(),
                    Cmp::Ge => self.sink.i64_ge_s(),
                };
            }
            B::CmpBool(c, x, y) => {
                self.b(x)?;
                self.b(y)?;
                match c {
                    Cmp::Eq => self.sink.i32_eq(),
                    Cmp::Ne => self.sink.i32_ne(),
                    Cmp::Lt => self.sink.i32_lt_u(),
                    Cmp::Le => self.sink.i32_le_u(),
                    Cmp::Gt => self.sink.i32_gt_u(),
                    Cmp::Ge => self.sink.i32_ge_u(),
                };
            }
            B::TestF(t, x) => {
                let v = self.l.sf;
                self.f(x)?;
                match t {
                    FTest::Nan => {
                        self.sink.local_tee(v).local_get(v).f64_ne();
                    }
                    FTest::Finite => {
                        self.sink.f64_abs().f64_const(f64::INFINITY.into()).f64_lt();
                    }
                    FTest::Infinite => {
                        self.sink.f64_abs().f64_const(f64::INFINITY.into()).f64_eq();
                    }
                    FTest::Zero => {
                        self.sink.f64_const(0.0.into()).f64_eq();
                    }
                }
            }
            B::TestI(t, x) => {
                self.i(x)?;
                match t {
                    ITest::Zero => {
                        self.sink.i64_eqz();
                    }
                    ITest::Odd => {
                        self.sink.i64_const(2).i64_rem_s().i64_const(0).i64_ne();
                    }
                    ITest::Even => {
                        self.sink.i64_const(2).i64_rem_s().i64_eqz();
                    }
                }
            }
            B::If(c, x, y) => {
                self.b(c)?;
                self.open_if(BlockType::Result(ValType::I32));
                self.b(x)?;
                self.sink.else_();
                self.b(y)?;
                self.close_if();
            }
        }
        Ok(())
    }
}

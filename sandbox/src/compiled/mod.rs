//! Rhai rewards compiled to WebAssembly.
//!
//! A Rhai reward that lowers (see `lowered`: statements, early returns, maps and
//! arrays, unrolled loops, `switch`, methods, maths functions, helpers inlined) is
//! compiled once more: its typed steps and trees become one WebAssembly function,
//! which wasmtime compiles to native code. The lowered form defines the subset and
//! its exact semantics; a script that does not lower is simply not compiled, and
//! [`crate::RewardProgram::not_compiled`] says why.
//!
//! # The ABI of compiled modules
//!
//! Compiled modules are generated here, never received from outside, and differ from
//! the hand-written ABI of [`crate::wasm_runtime`]:
//!
//! * one page of linear memory, exported as `memory`, fixed (minimum = maximum = 1):
//!   component `k` is the f64 at byte `8 k`; after the components, observation slot
//!   `s` is the f64 at `8 (components + s)`. Slots are the registry variables the
//!   script reads, in the order the code first reads them; the host copies only those.
//! * `(export "reward" (func (result i32)))`: the status. `0` is success (the
//!   components are in memory); `k > 0` names failure site `k - 1` — an integer
//!   fault (class `arithmetic`), a non-finite component (class `non-finite`), or a
//!   path Rhai fails on (calls nested too deep, an index out of bounds, `throw`),
//!   with the message, position and component of the lowered evaluator. Checks are
//!   emitted inline and branch out; nothing traps on script input.
//! * imports, all from module `math` (see `abi::imports`): the float functions
//!   WebAssembly has no exact instruction for, `(f64) -> f64`; `pow rem atan2 hypot
//!   log: (f64, f64) -> f64`; `ipow: (i64, i64) -> (i64, i32)`, Rhai's checked int
//!   power. They are host functions running the very Rust functions (`f64::exp`,
//!   `f64::powf`, `%`, `i64::checked_pow`, ...) the interpreter calls, so results are
//!   bit-identical; a polynomial in WebAssembly would be faster only by a few
//!   nanoseconds and would differ from the platform's libm in the last bits. Exact
//!   IEEE operations (`sqrt`, `floor`, `ceil`, `trunc`, `abs`) are WebAssembly
//!   instructions; `round`, `fract`, `min`, `max`, `clamp`, `sign`, `to_int` and Rhai's
//!   relative-epsilon float comparisons are emitted as the comparisons and selects
//!   their Rust code performs.
//!
//! # Why no fuel
//!
//! The generated code has no loops (no `loop` instruction is ever emitted: loops are
//! unrolled), no recursion (helpers are inlined; the only calls are to the leaf host
//! functions above) and no `memory.grow`: every instruction runs at most once per
//! evaluation, so an evaluation is bounded by the size of the code, which the
//! lowering bounds (60 000 units of work after unrolling and inlining). Fuel would only slow every evaluation, so
//! compiled modules run on their own wasmtime engine without fuel; the native stack
//! limit (`Limits::wasm_stack_bytes`) and a memory cap still apply, and a trap (a
//! stack overflow on absurdly deep code) is mapped to an error class and the instance
//! rebuilt.
//!
//! # Cache
//!
//! Compiling with Cranelift costs a few milliseconds; a run compiles each distinct
//! module once. Modules are cached in process by the SHA-256 of the generated binary
//! (a function of the script, the registry layout and this compiler) and, when
//! [`set_cache_dir`] names a directory (or `OGR_COMPILED_CACHE` does), on disk as
//! `Module::serialize` output. A cached file is native code: the directory must be
//! as trusted as the `ogr` binary itself. Files carry a SHA-256 trailer, so a torn or
//! corrupted file is recompiled rather than loaded.

mod cache;
pub(crate) use cache::engine as fuel_free_engine;
mod codegen;
mod runtime;

pub use cache::{cache_counts, clear_memory_cache, set_cache_dir, CacheCounts, CACHE_DIR_ENV};
pub(crate) use runtime::CompiledReward;

/// The names and constants of the compiled-module ABI.
pub(crate) mod abi {
    use crate::lowered::ir::{FOp, Unary};

    /// The exported entry point: `(func (result i32))`, the status.
    pub const ENTRY: &str = "reward";
    /// The exported linear memory.
    pub const MEMORY: &str = "memory";
    /// The module the maths functions are imported from.
    pub const MATH_MODULE: &str = "math";
    /// The bytes of the one page of memory (the slot page of `wasm_page`).
    pub(crate) use crate::wasm_page::PAGE;
    /// The import running Rhai's checked int power: `(i64, i64) -> (i64, i32)`, the
    /// value and whether it is valid.
    pub const IPOW: &str = "ipow";

    /// One imported maths function.
    #[derive(Debug, Clone, Copy, PartialEq, Eq)]
    pub enum Import {
        /// `(f64) -> f64`: a float function WebAssembly has no exact instruction for.
        Unary(Unary),
        /// `(f64, f64) -> f64`.
        Binary(FOp),
        /// [`IPOW`].
        IntPow,
    }

    impl Import {
        /// The import's name in [`MATH_MODULE`].
        pub fn name(self) -> &'static str {
            match self {
                Self::Unary(u) => u.name(),
                Self::Binary(op) => FOp::IMPORTED
                    .iter()
                    .find(|(o, _)| *o == op)
                    .map_or("?", |(_, n)| n),
                Self::IntPow => IPOW,
            }
        }
    }

    /// Every import, in import (function index) order.
    pub fn imports() -> impl Iterator<Item = Import> {
        Unary::ALL
            .into_iter()
            .filter(|u| !u.is_exact_in_wasm())
            .map(Import::Unary)
            .chain(FOp::IMPORTED.into_iter().map(|(op, _)| Import::Binary(op)))
            .chain(std::iter::once(Import::IntPow))
    }

    /// The function index of `import`.
    pub fn index(import: Import) -> u32 {
        imports()
            .position(|i| i == import)
            .map_or(u32::MAX, |i| i as u32)
    }
}

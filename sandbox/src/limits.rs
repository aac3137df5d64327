//! Resource limits for untrusted reward code.
//!
//! Every limit has a safe default; a run may tighten or loosen them in its
//! configuration. A limit hit is an [`EvalError`](crate::EvalError) of the
//! matching class, never a crash of the host.

use serde::{Deserialize, Serialize};
use std::time::Duration;

/// Limits applied to every reward program (Rhai and WebAssembly alike where they apply).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Limits {
    /// Rhai: operations per evaluation (each expression node counts one).
    pub max_operations: u64,
    /// Rhai: mean operations per evaluation over the recorded frames a script is
    /// checked on (counted by the interpreter, whatever form the script runs in): a
    /// reward within `max_operations` on every step may still cost every training step
    /// and every audit that much. See `trial`.
    pub max_mean_operations: u64,
    /// Rhai: nesting depth of function calls.
    pub max_call_depth: usize,
    /// Rhai: nesting depth of expressions at global level.
    pub max_expr_depth: usize,
    /// Rhai: nesting depth of expressions inside functions.
    pub max_fn_expr_depth: usize,
    /// Rhai: length of any string, in bytes.
    pub max_string_len: usize,
    /// Rhai: number of elements of any array.
    pub max_array_len: usize,
    /// Rhai: number of entries of any object map.
    pub max_map_len: usize,
    /// Rhai: number of functions a script may define.
    pub max_functions: usize,
    /// Rhai: number of variables alive at once.
    pub max_variables: usize,
    /// Both: size of the script source (or module binary), in bytes.
    pub max_source_bytes: usize,
    /// Both: wall-clock time of one evaluation (and, for WebAssembly that is metered,
    /// of one instantiation), in milliseconds.
    pub wall_clock_ms: u64,
    /// Both: lines kept from `print` / `debug` (later lines are counted, not kept).
    pub max_log_lines: usize,
    /// Both: characters kept of one logged line.
    pub max_log_line_len: usize,
    /// WebAssembly: fuel per evaluation (about one unit per instruction).
    pub wasm_fuel: u64,
    /// WebAssembly: mean fuel per evaluation over the recorded frames a module is
    /// checked on (a module statically bounded within it counts its bound).
    pub wasm_max_mean_fuel: u64,
    /// WebAssembly: linear memory, in bytes.
    pub wasm_memory_bytes: usize,
    /// WebAssembly: native stack the module may use, in bytes.
    pub wasm_stack_bytes: usize,
    /// WebAssembly, checked before compiling (see `wasm_limits`): functions, imported
    /// and defined.
    pub wasm_max_functions: usize,
    /// WebAssembly, before compiling: locals declared in one function body.
    pub wasm_max_locals: usize,
    /// WebAssembly, before compiling: `block`/`loop`/`if` nesting depth in one body.
    pub wasm_max_nesting: usize,
    /// WebAssembly, before compiling: a body's declared locals times its nesting depth
    /// (the SSA builder's cost grows with both: every local live in a loop gets a
    /// value at each enclosing loop header).
    pub wasm_max_locals_nesting: usize,
    /// WebAssembly, before compiling: size of one function body, in bytes.
    pub wasm_max_body_bytes: usize,
    /// WebAssembly, before compiling: the tables' initial size, and separately the
    /// entries of all element segments.
    pub wasm_max_table_entries: usize,
    /// WebAssembly, before compiling: data segments.
    pub wasm_max_data_segments: usize,
    /// WebAssembly, before compiling: function types.
    pub wasm_max_types: usize,
    /// WebAssembly, before compiling: globals.
    pub wasm_max_globals: usize,
}

impl Default for Limits {
    fn default() -> Self {
        Self {
            max_operations: 100_000,
            max_mean_operations: 5_000,
            max_call_depth: 16,
            // Rhai counts every operator of a chain (`a + b + c` is depth 2): 256
            // admits a 200-term sum, and bounds the parser's recursion on nesting.
            max_expr_depth: 256,
            max_fn_expr_depth: 256,
            max_string_len: 4 * 1024,
            max_array_len: 1024,
            max_map_len: 256,
            max_functions: 64,
            max_variables: 256,
            max_source_bytes: 256 * 1024,
            wall_clock_ms: 50,
            max_log_lines: 64,
            max_log_line_len: 256,
            wasm_fuel: 1_000_000,
            wasm_max_mean_fuel: 50_000,
            wasm_memory_bytes: 16 * 1024 * 1024,
            wasm_stack_bytes: 256 * 1024,
            wasm_max_functions: 1_000,
            wasm_max_locals: 2_000,
            wasm_max_nesting: 100,
            wasm_max_locals_nesting: 5_000,
            wasm_max_body_bytes: 128 * 1024,
            wasm_max_table_entries: 10_000,
            wasm_max_data_segments: 1_000,
            wasm_max_types: 1_000,
            wasm_max_globals: 1_000,
        }
    }
}

impl Limits {
    /// The wall-clock guard as a [`Duration`].
    pub fn wall_clock(&self) -> Duration {
        Duration::from_millis(self.wall_clock_ms)
    }
}

//! The wall-clock deadline of metered WebAssembly.
//!
//! Fuel counts instructions, and wasmtime charges an instruction that works on a
//! length (`memory.fill` of 16 MiB, say) per byte or entry
//! (`sandbox/tests/trial.rs::bulk_operations_cost_their_length_in_the_mean_cost`); but
//! a unit of fuel is not a unit of time (a byte of `memory.fill` is far cheaper than a
//! call), so fuel alone does not bound an evaluation's time. Engines that meter fuel also enable wasmtime's
//! epoch interruption: one background thread advances their epoch every [`TICK`], and
//! each store is given a deadline of [`Limits::wall_clock_ms`] in ticks before it is
//! instantiated (start functions included) and before every call. Code that runs past
//! it traps with `Trap::Interrupt`, an error of class `timeout`. The check costs a load
//! and a compare at function entries and loop heads, only on metered engines.

use crate::limits::Limits;
use std::sync::{Mutex, OnceLock};
use std::time::Duration;
use wasmtime::{Engine, Store};

/// How often the epoch of every metered engine advances.
pub(crate) const TICK: Duration = Duration::from_millis(1);

/// The engines whose epochs the clock thread advances.
fn ticked() -> &'static Mutex<Vec<Engine>> {
    static ENGINES: OnceLock<Mutex<Vec<Engine>>> = OnceLock::new();
    ENGINES.get_or_init(|| {
        let spawned = std::thread::Builder::new()
            .name("ogr-wasm-clock".into())
            .spawn(|| loop {
                std::thread::sleep(TICK);
                if let Some(Ok(engines)) = ENGINES.get().map(Mutex::lock) {
                    engines.iter().for_each(Engine::increment_epoch);
                }
            });
        // Without the thread no deadline ever passes, and fuel still bounds the
        // instruction count; the engine stays usable.
        drop(spawned);
        Mutex::new(Vec::new())
    })
}

/// Starts advancing `engine`'s epoch (an engine configured with epoch interruption).
pub(crate) fn tick(engine: &Engine) {
    if let Ok(mut engines) = ticked().lock() {
        engines.push(engine.clone());
    }
}

/// Gives `store` the wall-clock deadline of one evaluation (or instantiation).
pub(crate) fn arm<T>(store: &mut Store<T>, limits: &Limits) {
    let ticks = limits.wall_clock_ms.div_ceil(TICK.as_millis() as u64) + 1;
    store.set_epoch_deadline(ticks);
    store.epoch_deadline_trap();
}

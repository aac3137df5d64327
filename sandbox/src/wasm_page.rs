//! A fixed page of WebAssembly linear memory that the host reads and writes between
//! calls, without going through the store, and the layout both reward runtimes give it.
//!
//! `Memory::data_mut` costs a store lookup per call (about 20 ns for the example
//! reward's 14 reads and 8 components, more than the reward itself), so both reward
//! runtimes (the compiled Rhai rewards and hand-written modules) keep the base pointer
//! of their slot memory instead.

use std::ptr::NonNull;
use wasmtime::{AsContext, Memory};

/// The bytes of the one fixed page of slot memory (one WebAssembly page).
pub(crate) const PAGE: usize = 65_536;

/// The most f64 slots (observations and components together) the page holds.
pub(crate) const MAX_SLOTS: usize = PAGE / 8;

/// The name a rewritten hand-written module exports its slot page under (see
/// `wasm_rewrite`); a module that exports this name itself is refused.
pub const SLOTS_EXPORT: &str = "__ogr_slots";

/// f64 slots in one fixed memory, addressed by slot number (byte `8 k`).
///
/// Sound because:
///
/// * the memory is fixed (minimum = maximum, checked by [`Page::new`]), so it can never
///   grow, never moves and is never freed while its store lives;
/// * [`Page::new`] checks that the `slots` used lie inside it, and every access is
///   checked against `slots`;
/// * the caller of [`Page::new`] keeps the page next to the store that owns the memory
///   and drops it with that store, and touches it only between calls into WebAssembly
///   (from methods taking `&mut` of the owner of both), so no WebAssembly runs at the
///   same time and no Rust reference to the bytes exists.
#[derive(Clone, Copy)]
pub(crate) struct Page {
    base: NonNull<u8>,
    slots: usize,
}

// SAFETY: the pointer is into memory owned by the store kept next to it; it crosses
// threads only together with that store (which is `Send` and `Sync`), and it is only
// dereferenced through `&mut` of their owner.
unsafe impl Send for Page {}
// SAFETY: as above; shared references never dereference it.
unsafe impl Sync for Page {}

impl Page {
    /// The first `slots` f64 slots of `memory`, which must be fixed (minimum = maximum),
    /// unshared, 8-byte aligned and hold them.
    ///
    /// # Safety
    ///
    /// The page must not be used after the store owning `memory` is dropped, nor while
    /// WebAssembly of that store runs: keep it next to the store, in the same owner,
    /// and use it only from that owner's `&mut self` methods between calls.
    pub(crate) unsafe fn new(
        memory: &Memory,
        store: impl AsContext,
        slots: usize,
    ) -> Result<Self, String> {
        let ty = memory.ty(&store);
        let bytes = slots
            .checked_mul(8)
            .ok_or_else(|| format!("{slots} slots do not fit in a memory"))?;
        if ty.maximum() != Some(ty.minimum()) || ty.is_shared() || memory.data_size(&store) < bytes
        {
            return Err(format!(
                "the slot memory is not one fixed memory holding {slots} slots"
            ));
        }
        let base = NonNull::new(memory.data_ptr(&store))
            .filter(|p| p.as_ptr().align_offset(8) == 0)
            .ok_or_else(|| "the slot memory has no aligned address".to_string())?;
        Ok(Self { base, slots })
    }

    /// Writes f64 slot `k` (ignored outside the slots in use).
    pub(crate) fn write(self, k: usize, v: f64) {
        if k < self.slots {
            // SAFETY: see the type's documentation; `k < slots` and `8 * slots` bytes
            // lie inside the memory (checked by `new`).
            unsafe {
                self.base
                    .as_ptr()
                    .add(8 * k)
                    .cast::<f64>()
                    .write_unaligned(v)
            }
        }
    }

    /// Reads f64 slot `k` (NaN outside the slots in use).
    pub(crate) fn read(self, k: usize) -> f64 {
        if k < self.slots {
            // SAFETY: as in `write`.
            unsafe { self.base.as_ptr().add(8 * k).cast::<f64>().read_unaligned() }
        } else {
            f64::NAN
        }
    }
}

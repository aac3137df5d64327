//! Timing a reward and the frame it reads, for `ogr reward bench` and
//! `examples/corpus.rs`: a typical frame, nanoseconds per evaluation, per
//! `FrameBuilder::fill`, and a Rhai program timed in each of its slower forms.
//! Wall-clock figures: measure on a quiet machine.

use crate::error::EvalError;
use crate::frame::{Frame, FrameBuilder};
use crate::program::RewardProgram;
use crate::registry::{Derivation, Registry, VarIndex};
use std::time::{Duration, Instant};

/// A frame with every variable at its default, or mid-range (rounded down) where it
/// has none.
pub fn typical_frame(registry: &Registry) -> Frame {
    let mut frame = Frame::defaults(registry);
    for (i, v) in registry.variables().iter().enumerate() {
        if v.default.is_none() {
            let mid = v.range.map_or(0.0, |(lo, hi)| ((lo + hi) / 2.0).floor());
            frame.set(VarIndex(i), mid);
        }
    }
    frame
}

/// Runs `f` in batches of 1,000 for about `seconds` (at least 10 ms); nanoseconds per
/// call.
fn ns_per_call<E>(seconds: f64, mut f: impl FnMut() -> Result<(), E>) -> Result<f64, E> {
    let budget = Duration::from_secs_f64(seconds.max(0.01));
    let start = Instant::now();
    let mut n: u64 = 0;
    while start.elapsed() < budget {
        for _ in 0..1000 {
            f()?;
        }
        n += 1000;
    }
    Ok(start.elapsed().as_nanos() as f64 / n as f64)
}

/// Nanoseconds per evaluation of `program` on `frame`, measured for about `seconds`;
/// the first failing evaluation ends the measurement with its error.
pub fn ns_per_eval(
    program: &mut RewardProgram,
    frame: &Frame,
    seconds: f64,
) -> Result<f64, EvalError> {
    let mut sink = 0.0;
    let ns = ns_per_call(seconds, || {
        sink += program.evaluate(frame)?;
        Ok(())
    })?;
    std::hint::black_box(sink);
    Ok(ns)
}

/// Nanoseconds per [`FrameBuilder::fill`] of `registry` from a signal vector of
/// `signal_count` signals (or as many as the registry's sources reach) holding the
/// typical frame's values at the registry's sources, and whether the builder runs
/// every derived variable in lowered form.
pub fn ns_per_fill(
    registry: &Registry,
    signal_count: usize,
    seconds: f64,
) -> Result<(f64, bool), EvalError> {
    let mut builder = FrameBuilder::new(registry)?;
    let typical = typical_frame(registry);
    let sources: Vec<(usize, f64)> = (registry.variables().iter().enumerate())
        .filter_map(|(i, v)| match v.derivation {
            Derivation::Source { index, .. } => Some((index, typical.get(VarIndex(i)))),
            _ => None,
        })
        .collect();
    let len = (sources.iter().map(|&(index, _)| index + 1)).fold(signal_count, usize::max);
    let mut signals = vec![0.0; len];
    for (index, value) in sources {
        signals[index] = value;
    }
    let mut frame = Frame::defaults(registry);
    let ns = ns_per_call(seconds, || builder.fill(&signals, &mut frame))?;
    Ok((ns, builder.is_lowered()))
}

/// `program` timed in the form it runs in and in each slower form it has (a compiled
/// Rhai program: lowered, then interpreted; a lowered one: interpreted), fastest
/// first. The program is left in its slowest form.
pub fn each_form(
    program: &mut RewardProgram,
    frame: &Frame,
    seconds: f64,
) -> Result<Vec<(&'static str, f64)>, EvalError> {
    let mut rows = vec![(
        program.runtime_name(),
        ns_per_eval(program, frame, seconds)?,
    )];
    if program.runtime_name() == "rhai (compiled wasm)" {
        program.force_lowered();
        rows.push((
            program.runtime_name(),
            ns_per_eval(program, frame, seconds)?,
        ));
    }
    if program.runtime_name() == "rhai (lowered)" {
        program.force_interpreter();
        rows.push((
            program.runtime_name(),
            ns_per_eval(program, frame, seconds)?,
        ));
    }
    Ok(rows)
}

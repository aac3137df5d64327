//! `ogr reward audit SCRIPT`: a reward's mean return by outcome on the reference
//! episodes, and whether it orders them right (exit status 4 when not).

use super::script::Reference;
use super::script::{self, load};
use super::Context;
use anyhow::anyhow;
use ogr_engine::audit::audit;
use ogr_sandbox::check_and_compile_on;
use std::path::Path;
use std::process::ExitCode;
use std::time::Instant;

/// Exit status of a reward whose outcomes are out of order.
pub const WRONG_ORDER: u8 = 4;

/// Runs `ogr reward audit`: the script is checked on the library's frames first (as
/// `reward check` does), so one that fails there or costs more than the budget is
/// refused before the whole library is evaluated.
pub fn audit_script(ctx: &Context, script: &Path, on: Reference<'_>) -> anyhow::Result<ExitCode> {
    let controller = on.controller.controller();
    let registry = ctx.load_registry()?;
    let source = load(script)?;
    let limits = script::limits(on.limits)?;
    let t = Instant::now();
    let (library, trial) = script::reference(&registry, &on.scenario, controller)?;
    let recorded = t.elapsed();
    let mut program = match check_and_compile_on(&source, &registry, &limits, &trial) {
        Ok((c, Some(p))) => {
            for w in &c.warnings {
                eprint!(
                    "{}",
                    script::rendered(&source, w).replacen("error: ", "warning: ", 1)
                );
            }
            p
        }
        Ok((c, None)) => {
            let names: Vec<&str> = c.missing.iter().map(|m| m.name.as_str()).collect();
            eprintln!(
                "error: {}: reads variables the registry lacks: {}",
                source.origin,
                names.join(", ")
            );
            return Ok(ExitCode::FAILURE);
        }
        Err(e) => {
            eprint!("{}", script::rendered(&source, &e));
            return Ok(ExitCode::FAILURE);
        }
    };
    let report = audit(&mut program, &registry, &library).map_err(|e| {
        anyhow!(
            "{}: the reward fails on a reference episode: {e}",
            source.origin
        )
    })?;
    let drivers = ogr_engine::audit::ReferenceDriver::ALL.len();
    println!(
        "{}: {} reference episodes ({} tasks × {drivers} drivers, recorded in {:.1} s)\n",
        source.origin,
        library.episodes.len(),
        library.episodes.len() / drivers,
        recorded.as_secs_f64()
    );
    print!("{}", report.markdown());
    Ok(if report.ordered() {
        ExitCode::SUCCESS
    } else {
        ExitCode::from(WRONG_ORDER)
    })
}

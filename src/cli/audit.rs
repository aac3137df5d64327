//! `ogr reward audit SCRIPT`: a reward's mean return by outcome on the reference
//! episodes, and whether it orders them right (exit status 4 when not).

use super::script::{compile, load};
use super::Context;
use anyhow::anyhow;
use ogr_engine::audit::{audit, Library};
use ogr_engine::train_config::Target;
use ogr_sim::env::Controller;
use std::path::Path;
use std::process::ExitCode;
use std::time::Instant;

/// Exit status of a reward whose outcomes are out of order.
pub const WRONG_ORDER: u8 = 4;

/// Runs `ogr reward audit`.
pub fn audit_script(
    ctx: &Context,
    script: &Path,
    scenario: &str,
    controller: &str,
) -> anyhow::Result<ExitCode> {
    let target = Target::parse(scenario).map_err(|e| anyhow!(e))?;
    let controller = match controller {
        "mpc" => Controller::Mpc,
        "pure-pursuit" => Controller::PurePursuit,
        other => {
            return Err(anyhow!(
                "unknown controller `{other}`; expected mpc or pure-pursuit"
            ))
        }
    };
    let registry = ctx.load_registry()?;
    let source = load(script)?;
    let mut program = match compile(&source, &registry) {
        Ok(p) => p,
        Err(msg) => {
            eprint!("{msg}");
            return Ok(ExitCode::FAILURE);
        }
    };
    let t = Instant::now();
    let library = Library::cached(&target, controller)?;
    let recorded = t.elapsed();
    let report = audit(&mut program, &registry, &library).map_err(|e| {
        anyhow!(
            "{}: the reward fails on a reference episode: {e}",
            source.origin
        )
    })?;
    println!(
        "{}: {} reference episodes ({} tasks × 5 drivers, recorded in {:.1} s)\n",
        source.origin,
        library.episodes.len(),
        target.tasks().len(),
        recorded.as_secs_f64()
    );
    print!("{}", report.markdown());
    Ok(if report.ordered() {
        ExitCode::SUCCESS
    } else {
        ExitCode::from(WRONG_ORDER)
    })
}

//! `ogr registry check [FILE]` and `ogr registry signals`.

use super::Context;
use clap::Subcommand;
use ogr_engine::glue::{RegistryLoadError, RegistrySource};
use ogr_sandbox::registry::Derivation;
use ogr_sandbox::{Registry, VarType};
use std::path::{Path, PathBuf};
use std::process::ExitCode;

/// Registry subcommands.
#[derive(Subcommand)]
pub enum RegistryCommand {
    /// Validate a registry file (default: the one every command uses) and print its
    /// variables.
    Check {
        /// The registry file to check.
        file: Option<PathBuf>,
    },
    /// List the simulator's signals, marking those the registry exposes.
    Signals {
        /// Also say which of them this simulator fills (docs/SIMULATORS.md).
        #[arg(long)]
        simulator: Option<ogr_engine::bridge::SimulatorName>,
    },
}

/// Runs a registry subcommand.
pub fn run(ctx: &Context, cmd: RegistryCommand) -> anyhow::Result<ExitCode> {
    match cmd {
        RegistryCommand::Check { file } => {
            let source = match file {
                Some(path) => RegistrySource::resolve(Some(&path), Path::new("."))?,
                None => ctx.registry_source()?,
            };
            match source.load_recorded() {
                Ok((registry, record)) => {
                    print!("{}", table(&registry));
                    println!(
                        "{}: {} variables, valid (sha256 {})",
                        record.source,
                        registry.len(),
                        record.sha256
                    );
                    Ok(ExitCode::SUCCESS)
                }
                Err(RegistryLoadError::Invalid(errors)) => {
                    eprint!("{errors}");
                    Ok(ExitCode::FAILURE)
                }
                Err(e) => Err(e.into()),
            }
        }
        RegistryCommand::Signals { simulator } => {
            let registry = ctx.load_registry().ok();
            let exposed = |name: &str| {
                registry.as_ref().is_some_and(|r| {
                    r.variables().iter().any(|v| matches!(&v.derivation, Derivation::Source { signal, .. } if signal == name))
                })
            };
            let mut head = vec![
                "signal".to_string(),
                "type".into(),
                "unit".into(),
                "exposed".into(),
            ];
            if let Some(sim) = simulator {
                head.push(format!("{sim} fills"));
            }
            head.push("description".into());
            let mut rows = vec![head];
            rows.extend(ogr_sim::catalogue().iter().map(|s| {
                let mut row = vec![
                    s.name.to_string(),
                    s.kind.name().to_string(),
                    s.unit.to_string(),
                    if exposed(s.name) { "yes" } else { "-" }.to_string(),
                ];
                if let Some(sim) = simulator {
                    let why = ogr_sim::Signal::from_name(s.name)
                        .and_then(|sig| ogr_engine::bridge::catalogue::unfilled(sim, sig));
                    row.push(match why {
                        None => "yes".into(),
                        Some(why) => format!("no: {why}"),
                    });
                }
                row.push(s.description.to_string());
                row
            }));
            print!("{}", super::columns(&rows));
            Ok(ExitCode::SUCCESS)
        }
    }
}

/// The registry as an aligned text table.
pub fn table(registry: &Registry) -> String {
    let mut rows = vec![["variable", "type", "unit", "range", "default", "from"]
        .map(String::from)
        .to_vec()];
    for v in registry.variables() {
        let range = v
            .range
            .map_or("-".to_string(), |(lo, hi)| format!("[{lo}, {hi}]"));
        let default = match (v.default, v.ty) {
            (None, _) => "-".to_string(),
            (Some(d), VarType::Bool) => (d != 0.0).to_string(),
            (Some(d), _) => d.to_string(),
        };
        let from = match &v.derivation {
            Derivation::Source { signal, .. } => format!("signal {signal}"),
            Derivation::Expr { text, .. } => format!("expr {text}"),
        };
        rows.push(vec![
            v.name.clone(),
            v.ty.to_string(),
            v.unit.clone(),
            range,
            default,
            from,
        ]);
    }
    super::columns(&rows)
}

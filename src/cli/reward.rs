//! `ogr reward check | test | bench SCRIPT`: reward scripts in isolation.

use super::script::{self, compile, load, Reference};
use super::Context;
use anyhow::Context as _;
use clap::Subcommand;
use ogr_engine::train_config::{ControllerName, Target};
use ogr_sandbox::cases::{parse_cases, run_cases};
use ogr_sandbox::review::proposals;
use ogr_sandbox::source_text::escaped;
use ogr_sandbox::{bench, check_and_compile_on, ReviewStore};
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::{Duration, Instant};

/// Reward subcommands.
#[derive(Subcommand)]
pub enum RewardCommand {
    /// Compile a script, list the variables it reads and those the registry lacks.
    Check {
        /// A `.rhai` script, or a `.wat` / `.wasm` module.
        script: PathBuf,
        /// File a review request for every missing variable.
        #[arg(long)]
        request: bool,
        /// Where the request comes from, recorded in it.
        #[arg(long, default_value = "ogr reward check")]
        origin: String,
        /// The target whose reference episodes' frames the script is judged on (a
        /// failure there is refused, one only on the registry's defaults is a warning;
        /// its mean cost per evaluation is held to the budget).
        #[arg(long, value_parser = Target::parse, default_value = "overtaking")]
        scenario: Target,
        /// The controller of those episodes: pure-pursuit (fast to record) or mpc.
        #[arg(long, value_enum, default_value_t = ControllerName::PurePursuit)]
        controller: ControllerName,
        /// A TOML file of sandbox limits (the fields of a run configuration's
        /// `[limits]` table, e.g. `max_mean_operations = 20000`); defaults otherwise.
        #[arg(long)]
        limits: Option<PathBuf>,
    },
    /// Run the cases of a TOML file against a script.
    Test {
        /// The script.
        script: PathBuf,
        /// The cases file.
        #[arg(long)]
        cases: PathBuf,
    },
    /// Evaluate a reward on recorded reference episodes (the lane-keeping rule, random
    /// actions, reckless, dawdling and stopped drivers) and check that its mean return
    /// orders the outcomes success > timeout > stopped > collision; exit status 4 when
    /// it does not.
    Audit {
        /// The script.
        script: PathBuf,
        /// The target whose tasks the reference episodes drive.
        #[arg(long, value_parser = Target::parse, default_value = "overtaking")]
        scenario: Target,
        /// The controller of the reference episodes: mpc (the paper's executor) or
        /// pure-pursuit (faster, a little different signals).
        #[arg(long, value_enum, default_value_t = ControllerName::Mpc)]
        controller: ControllerName,
        /// A TOML file of sandbox limits, as for `reward check`.
        #[arg(long)]
        limits: Option<PathBuf>,
    },
    /// Print nanoseconds per evaluation and the one-off compile time.
    Bench {
        /// The script.
        script: PathBuf,
        /// Seconds to measure for.
        #[arg(long, default_value_t = 1.0)]
        seconds: f64,
    },
}

/// Runs a reward subcommand.
pub fn run(ctx: &Context, cmd: RewardCommand) -> anyhow::Result<ExitCode> {
    match cmd {
        RewardCommand::Check {
            script,
            request,
            origin,
            scenario,
            controller,
            limits,
        } => {
            let on = Reference {
                scenario,
                controller,
                limits: limits.as_deref(),
            };
            check_script(ctx, &script, request, &origin, on)
        }
        RewardCommand::Test { script, cases } => test_script(ctx, &script, &cases),
        RewardCommand::Audit {
            script,
            scenario,
            controller,
            limits,
        } => super::audit::audit_script(
            ctx,
            &script,
            Reference {
                scenario,
                controller,
                limits: limits.as_deref(),
            },
        ),
        RewardCommand::Bench { script, seconds } => bench_script(ctx, &script, seconds),
    }
}

fn check_script(
    ctx: &Context,
    script: &Path,
    request: bool,
    origin: &str,
    on: Reference<'_>,
) -> anyhow::Result<ExitCode> {
    let registry = ctx.load_registry()?;
    let source = load(script)?;
    let limits = script::limits(on.limits)?;
    let (_, trial) = script::reference(&registry, &on.scenario, on.controller.controller())?;
    // One parse and one compilation serve the check and the report of the program.
    let (checked, program) = match check_and_compile_on(&source, &registry, &limits, &trial) {
        Ok(c) => c,
        Err(e) => {
            eprint!("{}", script::rendered(&source, &e));
            return Ok(ExitCode::FAILURE);
        }
    };
    println!(
        "{}: {} script, sha256 {}",
        source.origin,
        source.kind,
        &source.hash()[..16]
    );
    let names: Vec<String> = checked
        .reads
        .iter()
        .map(|r| escaped(&r.name).into_owned())
        .collect();
    println!(
        "reads:    {}",
        if names.is_empty() {
            "-".into()
        } else {
            names.join(", ")
        }
    );
    for w in &checked.warnings {
        let text = source
            .text()
            .map_or_else(|| format!("{w}\n"), |t| w.render(t));
        eprint!("{}", text.replacen("error: ", "warning: ", 1));
    }
    if checked.missing.is_empty() {
        println!("missing:  none");
        match program {
            Some(program) => {
                let comps: Vec<String> = program
                    .components()
                    .iter()
                    .map(|c| escaped(c).into_owned())
                    .collect();
                println!(
                    "components: {}",
                    if comps.is_empty() {
                        "(known after the first evaluation)".into()
                    } else {
                        comps.join(", ")
                    }
                );
                println!("runtime:  {}", program.runtime_name());
                if let Some(cost) = &checked.cost {
                    println!(
                        "cost:     {cost} (on the reference frames of {}, {})",
                        on.scenario, on.controller
                    );
                }
                if let Some(why) = program.not_lowered() {
                    println!("lowered:  no, because {why}");
                }
                if source.kind == ogr_sandbox::ScriptKind::Rhai {
                    match program.not_compiled() {
                        None => println!("compiled: yes (WebAssembly, {})", cache_note()),
                        Some(why) => println!("compiled: no, because {why}"),
                    }
                }
                Ok(ExitCode::SUCCESS)
            }
            None => {
                eprintln!(
                    "error: {}: no program although nothing is missing",
                    source.origin
                );
                Ok(ExitCode::FAILURE)
            }
        }
    } else {
        let names: Vec<&str> = registry
            .variables()
            .iter()
            .map(|v| v.name.as_str())
            .collect();
        for m in &checked.missing {
            println!(
                "missing:  {} (first read at {}) is not in {}{}",
                escaped(&m.name),
                m.pos,
                registry.file(),
                ogr_engine::suggest::did_you_mean(&m.name, names.iter().copied())
            );
        }
        if request {
            let store = ReviewStore::new(&ctx.reviews);
            let proposed = source.text().map(proposals).unwrap_or_default();
            let pending = store.pending()?;
            for m in &checked.missing {
                // One pending request per variable, whichever script asked first.
                if let Some(p) = pending
                    .iter()
                    .find(|p| p.variable == m.name && p.script_hash != source.hash())
                {
                    println!(
                        "already pending: review request {} asks for `{}` (from {}); nothing new filed",
                        p.id,
                        escaped(&m.name),
                        p.script_path
                    );
                    continue;
                }
                let proposal = proposed
                    .iter()
                    .find(|(n, _)| *n == m.name)
                    .map(|(_, p)| p.clone())
                    .unwrap_or_default();
                // A name no request file may carry is reported; the others are filed.
                match store.file(m, proposal, &source.origin, &source.hash(), origin) {
                    Ok((r, new)) => println!(
                        "{} review request {} in {}",
                        if new { "filed" } else { "already filed:" },
                        r.id,
                        store.dir().display()
                    ),
                    Err(e @ ogr_sandbox::review::ReviewError::UnsafeName { .. }) => {
                        eprintln!("error: not filed: {e}")
                    }
                    Err(e) => return Err(e.into()),
                }
            }
        } else {
            println!("(run with --request to file review requests for the missing variables)");
        }
        // Missing variables are a normal outcome for the check, but the script cannot run yet.
        Ok(ExitCode::from(3))
    }
}

fn test_script(ctx: &Context, script: &Path, cases: &Path) -> anyhow::Result<ExitCode> {
    let registry = ctx.load_registry()?;
    let source = load(script)?;
    let mut program = match compile(&source, &registry) {
        Ok(p) => p,
        Err(msg) => {
            eprint!("{msg}");
            return Ok(ExitCode::FAILURE);
        }
    };
    let text =
        std::fs::read_to_string(cases).with_context(|| format!("reading {}", cases.display()))?;
    let file = parse_cases(&text, &cases.display().to_string())?;
    let reports = run_cases(&mut program, &registry, &file);
    let mut failed = 0;
    for r in &reports {
        if r.passed() {
            let shown: Vec<String> = r
                .values
                .iter()
                .map(|(n, v)| format!("{}={v:.4}", escaped(n)))
                .collect();
            println!("PASS  {}  [{}]", r.name, shown.join(" "));
        } else {
            failed += 1;
            println!("FAIL  {}", r.name);
            for f in &r.failures {
                println!("        {f}");
            }
        }
    }
    println!("{} passed, {} failed", reports.len() - failed, failed);
    Ok(if failed == 0 {
        ExitCode::SUCCESS
    } else {
        ExitCode::FAILURE
    })
}

fn bench_script(ctx: &Context, script: &Path, seconds: f64) -> anyhow::Result<ExitCode> {
    let registry = ctx.load_registry()?;
    let source = load(script)?;
    // The one-off compile: the first (which may run Cranelift) and the best of five
    // (later compiles find the native code in the cache).
    let mut compile_time = Duration::MAX;
    let mut first_compile = Duration::ZERO;
    let mut program = None;
    for k in 0..5 {
        let t = Instant::now();
        let p = match compile(&source, &registry) {
            Ok(p) => p,
            Err(msg) => {
                eprint!("{msg}");
                return Ok(ExitCode::FAILURE);
            }
        };
        if k == 0 {
            first_compile = t.elapsed();
        }
        compile_time = compile_time.min(t.elapsed());
        program = Some(p);
    }
    let mut program = program.expect("compiled five times");
    let mut frame = bench::typical_frame(&registry);
    // If the script reads a derived variable, give it the value its expr gives.
    ogr_sandbox::FrameBuilder::new(&registry).and_then(|mut b| b.compute_derived(&mut frame))?;
    program
        .evaluate(&frame)
        .map_err(|e| anyhow::anyhow!("the script fails on a typical frame: {e}"))?;
    println!(
        "{}: {} components via {}",
        source.origin,
        program.components().len(),
        program.runtime_name()
    );
    println!(
        "compile:  {:.3} ms (best of 5; the first took {:.3} ms)",
        compile_time.as_secs_f64() * 1e3,
        first_compile.as_secs_f64() * 1e3
    );
    let not_compiled = program.not_compiled().map(ToString::to_string);
    // The form it runs in first, then (a Rhai program) each slower form.
    let forms = bench::each_form(&mut program, &frame, seconds)?;
    println!("evaluate: {:.0} ns per evaluation", forms[0].1);
    if let Some(why) = not_compiled {
        println!("compiled: no, because {why}");
    }
    let signals = ogr_engine::glue::sim_catalogue().len();
    let (fill_ns, lowered) = bench::ns_per_fill(&registry, signals, seconds)?;
    println!(
        "frame:    {fill_ns:.0} ns per FrameBuilder::fill of {} ({} derived variables{})",
        registry.file(),
        registry
            .variables()
            .iter()
            .filter(|v| matches!(v.derivation, ogr_sandbox::registry::Derivation::Expr { .. }))
            .count(),
        if lowered {
            ", lowered"
        } else {
            ", interpreted"
        }
    );
    side_by_side(&forms);
    Ok(ExitCode::SUCCESS)
}

/// Where compiled modules are cached, for `reward check`.
fn cache_note() -> String {
    match std::env::var_os(ogr_sandbox::compiled::CACHE_DIR_ENV) {
        Some(dir) => format!("cached in {}", Path::new(&dir).display()),
        None => "cached in process".into(),
    }
}

/// The slower forms of a Rhai program next to the one it runs in (`forms`, fastest
/// first), with their ratios.
fn side_by_side(forms: &[(&str, f64)]) {
    if forms.len() < 2 {
        return;
    }
    println!("side by side:");
    for (name, t) in forms {
        let ratios: Vec<String> = forms
            .iter()
            .filter(|(_, other)| other < t)
            .map(|(other_name, other)| format!("{:.1}x {other_name}", t / other))
            .collect();
        println!(
            "  {name:<22} {t:>9.0} ns per evaluation{}",
            if ratios.is_empty() {
                String::new()
            } else {
                format!("  ({})", ratios.join(", "))
            }
        );
    }
    let (fastest, slowest) = (forms[0].1, forms[forms.len() - 1].1);
    println!(
        "interpreter: {slowest:.0} ns per evaluation ({:.1}x the {} form)",
        slowest / fastest,
        forms[0].0
    );
}

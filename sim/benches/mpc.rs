//! `cargo bench -p ogr-sim --bench mpc -- [--seeds N] [--write FILE] [--problems FILE]
//! [--moves 10,20] [--closed-loop SEEDS] [--only NAMES] [--no-reference]`: the MPC's
//! accuracy-versus-time table on recorded closed-loop problems (see
//! `ogr_sim::bench::mpc_table`), and with `--closed-loop` the outcomes of lane-keeping
//! episodes driven by each setting. `--only 'NAME[;NAME…]'` keeps the settings of those
//! exact names; `--no-reference` skips the reference replay (cost excess then reads 0), e.g.
//! for instruction counts of one setting under callgrind; `--record-only` stops after
//! recording (and `--write`).
//!
//! Problems are recorded from the dense-traffic tasks of every scenario, `--seeds`
//! (default 4) seeds each, or read from `--problems`; `--write` saves them (the input of
//! `scripts/mpc_casadi.sh`).

use ogr_sim::bench::mpc_table::{
    closed_loop, replay, table_row, ClosedLoopTable, ProblemSet, Setting, Table,
};
use ogr_sim::mpc::{MpcConfig, QpMethod};
use ogr_sim::scenario::Scenario;
use std::process::ExitCode;

struct Args {
    seeds: u64,
    write: Option<String>,
    problems: Option<String>,
    moves: Vec<usize>,
    closed_loop: Option<u64>,
    only: Option<String>,
    no_reference: bool,
    record_only: bool,
}

fn parse_args() -> Result<Args, String> {
    let mut a = Args {
        seeds: 4,
        write: None,
        problems: None,
        moves: vec![10, 20],
        closed_loop: None,
        only: None,
        no_reference: false,
        record_only: false,
    };
    let mut it = std::env::args().skip(1);
    while let Some(flag) = it.next() {
        let mut value = || it.next().ok_or(format!("{flag} needs a value"));
        match flag.as_str() {
            "--seeds" => a.seeds = value()?.parse().map_err(|e| format!("--seeds: {e}"))?,
            "--write" => a.write = Some(value()?),
            "--problems" => a.problems = Some(value()?),
            "--moves" => {
                a.moves = value()?
                    .split(',')
                    .map(|m| m.parse().map_err(|e| format!("--moves `{m}`: {e}")))
                    .collect::<Result<_, _>>()?
            }
            "--closed-loop" => {
                a.closed_loop = Some(
                    value()?
                        .parse()
                        .map_err(|e| format!("--closed-loop: {e}"))?,
                )
            }
            "--only" => a.only = Some(value()?),
            "--no-reference" => a.no_reference = true,
            "--record-only" => a.record_only = true,
            // cargo bench passes --bench to every bench binary.
            "--bench" => {}
            other => return Err(format!("unknown argument `{other}`")),
        }
    }
    Ok(a)
}

/// The settings measured at `moves` control moves; the first is the reference.
fn settings(moves: usize) -> Vec<Setting> {
    let base = MpcConfig {
        control_moves: moves,
        qp: QpMethod::Clarabel,
        ..MpcConfig::default()
    };
    let clarabel = |name: &str, f: &dyn Fn(&mut MpcConfig)| {
        let mut c = base.clone();
        f(&mut c);
        Setting {
            name: name.to_string(),
            mpc: c,
        }
    };
    vec![
        clarabel("reference: clarabel 1e-9 + refinement", &|c| {
            c.tol = 1e-9;
            c.max_iter = 200;
            c.iterative_refinement = true;
        }),
        clarabel("clarabel 1e-4 (main)", &|_| {}),
        clarabel("clarabel 1e-3", &|c| c.tol = 1e-3),
        clarabel("clarabel 1e-5", &|c| c.tol = 1e-5),
        clarabel("clarabel 1e-6", &|c| c.tol = 1e-6),
        clarabel("clarabel 1e-4 + equilibration", &|c| c.equilibrate = true),
        clarabel("clarabel 1e-4 + refinement", &|c| {
            c.iterative_refinement = true
        }),
        clarabel("clarabel 1e-4, max 12 iterations", &|c| c.max_iter = 12),
        clarabel("active-set", &|c| c.qp = QpMethod::ActiveSet),
        clarabel("active-set, SQP to convergence (<= 10 rounds)", &|c| {
            c.qp = QpMethod::ActiveSet;
            c.sqp_iterations = 10;
        }),
    ]
}

fn load() -> String {
    std::fs::read_to_string("/proc/loadavg")
        .map(|s| s.split_whitespace().take(3).collect::<Vec<_>>().join(" "))
        .unwrap_or_else(|_| "unknown".into())
}

fn run() -> Result<(), String> {
    let args = parse_args()?;
    let set = match &args.problems {
        Some(p) => {
            let text = std::fs::read_to_string(p).map_err(|e| format!("{p}: {e}"))?;
            ProblemSet::from_text(&text).map_err(|e| format!("{p}: {e}"))?
        }
        None => ProblemSet::record(args.seeds).map_err(|e| e.to_string())?,
    };
    if let Some(p) = &args.write {
        std::fs::write(p, set.to_text()).map_err(|e| format!("{p}: {e}"))?;
        println!("wrote {} problems to {p}", set.len());
    }
    if args.record_only {
        return Ok(());
    }
    println!(
        "{} problems from {} episodes (dense traffic, lane-keeping rule); load {}",
        set.len(),
        set.episodes.len(),
        load()
    );
    let keep = |s: &Setting| {
        args.only
            .as_ref()
            .is_none_or(|o| o.split(';').any(|name| name == s.name))
    };
    let mut rows = Vec::new();
    for &moves in &args.moves {
        let all = settings(moves);
        let reference = if args.no_reference {
            None
        } else {
            Some(replay(&set, &all[0].mpc).map_err(|e| e.to_string())?)
        };
        for s in all.iter().filter(|s| keep(s)) {
            let r = replay(&set, &s.mpc).map_err(|e| e.to_string())?;
            rows.push(table_row(s, &r, reference.as_ref().unwrap_or(&r)));
        }
    }
    println!("\n{}", Table(&rows));
    println!("load {}", load());
    if let Some(seeds) = args.closed_loop {
        let mut rows = Vec::new();
        for &moves in &args.moves {
            for s in settings(moves)
                .into_iter()
                .filter(|s| keep(s) && (s.name.contains("main") || s.name == "active-set"))
            {
                let s = Setting {
                    name: format!("{}, {moves} moves", s.name),
                    ..s
                };
                for sc in Scenario::ALL {
                    rows.push(closed_loop(&s, sc, seeds).map_err(|e| e.to_string())?);
                }
            }
        }
        println!("\n{}", ClosedLoopTable(&rows));
        println!("load {}", load());
    }
    Ok(())
}

fn main() -> ExitCode {
    match run() {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("mpc bench: {e}");
            ExitCode::FAILURE
        }
    }
}

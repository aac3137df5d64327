//! `ogr`: the command line of OGR-rs.
//!
//! Subcommands: `train` (the OGR loop), `eval` (the evaluation table of a trained
//! policy), `inspect` (a run's story), `experiment` (the paper's tables), `registry` (validate the observation registry),
//! `reward` (check, test and benchmark reward scripts in isolation), `review` (answer
//! review requests), `agents` (one agent round, shown in full), `sim` (watch a
//! scenario), `bench` (print the figures of a hot path) and `branch` (one branch job,
//! what a Ray node runs).

mod cli;

/// mimalloc: training allocates many small, short-lived tensors (candle's rollout
/// inference, the simulator's buffers); the system allocator made malloc, page faults and
/// memset a quarter of a paper-sized PPO update's profile. The allocator does not change
/// any arithmetic, so runs stay byte-identical.
#[global_allocator]
static GLOBAL: mimalloc::MiMalloc = mimalloc::MiMalloc;

use clap::{CommandFactory, Parser, Subcommand};
use std::path::PathBuf;
use std::process::ExitCode;

/// `ogr --version`: the package version and the commit it was built from (`build.rs`).
const VERSION: &str = concat!(env!("CARGO_PKG_VERSION"), " (", env!("OGR_COMMIT"), ")");

/// OGR-rs: VLM-designed rewards and curricula for driving-policy learning.
#[derive(Parser)]
#[command(
    name = "ogr",
    version = VERSION,
    about,
    after_help = "Start here:\n  ogr train --preset quick              the OGR loop on overtaking (heuristic agents, no network)\n  ogr eval RUN                          the final policy's SR / CR / TOR per density\n  ogr sim render --policy RUN --task high/mode2 --out run.gif\n  ogr completions bash > ~/.local/share/bash-completion/completions/ogr\n\n`ogr COMMAND --help` shows each command's options and examples."
)]
struct Cli {
    /// The observation registry file [default: ./observation_registry.toml if there is
    /// one, else the registry compiled into ogr].
    #[arg(long, global = true)]
    registry: Option<PathBuf>,
    /// The directory of review requests.
    #[arg(long, global = true, default_value = "reviews")]
    reviews: PathBuf,
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Run the OGR loop: orchestrate, generate rewards and curricula, train, reflect.
    Train(cli::train::TrainArgs),
    /// Print SR / CR / TOR per density (or on one --task) for a run's final policy or a checkpoint.
    Eval(cli::eval::EvalArgs),
    /// Tell a run's story stage by stage.
    #[command(
        after_help = "Examples:\n  ogr inspect runs/my-run            plan, rewards, curricula, tests and choice of every stage\n  ogr inspect runs/my-run | less"
    )]
    Inspect(cli::train::InspectArgs),
    /// Reproduce one of the paper's tables (table1, evolution, generalization, compat, timing).
    #[command(
        after_help = "Examples:\n  ogr experiment table1 --preset tiny          Table I at test scale (seconds)\n  ogr experiment evolution --seeds 3 --preset quick"
    )]
    Experiment(cli::experiment::ExperimentArgs),
    /// Validate and list the observation registry.
    #[command(
        subcommand,
        after_help = "Examples:\n  ogr registry check                            the registry a run would read, as a table\n  ogr registry check my_registry.toml\n  ogr registry signals                          the simulator's signals a variable can read"
    )]
    Registry(cli::registry::RegistryCommand),
    /// Check, test and benchmark a reward script in isolation.
    #[command(
        subcommand,
        after_help = "Examples:\n  ogr reward check examples/rewards/overtaking.rhai\n  ogr reward test examples/rewards/overtaking.rhai --cases examples/rewards/overtaking.cases.toml\n  ogr reward audit examples/rewards/overtaking.rhai      success > timeout > stopped > collision?\n  ogr train --preset quick --reward examples/rewards/overtaking.rhai"
    )]
    Reward(cli::reward::RewardCommand),
    /// List and answer review requests for missing variables.
    #[command(
        subcommand,
        after_help = "Examples:\n  ogr review list\n  ogr review show lateral_accel-6fd962df\n  ogr review accept lateral_accel-6fd962df --comment \"added to observation_registry.toml\"\n  ogr review reject lateral_accel-6fd962df --why \"not observable\""
    )]
    Review(cli::review::ReviewCommand),
    /// Show what one agent role is asked and answers (embedded heuristic backend).
    #[command(subcommand)]
    Agents(cli::agents::AgentsCommand),
    /// Export a trained policy for other runtimes (ONNX).
    #[command(subcommand)]
    Export(cli::export::ExportCommand),
    /// Drive through ROS 1 from motion-capture poses, or play the lab (docs/DEPLOYMENT.md).
    #[command(subcommand)]
    Ros(cli::ros::RosCommand),
    /// Watch the driving simulator.
    #[command(subcommand)]
    Sim(cli::sim::SimCommand),
    /// Check scenario files, print the built-in ones.
    #[command(subcommand)]
    Scenario(cli::scenario::ScenarioCommand),
    /// Check the VLM server `--vlm openai` would use.
    #[command(
        subcommand,
        after_help = "Examples:\n  OGR_VLM_BASE_URL=http://localhost:11434/v1 OGR_VLM_MODEL=qwen2.5vl ogr vlm check\n  ogr vlm check --no-image                      a text-only model"
    )]
    Vlm(cli::vlm::VlmCommand),
    /// Print the figures of a hot path.
    #[command(subcommand)]
    Bench(BenchCommand),
    /// Run one branch job (what a Ray node runs for `--executor ray`).
    #[command(subcommand)]
    Branch(cli::branch::BranchCommand),
    /// Print a shell completion script (bash, zsh, fish, elvish, powershell).
    #[command(
        after_help = "Examples:\n  ogr completions bash > ~/.local/share/bash-completion/completions/ogr\n  ogr completions zsh > ~/.zfunc/_ogr              (with fpath+=~/.zfunc before compinit)\n  ogr completions fish > ~/.config/fish/completions/ogr.fish"
    )]
    Completions {
        /// The shell.
        shell: clap_complete::Shell,
    },
}

#[derive(Subcommand)]
enum BenchCommand {
    /// World step, MPC solve and closed-loop step of the simulator.
    Sim {
        /// A short run (a few seconds) instead of the full one.
        #[arg(long)]
        quick: bool,
    },
    /// One stage of the paper preset (5 branches × 200 episodes): episodes per second and
    /// the phase split (MPC, simulation, reward, policy forward, PPO updates).
    Train(cli::bench_train::BenchTrainArgs),
}

/// Lets a closed pipe end the process quietly, as it ends any Unix tool
/// (`ogr inspect RUN | head`). A Rust program starts with SIGPIPE ignored, so a write
/// to a pipe whose reader has gone fails with `BrokenPipe`, and `println!` panics on
/// that; with the default action the kernel ends the process at that write instead.
#[cfg(unix)]
fn end_quietly_on_closed_pipes() {
    // SAFETY: sound because (1) it runs first in `main`, before any thread is started,
    // so no other thread changes a signal disposition at the same time; (2) `SIG_DFL`
    // is a valid disposition for `SIGPIPE` and no handler function is installed; (3) no
    // write of this process relies on `SIGPIPE` being ignored except those to stdout
    // and stderr, which should end it: sockets (the OpenAI client) are written with
    // `MSG_NOSIGNAL` / `SO_NOSIGPIPE` by the standard library, which never raise it.
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
}

fn main() -> ExitCode {
    #[cfg(unix)]
    end_quietly_on_closed_pipes();
    // Branches train on their own threads; candle's matrix products would otherwise
    // start a thread pool per core under each of them.
    if std::env::var_os("RAYON_NUM_THREADS").is_none() {
        std::env::set_var("RAYON_NUM_THREADS", "1");
    }
    let cli = Cli::parse();
    let ctx = cli::Context {
        registry: cli.registry,
        reviews: cli.reviews,
    };
    let result = match cli.command {
        Command::Train(a) => cli::train::train(&ctx, a),
        Command::Eval(a) => cli::eval::eval(a),
        Command::Inspect(a) => cli::train::inspect(a),
        Command::Experiment(a) => cli::experiment::run(&ctx, a),
        Command::Branch(c) => cli::branch::run(c),
        Command::Registry(c) => cli::registry::run(&ctx, c),
        Command::Reward(c) => cli::reward::run(&ctx, c),
        Command::Review(c) => cli::review::run(&ctx, c),
        Command::Agents(c) => cli::agents::run(&ctx, c),
        Command::Export(c) => cli::export::run(c),
        Command::Ros(c) => cli::ros::run(c),
        Command::Sim(c) => cli::sim::run(c),
        Command::Scenario(c) => cli::scenario::run(c),
        Command::Vlm(c) => cli::vlm::run(c),
        Command::Bench(BenchCommand::Sim { quick }) => cli::sim::bench(quick),
        Command::Bench(BenchCommand::Train(a)) => cli::bench_train::run(&ctx, a),
        Command::Completions { shell } => {
            clap_complete::generate(shell, &mut Cli::command(), "ogr", &mut std::io::stdout());
            Ok(ExitCode::SUCCESS)
        }
    };
    match result {
        Ok(code) => code,
        Err(e) => {
            eprintln!("error: {}", cli::said_once(&e));
            ExitCode::from(2)
        }
    }
}

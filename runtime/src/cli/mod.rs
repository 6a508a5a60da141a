//! The `robovln` command line: parsing, dispatch, exit statuses and logging.

mod assets_cmd;
#[cfg(feature = "model")]
mod assets_encoders;
mod bench_cmd;
mod collect_cmd;
mod config_cmd;
mod dataset_cmd;
mod error;
mod eval_cmd;
mod output;
mod policy_cmd;
mod replay_cmd;
mod run_cmd;
mod scene_catalog_cmd;
mod scene_cmd;
mod scene_stats_cmd;
mod source;
#[cfg(feature = "model")]
mod train_cmd;

use std::process::ExitCode;

use clap::{Parser, Subcommand};

pub use error::CliError;
pub use source::ConfigSource;

/// robovln: a real-time controller runtime for Robotics Vision-and-Language Navigation.
#[derive(Debug, Parser)]
#[command(
    name = "robovln",
    version,
    about = "Real-time controller runtime for Robotics Vision-and-Language Navigation",
    long_about = "Real-time controller runtime for Robotics Vision-and-Language Navigation: a \
                  differential-drive robot follows a natural-language instruction through an \
                  indoor scene with continuous velocity commands.\n\n\
                  Every setting lives in one config (see `robovln config default`); commands \
                  that take --config layer the file over the defaults and --set KEY=VALUE over \
                  both.",
    after_help = "Exit status: 0 success, 1 runtime failure, 2 bad input (a usage error, a bad \
                  config file, key or value).\nLogging goes to stderr (RUST_LOG=debug for more); \
                  stdout carries only a command's result.",
    disable_help_subcommand = true
)]
pub struct Cli {
    #[command(subcommand)]
    command: Option<Command>,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Print, check and inspect configuration files.
    #[command(subcommand)]
    Config(config_cmd::ConfigCommand),
    /// Run a sim-in-the-loop evaluation: the sim, the reasoner and the controller over shared
    /// memory, supervised; writes metrics.json, report.md and maps. With no command at all,
    /// robovln runs this on the embedded default config.
    Run(run_cmd::RunArgs),
    /// The sim role alone: steps the world, renders, scores episodes.
    Sim(run_cmd::RoleCommandArgs),
    /// The reasoner role alone: the high-level agent.
    Reason(run_cmd::RoleCommandArgs),
    /// The controller role alone: the fixed-rate loop.
    Control(run_cmd::RoleCommandArgs),
    /// The recorder role alone: every service of the domain into an MCAP (record.file in the
    /// run directory).
    Record(run_cmd::RoleCommandArgs),
    /// Feed a record's observations and sub-goals to a fresh controller and check that every
    /// command comes out bit-identical.
    Replay(replay_cmd::ReplayArgs),
    /// Fetch optional assets from package registries (Sweet Home 3D homes).
    #[command(subcommand)]
    Assets(assets_cmd::AssetsCommand),
    /// Make, import and inspect scenes: procedural apartments, Sweet Home 3D homes, glTF.
    #[command(subcommand)]
    Scene(scene_cmd::SceneCommand),
    /// Build, inspect and check the benchmark: episodes, instructions, the expert filter, in
    /// the VLN-CE layout.
    #[command(subcommand)]
    Dataset(dataset_cmd::DatasetCommand),
    /// Drive the expert through every train and val_seen episode, render each step, and
    /// write the demonstrations for training (RGB-D, oracle sub-goal, expert (v, ω), stop,
    /// pose) in chunks, with a manifest recording the dataset's hash. Under
    /// `agent.rgb_encoder = mobilenet_v2` each frame's MobileNetV2 feature map is cached too.
    Collect(collect_cmd::CollectArgs),
    /// Train an agent on collected demonstrations by imitation, with a checkpoint every epoch,
    /// early stopping on val_seen, a loss curve, and the best weights exported.
    #[cfg(feature = "model")]
    Train(train_cmd::TrainArgs),
    /// Evaluate an agent on whole splits through the lockstep runtime: the paper's table (SR
    /// by both rules, SPL, nDTW, TL, NE) per split, shardable over machines (`--shard I/N`,
    /// then `eval merge`).
    Eval(eval_cmd::EvalCommand),
    /// Check policy weights against a reference sequence, or store them in f16 or f32.
    #[command(subcommand)]
    Policy(policy_cmd::PolicyCommand),
    /// Measure on this machine: the world's step, the renderers, the policy.
    #[command(subcommand)]
    Bench(bench_cmd::BenchCommand),
}

/// Runs the command line and turns every outcome into an exit status: nothing panics at a user.
/// Sets how many threads candle computes on, unless the environment already says. Call it from
/// the main thread before candle or anything else that reads the environment has started.
fn candle_threads(n: u32) {
    for var in ["RAYON_NUM_THREADS", "CANDLE_NUM_THREADS"] {
        if std::env::var_os(var).is_none() {
            // SAFETY: the main thread sets this before any other thread exists to read it.
            unsafe { std::env::set_var(var, n.to_string()) };
        }
    }
}

pub fn main() -> ExitCode {
    init_logging();
    let cli = match Cli::try_parse() {
        Ok(cli) => cli,
        Err(e) => {
            // clap prints help and version to stdout, usage errors to stderr, and says which
            // status fits (0 for help, 2 for a usage error).
            let _ = e.print();
            return ExitCode::from(u8::try_from(e.exit_code()).unwrap_or(2));
        }
    };
    let result = match cli.command {
        None => run_cmd::run_supervised(run_cmd::RunArgs::default()),
        Some(Command::Run(args)) => run_cmd::run_supervised(args),
        Some(Command::Sim(args)) => run_cmd::run_role("sim", args),
        Some(Command::Reason(args)) => run_cmd::run_role("reason", args),
        Some(Command::Control(args)) => run_cmd::run_role("control", args),
        Some(Command::Record(args)) => run_cmd::run_role("record", args),
        Some(Command::Replay(args)) => replay_cmd::run(args),
        Some(Command::Assets(cmd)) => assets_cmd::run(cmd),
        Some(Command::Bench(cmd)) => bench_cmd::run(cmd),
        Some(Command::Policy(cmd)) => policy_cmd::run(cmd),
        Some(Command::Config(cmd)) => config_cmd::run(cmd),
        Some(Command::Dataset(cmd)) => dataset_cmd::run(cmd),
        Some(Command::Collect(args)) => collect_cmd::run(args),
        #[cfg(feature = "model")]
        Some(Command::Train(args)) => train_cmd::run(args),
        Some(Command::Scene(cmd)) => scene_cmd::run(cmd),
        Some(Command::Eval(cmd)) => eval_cmd::run(cmd),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            output::error(&e);
            e.exit_code()
        }
    }
}

fn init_logging() {
    let filter = tracing_subscriber::EnvFilter::try_from_default_env()
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("info"));
    let _ = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .with_target(false)
        .try_init();
}

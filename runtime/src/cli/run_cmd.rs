//! `robovln run` (the supervisor, and the main job with no arguments) and the roles it starts:
//! `robovln sim`, `robovln reason`, `robovln control`.

use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::AtomicBool;

use clap::{Args, ValueEnum};
use robovln_config::{AgentKind, Config, Override};

use super::{CliError, ConfigSource, output};
use crate::roles::{self, RoleContext, RoleError};
use crate::run::{self, RunError, report};

/// How the roles share time.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum ModeArg {
    /// Simulated time; every role waits for its peer: bit-for-bit repeatable.
    Lockstep,
    /// Every role on the monotonic clock, with staleness limits.
    Realtime,
}

/// Options every role and the supervisor share.
#[derive(Debug, Clone, Default, Args)]
pub struct RoleArgs {
    /// How the roles share time (default: run.mode).
    #[arg(long, value_enum)]
    pub mode: Option<ModeArg>,
    /// Prefix of the run's shared-memory services (default: ipc.domain, plus the supervisor's
    /// process id under `robovln run`, so concurrent runs never meet).
    #[arg(long, value_name = "D")]
    pub domain: Option<String>,
    #[command(flatten)]
    pub source: ConfigSource,
}

/// `robovln run`.
#[derive(Debug, Clone, Default, Args)]
pub struct RunArgs {
    /// The agent (default: agent.kind): hcm (the default, with the weights in agent.weights_dir),
    /// expert (the oracle and the feedback controller), random, the flat baselines seq2seq,
    /// pm and cma, or the ablations hcm_novision, hcm_flat and hcm_early_fusion.
    #[arg(long, value_name = "A")]
    pub agent: Option<String>,
    /// Dataset split (default: run.split).
    #[arg(long, value_name = "S")]
    pub split: Option<String>,
    /// Episodes from the split, in file order; 0 for all (default: run.episodes).
    #[arg(long, value_name = "N")]
    pub episodes: Option<u32>,
    /// Episodes to pass over at the split's start before taking --episodes (default:
    /// run.skip_episodes), so `--skip 40 --episodes 40` runs episodes 41–80.
    #[arg(long, value_name = "K")]
    pub skip: Option<u32>,
    /// Output directory (default: run.out_dir/run.name).
    #[arg(long, value_name = "DIR")]
    pub out: Option<PathBuf>,
    /// Run the roles as threads of this process instead of three processes.
    #[arg(long)]
    pub in_process: bool,
    /// Print metrics.json instead of the tables.
    #[arg(long)]
    pub json: bool,
    #[command(flatten)]
    pub role: RoleArgs,
}

/// `robovln sim | reason | control | record`.
#[derive(Debug, Clone, Args)]
pub struct RoleCommandArgs {
    /// Where the role writes its summary (default: run.out_dir/run.name).
    #[arg(long, value_name = "DIR")]
    pub run_dir: Option<PathBuf>,
    /// For `record`: the MCAP file to write (default: record.file in the run directory).
    #[arg(long, value_name = "F.mcap")]
    pub out: Option<PathBuf>,
    #[command(flatten)]
    pub role: RoleArgs,
}

fn flags(role: &RoleArgs) -> Vec<Override> {
    let mut f = Vec::new();
    if let Some(m) = role.mode {
        let name = match m {
            ModeArg::Lockstep => "lockstep",
            ModeArg::Realtime => "realtime",
        };
        f.push(Override::new("run.mode", name, "--mode"));
    }
    if let Some(d) = &role.domain {
        f.push(Override::new("ipc.domain", d.as_str(), "--domain"));
    }
    f
}

/// Takes the reasoner's period from the weights where the config leaves it to them, then
/// refuses what the roles cannot run before any of them starts, so a bad flag costs no
/// start-up and exits 2.
pub(super) fn runnable(cfg: &mut Config) -> Result<(), CliError> {
    crate::roles::period::follow_trained(cfg).map_err(|e| CliError::BadInput(e.to_string()))?;
    if cfg.agent.kind == AgentKind::Expert {
        return Ok(());
    }
    // The agent's weights load here as they will in the roles, so a missing or mismatched
    // file is reported before anything starts.
    crate::roles::reason::check(cfg).map_err(|e| CliError::BadInput(e.to_string()))?;
    if !cfg.agent.kind.is_flat() {
        crate::roles::control::load_low_level(cfg)
            .map_err(|e| CliError::BadInput(e.to_string()))?;
    }
    Ok(())
}

fn role_error(role: &str, e: RoleError) -> CliError {
    match e {
        RoleError::Cancelled if crate::signals::interrupted() => {
            CliError::Interrupted(format!("{role}: interrupted"))
        }
        RoleError::BadInput(m) => CliError::BadInput(format!("{role}: {m}")),
        other => CliError::Runtime(format!("{role}: {other}")),
    }
}

impl From<RunError> for CliError {
    fn from(e: RunError) -> Self {
        match e {
            RunError::BadInput(m) => Self::BadInput(m),
            RunError::Runtime(m) => Self::Runtime(m),
            RunError::Interrupted(m) => Self::Interrupted(m),
        }
    }
}

/// Runs one role alone, as `robovln run` starts it or as a deployment does.
pub fn run_role(name: &str, args: RoleCommandArgs) -> Result<(), CliError> {
    // Ctrl-C and SIGTERM stop the role at its next look-up, its outputs closed.
    crate::signals::install();
    let mut cfg = args.role.source.load(flags(&args.role))?;
    // The simulator steps every tick whatever the reasoner's pace, and may run where the
    // agent's weights are not.
    if name != "sim" {
        roles::period::follow_trained(&mut cfg).map_err(|e| role_error(name, e))?;
    }
    let mut run_dir = run::run_dir(&cfg, args.run_dir);
    if let Some(out) = &args.out {
        if name != "record" {
            return Err(CliError::BadInput(format!(
                "--out is for `robovln record`, not `robovln {name}`"
            )));
        }
        let file = out.file_name().ok_or_else(|| {
            CliError::BadInput(format!("--out {}: needs a file name", out.display()))
        })?;
        cfg.record.file = file.into();
        run_dir = out
            .parent()
            .filter(|p| !p.as_os_str().is_empty())
            .map_or_else(|| ".".into(), Into::into);
    }
    let ctx = RoleContext {
        run_dir,
        domain: cfg.ipc.domain.clone(),
        cfg,
        cancel: Arc::new(AtomicBool::new(false)),
    };
    std::fs::create_dir_all(&ctx.run_dir)
        .map_err(|e| CliError::Runtime(format!("{}: cannot create: {e}", ctx.run_dir.display())))?;
    let result = match name {
        "sim" => roles::sim::run(&ctx).map(|_| ()),
        "reason" => roles::reason::run(&ctx).map(|_| ()),
        "record" => roles::record::run(&ctx).map(|_| ()),
        _ => roles::control::run(&ctx).map(|_| ()),
    };
    result.map_err(|e| role_error(name, e))
}

/// `robovln run`, and the main job.
pub fn run_supervised(args: RunArgs) -> Result<(), CliError> {
    let mut overrides = flags(&args.role);
    if let Some(a) = &args.agent {
        overrides.push(Override::new("agent.kind", a.as_str(), "--agent"));
    }
    if let Some(s) = &args.split {
        overrides.push(Override::new("run.split", s.as_str(), "--split"));
    }
    if let Some(n) = args.episodes {
        overrides.push(Override::new("run.episodes", i64::from(n), "--episodes"));
    }
    if let Some(k) = args.skip {
        overrides.push(Override::new("run.skip_episodes", i64::from(k), "--skip"));
    }
    if args.in_process {
        overrides.push(Override::new("run.in_process", true, "--in-process"));
    }
    let mut cfg = args.role.source.load(overrides)?;
    runnable(&mut cfg)?;
    crate::signals::install();
    run::ensure_dataset(&cfg)?;
    let run_dir = run::run_dir(&cfg, args.out);
    let domain = match &args.role.domain {
        Some(d) => d.clone(),
        None => format!("{}/run-{}", cfg.ipc.domain, std::process::id()),
    };
    let r = run::execute(&cfg, &run_dir, domain)?;
    if args.json {
        output::json(&r.metrics)?;
    } else {
        output::stdout(&r.tables)?;
        let record = if cfg.record.enabled {
            format!(", {}", cfg.record.file.display())
        } else {
            String::new()
        };
        output::stdout(&format!(
            "\noutputs in {}: metrics.json, report.md, latency.png, maps/{record}\n",
            run_dir.display(),
        ))?;
    }
    let failed = report::failed_budgets(&r.metrics);
    if !failed.is_empty() {
        return Err(CliError::Runtime(format!(
            "latency budget exceeded: {}",
            failed.join("; ")
        )));
    }
    Ok(())
}

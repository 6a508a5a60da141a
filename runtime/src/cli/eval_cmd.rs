//! `robovln eval`: the paper-style table of an agent on whole splits; `eval merge` joins
//! shards run elsewhere; `eval table` sets several evaluations side by side, and `eval
//! compare` two of the same episodes, with the interval of their difference.

use std::path::PathBuf;

use clap::{Args, Subcommand};
use robovln_config::Override;
use serde_json::json;

use super::{CliError, ConfigSource, output};
use crate::eval::{self, EvalReport};
use crate::run;

#[derive(Debug, Args)]
#[command(args_conflicts_with_subcommands = true)]
pub struct EvalCommand {
    #[command(subcommand)]
    pub action: Option<EvalAction>,
    #[command(flatten)]
    pub args: EvalArgs,
}

#[derive(Debug, Subcommand)]
pub enum EvalAction {
    /// Join the shards of one evaluation (each a directory with eval.json) into one table.
    Merge(MergeArgs),
    /// Print several evaluations (directories with eval.json) as one table.
    Table(TableArgs),
    /// Set two evaluations of the same episodes side by side: A − B on SR, strict SR and SPL,
    /// paired episode by episode, with 95% intervals over the scenes (is B really better?).
    Compare(CompareArgs),
    /// Score `agent.stop_phase_floor` settings from a hierarchical agent's record (`robovln
    /// eval --record`, at `agent.stop_phase_ticks = 1`) without running them: until a floor
    /// fires, the run is the recorded one, so each cell is what an evaluation would give.
    StopGrid(StopGridArgs),
}

#[derive(Debug, Args)]
pub struct EvalArgs {
    /// The agent (default: agent.kind): hcm, expert, random, seq2seq, pm, cma, hcm_novision,
    /// hcm_flat or hcm_early_fusion.
    #[arg(long, value_name = "A")]
    pub agent: Option<String>,
    /// Its weights directory (default: agent.weights_dir).
    #[arg(long, value_name = "W")]
    pub weights: Option<PathBuf>,
    /// The dataset (default: dataset.dir).
    #[arg(long, value_name = "D")]
    pub data: Option<PathBuf>,
    /// Splits to evaluate, repeatable (default: val_seen and val_unseen).
    #[arg(long = "split", value_name = "S")]
    pub splits: Vec<String>,
    /// Episodes per split, in file order; 0 for all (default: 0).
    #[arg(long, value_name = "N", default_value_t = 0)]
    pub episodes: u32,
    /// Episodes to pass over at each split's start before taking --episodes (default: 0), so
    /// `--skip 40 --episodes 40` runs episodes 41–80.
    #[arg(long, value_name = "K", default_value_t = 0)]
    pub skip: u32,
    /// Run only shard I of N (every N-th episode from the I-th, 0-based); join the shards
    /// with `robovln eval merge`.
    #[arg(long, value_name = "I/N")]
    pub shard: Option<String>,
    /// Output directory (default: run.out_dir/eval-AGENT).
    #[arg(long, value_name = "DIR")]
    pub out: Option<PathBuf>,
    /// Run the roles as threads of this process instead of three processes.
    #[arg(long)]
    pub in_process: bool,
    /// Record every split's MCAP too (off by default: evaluations only need the metrics).
    #[arg(long)]
    pub record: bool,
    /// Print eval.json instead of the table.
    #[arg(long)]
    pub json: bool,
    #[command(flatten)]
    pub source: ConfigSource,
}

#[derive(Debug, Args)]
pub struct MergeArgs {
    /// The shards' output directories.
    #[arg(value_name = "SHARD_DIR", required = true)]
    pub shards: Vec<PathBuf>,
    /// Where the merged eval.json and results.md go.
    #[arg(long, value_name = "DIR")]
    pub out: PathBuf,
    /// Print eval.json instead of the table.
    #[arg(long)]
    pub json: bool,
}

#[derive(Debug, Args)]
pub struct TableArgs {
    /// Evaluation directories, one row group each, in order.
    #[arg(value_name = "EVAL_DIR", required = true)]
    pub evals: Vec<PathBuf>,
    /// Markdown instead of fixed-width text.
    #[arg(long)]
    pub markdown: bool,
}

#[derive(Debug, Args)]
pub struct CompareArgs {
    /// The first evaluation's directory (with eval.json).
    #[arg(value_name = "A")]
    pub a: PathBuf,
    /// The second's, of the same dataset.
    #[arg(value_name = "B")]
    pub b: PathBuf,
    /// Markdown instead of fixed-width text.
    #[arg(long)]
    pub markdown: bool,
}

#[derive(Debug, Args)]
pub struct StopGridArgs {
    /// The record, such as EVAL/val_seen/run.mcap.
    #[arg(value_name = "RECORD")]
    pub record: PathBuf,
    /// Values of `agent.stop_phase_floor` to score, comma-separated, each above 0 and under 1.
    #[arg(
        long = "floor",
        value_name = "P,..",
        value_delimiter = ',',
        default_value = "0.04,0.06,0.08,0.1,0.12,0.15,0.2"
    )]
    pub floors: Vec<f64>,
    /// Values of `agent.stop_phase_floor_tick` to score, comma-separated [ticks].
    #[arg(
        long = "from-tick",
        value_name = "T,..",
        value_delimiter = ',',
        default_value = "0,90,150,240"
    )]
    pub from_ticks: Vec<u64>,
    /// Print the grid as JSON, with every episode's end tick per cell.
    #[arg(long)]
    pub json: bool,
}

/// `I/N` as (I, N), checked.
fn parse_shard(s: &str) -> Result<(u32, u32), CliError> {
    let bad = || CliError::BadInput(format!("--shard {s:?}: expected I/N with 0 <= I < N"));
    let (i, n) = s.split_once('/').ok_or_else(bad)?;
    let (i, n) = (
        i.trim().parse::<u32>().map_err(|_| bad())?,
        n.trim().parse::<u32>().map_err(|_| bad())?,
    );
    if n == 0 || i >= n {
        return Err(bad());
    }
    Ok((i, n))
}

pub fn run(cmd: EvalCommand) -> Result<(), CliError> {
    match cmd.action {
        Some(EvalAction::Merge(m)) => {
            let merged = eval::merge(&m.shards, &m.out)?;
            show(&merged, m.json)
        }
        Some(EvalAction::Table(t)) => {
            let reports = t
                .evals
                .iter()
                .map(|d| eval::read(d))
                .collect::<Result<Vec<EvalReport>, _>>()?;
            if t.markdown {
                output::stdout(&eval::markdown(&reports))
            } else {
                output::stdout(&eval::text(&reports))
            }
        }
        Some(EvalAction::Compare(c)) => {
            let (a, b) = (eval::read(&c.a)?, eval::read(&c.b)?);
            let names = [c.a.display().to_string(), c.b.display().to_string()];
            let rows = eval::compare::compare(&a, &b, [&names[0], &names[1]])?;
            let mut head = format!(
                "A: {} ({}, weights {})\nB: {} ({}, weights {})\n\n",
                names[0], a.agent, a.weights, names[1], b.agent, b.weights
            );
            for w in eval::compare::renderer_warnings(&a, &b, [&names[0], &names[1]]) {
                tracing::warn!("{w}");
                head.push_str(&format!("Warning: {w}.\n\n"));
            }
            let table = match c.markdown {
                true => eval::compare::markdown(&rows),
                false => eval::compare::text(&rows),
            };
            output::stdout(&(head + &table))
        }
        Some(EvalAction::StopGrid(g)) => stop_grid(g),
        None => evaluate(cmd.args),
    }
}

fn evaluate(args: EvalArgs) -> Result<(), CliError> {
    let mut overrides = Vec::new();
    if let Some(a) = &args.agent {
        overrides.push(Override::new("agent.kind", a.as_str(), "--agent"));
    }
    if let Some(w) = &args.weights {
        overrides.push(Override::new(
            "agent.weights_dir",
            w.display().to_string(),
            "--weights",
        ));
    }
    if let Some(d) = &args.data {
        overrides.push(Override::new(
            "dataset.dir",
            d.display().to_string(),
            "--data",
        ));
    }
    if let Some(s) = &args.shard {
        let (i, n) = parse_shard(s)?;
        overrides.push(Override::new("run.shard_index", i64::from(i), "--shard"));
        overrides.push(Override::new("run.shard_count", i64::from(n), "--shard"));
    }
    overrides.push(Override::new(
        "run.episodes",
        i64::from(args.episodes),
        "--episodes",
    ));
    overrides.push(Override::new(
        "run.skip_episodes",
        i64::from(args.skip),
        "--skip",
    ));
    overrides.push(Override::new("record.enabled", args.record, "--record"));
    if args.in_process {
        overrides.push(Override::new("run.in_process", true, "--in-process"));
    }
    let mut cfg = args.source.load(overrides)?;
    let splits = if args.splits.is_empty() {
        vec!["val_seen".to_owned(), "val_unseen".to_owned()]
    } else {
        args.splits.clone()
    };
    super::run_cmd::runnable(&mut cfg)?;
    crate::signals::install();
    for split in &splits {
        let mut c = cfg.clone();
        c.run.split = split.clone();
        run::ensure_dataset(&c)?;
    }
    let out = args.out.unwrap_or_else(|| {
        cfg.run
            .out_dir
            .join(format!("eval-{}", cfg.agent.kind.name()))
    });
    let domain = format!("{}/eval-{}", cfg.ipc.domain, std::process::id());
    let report = eval::evaluate(&cfg, &splits, &out, &domain)?;
    show(&report, args.json)?;
    if !args.json {
        output::stdout(&format!(
            "{:.1} episodes per minute; eval.json and results.md in {}\n",
            report.episodes_per_minute,
            out.display()
        ))?;
    }
    Ok(())
}

fn stop_grid(g: StopGridArgs) -> Result<(), CliError> {
    if let Some(p) = g.floors.iter().find(|p| !(**p > 0.0 && **p < 1.0)) {
        return Err(CliError::BadInput(format!(
            "--floor {p}: a floor must be above 0 and under 1 (1 is the default, never)"
        )));
    }
    let grid = eval::stop_grid::grid(&g.record, &g.floors, &g.from_ticks)?;
    if g.json {
        output::json(&json!(grid))
    } else {
        output::stdout(&eval::stop_grid::markdown(&grid, &g.record))
    }
}

fn show(report: &EvalReport, as_json: bool) -> Result<(), CliError> {
    if as_json {
        output::json(&json!(report))
    } else {
        output::stdout(&eval::text(std::slice::from_ref(report)))
    }
}

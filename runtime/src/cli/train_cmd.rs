//! `robovln train`: imitation learning on collected demonstrations.

use std::path::PathBuf;

use clap::Args;
use robovln_config::Override;
use serde_json::json;

use super::{CliError, ConfigSource, output};
use crate::train::{TrainPlan, train};

#[derive(Debug, Args)]
pub struct TrainArgs {
    /// The agent to train (default: agent.kind): hcm (encoders, high and low level together),
    /// seq2seq, pm, cma, or the ablations hcm_novision, hcm_flat and hcm_early_fusion.
    #[arg(long, value_name = "AGENT")]
    pub agent: Option<String>,
    /// The dataset the demonstrations were collected from (default: dataset.dir).
    #[arg(long, value_name = "DIR")]
    pub data: Option<PathBuf>,
    /// The demonstrations (default: train.demos_dir).
    #[arg(long, value_name = "DEMOS")]
    pub demos: Option<PathBuf>,
    /// Where the checkpoint, train.json, loss.png and the weights go; a run cut short there
    /// resumes.
    #[arg(long, value_name = "DIR")]
    pub out: PathBuf,
    /// Start a new run from these weights (an earlier run's --out, or assets/small) instead
    /// of a seeded initialisation: fine-tuning. They must be the agent's, of its profile and
    /// sizes; rerun the same command to resume a run cut short.
    #[arg(long, value_name = "WEIGHTS")]
    pub init: Option<PathBuf>,
    /// Stop after this many optimiser steps in all: a smoke run.
    #[arg(long, value_name = "N")]
    pub max_steps: Option<u64>,
    /// Print train.json instead of a summary.
    #[arg(long)]
    pub json: bool,
    #[command(flatten)]
    pub source: ConfigSource,
}

pub fn run(args: TrainArgs) -> Result<(), CliError> {
    let mut overrides = Vec::new();
    if let Some(a) = &args.agent {
        overrides.push(Override::new("agent.kind", a.as_str(), "--agent"));
    }
    let mut cfg = args.source.load(overrides)?;
    // Set in the config, so that train.json's recipe records the demonstrations read.
    if let Some(demos) = args.demos {
        cfg.train.demos_dir = demos;
    }
    // The trainer spreads a window over train.threads itself, a share of its lanes each; candle
    // computes each share on its own thread, which keeps a run repeatable for a thread count.
    super::candle_threads(1);
    let plan = TrainPlan {
        data: args.data.unwrap_or_else(|| cfg.dataset.dir.clone()),
        demos: cfg.train.demos_dir.clone(),
        out: args.out,
        max_steps: args.max_steps,
        init: args.init,
    };
    let log = train(&cfg, &plan)?;
    if args.json {
        return output::json(&json!(log));
    }
    let mut text = String::new();
    for e in &log.epochs {
        text.push_str(&format!(
            "epoch {:>3}  train {:.4}  val_seen {:.4}  {:>7.0} steps/s\n",
            e.epoch, e.train_loss, e.val_seen_loss, e.steps_per_second
        ));
    }
    text.push_str(&format!(
        "stopped on {}; best epoch {:?}; weights, train.json and loss.png in {}\n",
        log.stopped,
        log.best_epoch,
        plan.out.display()
    ));
    output::stdout(&text)
}

//! `robovln collect`: expert demonstrations for imitation learning.

use std::path::PathBuf;

use clap::Args;
use serde_json::json;

use super::{CliError, ConfigSource, output};
use crate::dataset::Split;
use crate::demos::collect::{CollectPlan, collect};

#[derive(Debug, Args)]
pub struct CollectArgs {
    /// The dataset directory (default: dataset.dir).
    #[arg(long, value_name = "DIR")]
    pub data: Option<PathBuf>,
    /// The demos directory to write.
    #[arg(long, value_name = "DEMOS")]
    pub out: PathBuf,
    /// Splits to collect, in order (default: train and val_seen).
    #[arg(long = "split", value_name = "SPLIT")]
    pub splits: Vec<String>,
    /// At most this many episodes per split (default: all).
    #[arg(long, value_name = "N")]
    pub episodes: Option<usize>,
    /// Print the manifest as one JSON object.
    #[arg(long)]
    pub json: bool,
    #[command(flatten)]
    pub source: ConfigSource,
}

pub fn run(args: CollectArgs) -> Result<(), CliError> {
    let cfg = args.source.load(Vec::new())?;
    let names = if args.splits.is_empty() {
        vec!["train".to_owned(), "val_seen".to_owned()]
    } else {
        args.splits.clone()
    };
    let splits = names
        .iter()
        .map(|n| {
            Split::parse(n).ok_or_else(|| {
                CliError::BadInput(format!(
                    "--split {n}: unknown split; expected train, val_seen, val_unseen or \
                     test_homes"
                ))
            })
        })
        .collect::<Result<Vec<_>, _>>()?;
    let plan = CollectPlan {
        data: args.data.unwrap_or_else(|| cfg.dataset.dir.clone()),
        out: args.out,
        splits,
        limit: args.episodes,
    };
    let m = collect(&cfg, &plan)?;
    if args.json {
        return output::json(&json!(m));
    }
    let mut text = String::new();
    for s in &m.splits {
        text.push_str(&format!(
            "{:<10} {:>6} episodes {:>9} steps {:>4} chunks\n",
            s.split,
            s.episodes,
            s.steps,
            s.chunks.len()
        ));
    }
    text.push_str(&format!(
        "{}×{} RGB-D at {} Hz, in {:.1} s, into {}\n",
        m.width,
        m.height,
        m.rate_hz,
        m.seconds,
        plan.out.display()
    ));
    output::stdout(&text)
}

//! `robovln dataset build | stats | check`.

use std::path::PathBuf;

use clap::Subcommand;
use robovln_config::{Config, Override};
use robovln_sim::episode::vocab::Vocabulary;

use super::{CliError, ConfigSource, output};
use crate::dataset::build::{BuildPlan, build, homes_in};
use crate::dataset::check::check_split;
use crate::dataset::stats::BuildStats;
use crate::dataset::{DatasetError, SPLITS, Split, split_file};

#[derive(Debug, Subcommand)]
pub enum DatasetCommand {
    /// Build the benchmark: procedural scenes (train, val_seen, val_unseen) and Sweet Home 3D
    /// homes (test_homes), episodes with instructions, each replayed by the expert and kept only
    /// when it arrives without getting stuck. Writes the VLN-CE layout under --out.
    Build {
        /// Output directory (default: dataset.dir).
        #[arg(long, value_name = "DIR")]
        out: Option<PathBuf>,
        /// Procedural scenes in all; a fifth of them (at least one) are held out for val_unseen
        /// (default: dataset.seen_scenes + dataset.unseen_scenes).
        #[arg(long, value_name = "N")]
        procedural: Option<u32>,
        /// Directory of Sweet Home 3D homes for test_homes (default: dataset.homes_dir, else the
        /// example homes of `robovln assets fetch`, when fetched).
        #[arg(long, value_name = "DIR")]
        homes: Option<PathBuf>,
        /// Seed of scenes, episodes and instructions (default: dataset.seed).
        #[arg(long, value_name = "S")]
        seed: Option<u64>,
        /// Encode every split with this vocabulary (another dataset's `vocab.json`) instead of
        /// the words of this one's train instructions, so that weights trained on either read
        /// both. Train words it lacks encode as <UNK>, and are named in a warning.
        #[arg(long, value_name = "VOCAB_JSON")]
        vocab: Option<PathBuf>,
        /// Print the statistics as one JSON object.
        #[arg(long)]
        json: bool,
        #[command(flatten)]
        source: ConfigSource,
    },
    /// Print a dataset's statistics as a table and draw DIR/stats.png: the oracle's action
    /// distribution and the expert trajectory lengths per split.
    Stats {
        /// The dataset directory.
        dir: PathBuf,
        /// Print the statistics as one JSON object.
        #[arg(long)]
        json: bool,
    },
    /// Check a dataset: every split file loads, every episode's scene is present and every
    /// start lies on the navigable area. Exits 2 naming the episode at fault.
    Check {
        /// The dataset directory.
        dir: PathBuf,
        /// Check only this split (train, val_seen, val_unseen, test_homes).
        #[arg(long, value_name = "SPLIT")]
        split: Option<String>,
        #[command(flatten)]
        source: ConfigSource,
    },
}

impl From<DatasetError> for CliError {
    fn from(e: DatasetError) -> Self {
        match e {
            DatasetError::BadInput(m) => Self::BadInput(m),
            DatasetError::Runtime(m) => Self::Runtime(m),
        }
    }
}

pub fn run(cmd: DatasetCommand) -> Result<(), CliError> {
    match cmd {
        DatasetCommand::Build {
            out,
            procedural,
            homes,
            seed,
            vocab,
            json,
            source,
        } => {
            let mut flags = Vec::new();
            if let Some(s) = seed {
                let s = i64::try_from(s).map_err(|_| {
                    CliError::BadInput(format!("--seed {s}: must be at most {}", i64::MAX))
                })?;
                flags.push(Override::new("dataset.seed", s, "--seed"));
            }
            let cfg = source.load(flags)?;
            let mut plan = plan(&cfg, out, procedural, homes)?;
            plan.vocabulary = vocab.as_deref().map(read_vocab).transpose()?;
            tracing::info!(
                "building {} seen and {} unseen procedural scenes and {} homes into {} on {} threads",
                plan.seen_scenes,
                plan.unseen_scenes,
                plan.homes.len(),
                plan.out.display(),
                plan.threads
            );
            let stats = build(&cfg, &plan)?;
            tracing::info!("wrote {}", plan.out.display());
            report(&stats, json)
        }
        DatasetCommand::Stats { dir, json } => {
            let stats = BuildStats::load(&dir.join("stats.json"))?;
            let png = dir.join("stats.png");
            crate::dataset::figure::save(&stats, &png)?;
            tracing::info!("wrote {}", png.display());
            report(&stats, json)
        }
        DatasetCommand::Check { dir, split, source } => {
            let cfg = source.load(Vec::new())?;
            let splits: Vec<Split> = match split {
                Some(name) => vec![Split::parse(&name).ok_or_else(|| {
                    CliError::BadInput(format!(
                        "--split {name:?}: unknown split; expected one of train, val_seen, \
                         val_unseen, test_homes"
                    ))
                })?],
                None => SPLITS
                    .into_iter()
                    .filter(|s| split_file(&dir, *s).exists())
                    .collect(),
            };
            if splits.is_empty() {
                return Err(CliError::BadInput(format!(
                    "{}: no split files (expected {})",
                    dir.display(),
                    split_file(&dir, Split::Train).display()
                )));
            }
            let mut text = String::new();
            for s in splits {
                let r = check_split(&cfg, &dir, s)?;
                text.push_str(&format!(
                    "{:<11} {} episodes over {} scenes, {} with ground truth: ok\n",
                    s.name(),
                    r.episodes,
                    r.scenes,
                    r.with_ground_truth
                ));
            }
            output::stdout(&text)
        }
    }
}

/// A `vocab.json` (`{"word_list": [...]}`), checked before it is used.
fn read_vocab(path: &std::path::Path) -> Result<Vocabulary, CliError> {
    let bad = |why: String| CliError::BadInput(format!("{}: {why}", path.display()));
    let size = std::fs::metadata(path)
        .map_err(|e| bad(format!("cannot read: {e}")))?
        .len();
    if size > MAX_VOCAB_BYTES {
        return Err(bad(format!("{size} bytes, more than {MAX_VOCAB_BYTES}")));
    }
    let text = std::fs::read_to_string(path).map_err(|e| bad(format!("cannot read: {e}")))?;
    #[derive(serde::Deserialize)]
    struct File {
        word_list: Vec<String>,
    }
    let file: File = serde_json::from_str(&text)
        .map_err(|e| bad(format!("not a vocab.json with a \"word_list\": {e}")))?;
    Vocabulary::from_word_list(file.word_list).map_err(bad)
}

/// The largest `vocab.json` read [bytes].
const MAX_VOCAB_BYTES: u64 = 64 << 20;

fn report(stats: &BuildStats, json: bool) -> Result<(), CliError> {
    if json {
        let value = serde_json::to_value(stats)
            .map_err(|e| CliError::Runtime(format!("cannot encode statistics: {e}")))?;
        output::json(&value)
    } else {
        output::stdout(&stats.table())
    }
}

/// The build plan from the config and the flags.
pub(super) fn plan(
    cfg: &Config,
    out: Option<PathBuf>,
    procedural: Option<u32>,
    homes: Option<PathBuf>,
) -> Result<BuildPlan, CliError> {
    let d = &cfg.dataset;
    let (seen_scenes, unseen_scenes) = match procedural {
        None => (d.seen_scenes, d.unseen_scenes),
        Some(0) => {
            return Err(CliError::BadInput(
                "--procedural 0: the benchmark needs at least one procedural scene".into(),
            ));
        }
        Some(1) => (1, 0),
        Some(n) => {
            let unseen = (n / 5).max(1);
            (n - unseen, unseen)
        }
    };
    let homes_dir = match homes {
        Some(dir) => Some(dir),
        None if !d.homes_dir.as_os_str().is_empty() => Some(d.homes_dir.clone()),
        None => {
            let fetched = super::assets_cmd::homes_dir(&cfg.run.assets_dir);
            if fetched.is_dir() {
                Some(fetched)
            } else {
                tracing::info!(
                    "no Sweet Home 3D homes at {}: test_homes is left out (run `robovln assets \
                     fetch`, or pass --homes DIR)",
                    fetched.display()
                );
                None
            }
        }
    };
    let homes = match homes_dir {
        Some(dir) => {
            let homes = homes_in(&dir)?;
            if homes.is_empty() {
                return Err(CliError::BadInput(format!(
                    "{}: no Sweet Home 3D homes (.xml or .sh3d) in this directory",
                    dir.display()
                )));
            }
            homes
        }
        None => Vec::new(),
    };
    let threads = worker_threads(cfg);
    Ok(BuildPlan {
        out: out.unwrap_or_else(|| d.dir.clone()),
        seen_scenes,
        unseen_scenes,
        homes,
        threads,
        vocabulary: None,
    })
}

/// The worker threads `run.threads` asks for, 0 meaning one per core.
pub(super) fn worker_threads(cfg: &Config) -> usize {
    match cfg.run.threads {
        0 => std::thread::available_parallelism().map_or(1, usize::from),
        n => n as usize,
    }
}

//! `robovln eval`: an agent over whole splits through the lockstep runtime path, the paper's
//! table of task metrics per split, and the merge of shards run on other machines.
//!
//! Each split runs as `robovln run` would, into `{out}/{split}/`; `{out}/eval.json` holds every
//! episode's metrics and the means, and `{out}/results.md` the table. A shard
//! (`run.shard_index` of `run.shard_count`) runs every n-th episode; `robovln eval merge` checks
//! that the shards are one evaluation, cut whole, and joins them.

pub mod compare;
mod interval;
pub mod stop_grid;

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use robovln_config::Config;
use serde::{Deserialize, Serialize};
use serde_json::Value;

use crate::clock::{Clock, MonotonicClock};
use crate::run::{self, RunError, report};

/// The layout of `eval.json`.
pub const FORMAT: &str = "robovln-eval/1";

/// One split's results.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SplitResult {
    pub split: String,
    /// Per episode, as `metrics.json` lists them.
    pub episodes: Vec<Value>,
    /// The means of [`report::TASK_METRICS`] over them.
    pub mean: serde_json::Map<String, Value>,
    /// What drew the frames ([`sim_backend::sensor::RendererInfo::frames_from`]); empty in
    /// files written before it was recorded.
    #[serde(default)]
    pub renderers: Vec<String>,
}

/// `eval.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EvalReport {
    pub format: String,
    pub agent: String,
    /// The weights directory, as given.
    pub weights: String,
    /// The dataset directory, as given.
    pub dataset: String,
    /// `run.episodes` (0: all).
    pub episodes_per_split: u32,
    /// `run.skip_episodes`: episodes passed over at each split's start.
    #[serde(default)]
    pub skipped_per_split: u32,
    /// The shards this report holds, of how many.
    pub shards: Vec<u32>,
    pub shard_count: u32,
    pub splits: Vec<SplitResult>,
    /// Episodes finished per minute of wall time, over every split (0 after a merge).
    pub episodes_per_minute: f64,
}

fn fail(what: impl std::fmt::Display) -> RunError {
    RunError::Runtime(what.to_string())
}

/// Runs `cfg`'s agent over `splits`, into `out`.
pub fn evaluate(
    cfg: &Config,
    splits: &[String],
    out: &Path,
    domain: &str,
) -> Result<EvalReport, RunError> {
    let clock = MonotonicClock;
    let began = clock.now_ns();
    let mut results = Vec::new();
    for split in splits {
        let mut c = cfg.clone();
        c.run.split = split.clone();
        let r = run::execute(&c, &out.join(split), format!("{domain}/{split}"))?;
        let task = &r.metrics["task"];
        results.push(SplitResult {
            split: split.clone(),
            episodes: task["episodes"].as_array().cloned().unwrap_or_default(),
            mean: task["mean"].as_object().cloned().unwrap_or_default(),
            renderers: serde_json::from_value(r.metrics["renderers"].clone()).unwrap_or_default(),
        });
    }
    let minutes = (clock.now_ns() - began) as f64 / 60e9;
    let done: usize = results.iter().map(|s| s.episodes.len()).sum();
    let report = EvalReport {
        format: FORMAT.into(),
        // The diagnostic is no agent of its own; its rows must not pass for the agent's.
        agent: if cfg.agent.oracle_subgoals
            && !cfg.agent.kind.is_flat()
            && cfg.agent.kind != robovln_config::AgentKind::Expert
        {
            format!("{}, oracle sub-goals", cfg.agent.kind.name())
        } else {
            cfg.agent.kind.name().into()
        },
        weights: cfg.agent.weights_dir.display().to_string(),
        dataset: cfg.dataset.dir.display().to_string(),
        episodes_per_split: cfg.run.episodes,
        skipped_per_split: cfg.run.skip_episodes,
        shards: vec![cfg.run.shard_index],
        shard_count: cfg.run.shard_count,
        splits: results,
        episodes_per_minute: done as f64 / minutes.max(1e-9),
    };
    write(&report, out)?;
    Ok(report)
}

/// Joins the `eval.json` of every directory in `shards` into `out`.
pub fn merge(shards: &[PathBuf], out: &Path) -> Result<EvalReport, RunError> {
    let mut reports = Vec::new();
    for dir in shards {
        reports.push(read(dir)?);
    }
    let Some(first) = reports.first().cloned() else {
        return Err(RunError::BadInput(
            "eval merge: no shard directories given".into(),
        ));
    };
    let mut seen = vec![false; first.shard_count as usize];
    for (r, dir) in reports.iter().zip(shards) {
        let file = dir.join("eval.json");
        let same = r.agent == first.agent
            && r.weights == first.weights
            && r.dataset == first.dataset
            && r.episodes_per_split == first.episodes_per_split
            && r.skipped_per_split == first.skipped_per_split
            && r.shard_count == first.shard_count
            && r.splits
                .iter()
                .map(|s| &s.split)
                .eq(first.splits.iter().map(|s| &s.split));
        if !same {
            return Err(RunError::BadInput(format!(
                "{}: another evaluation (agent, weights, dataset, episodes, skipped episodes, splits \
                 or shard count differ from {})",
                file.display(),
                shards[0].join("eval.json").display()
            )));
        }
        for &k in &r.shards {
            match seen.get_mut(k as usize) {
                Some(s) if !*s => *s = true,
                _ => {
                    return Err(RunError::BadInput(format!(
                        "{}: shard {k} of {} given twice or out of range",
                        file.display(),
                        r.shard_count
                    )));
                }
            }
        }
    }
    if let Some(missing) = seen.iter().position(|s| !s) {
        return Err(RunError::BadInput(format!(
            "eval merge: shard {missing} of {} is missing",
            first.shard_count
        )));
    }
    let splits = first
        .splits
        .iter()
        .enumerate()
        .map(|(i, s)| {
            let mut episodes: Vec<Value> = reports
                .iter()
                .flat_map(|r| r.splits[i].episodes.clone())
                .collect();
            episodes.sort_by_key(|e| e["episode_id"].as_u64().unwrap_or(u64::MAX));
            let mean = report::task_mean(&episodes);
            let renderers: std::collections::BTreeSet<String> = reports
                .iter()
                .flat_map(|r| r.splits[i].renderers.clone())
                .collect();
            SplitResult {
                split: s.split.clone(),
                episodes,
                mean,
                renderers: renderers.into_iter().collect(),
            }
        })
        .collect();
    let mut shards_held: Vec<u32> = reports.iter().flat_map(|r| r.shards.clone()).collect();
    shards_held.sort_unstable();
    let merged = EvalReport {
        shards: shards_held,
        splits,
        episodes_per_minute: 0.0,
        ..first
    };
    write(&merged, out)?;
    Ok(merged)
}

/// Reads `{dir}/eval.json`.
pub fn read(dir: &Path) -> Result<EvalReport, RunError> {
    let file = dir.join("eval.json");
    let text = std::fs::read_to_string(&file)
        .map_err(|e| RunError::BadInput(format!("{}: {e}", file.display())))?;
    let r: EvalReport = serde_json::from_str(&text)
        .map_err(|e| RunError::BadInput(format!("{}: {e}", file.display())))?;
    if r.format != FORMAT {
        return Err(RunError::BadInput(format!(
            "{}: format {:?}, expected {FORMAT:?}",
            file.display(),
            r.format
        )));
    }
    Ok(r)
}

fn write(report: &EvalReport, out: &Path) -> Result<(), RunError> {
    std::fs::create_dir_all(out).map_err(|e| fail(format!("{}: {e}", out.display())))?;
    let text = serde_json::to_string_pretty(report).map_err(fail)?;
    let file = out.join("eval.json");
    std::fs::write(&file, text + "\n").map_err(|e| fail(format!("{}: {e}", file.display())))?;
    let md = format!(
        "# Evaluation of `{}`\n\nWeights `{}`, dataset `{}`, {}, shards {:?} of {}; frames \
         drawn by {}.\n\n{}",
        report.agent,
        report.weights,
        report.dataset,
        episode_range(report),
        report.shards,
        report.shard_count,
        renderers(report),
        markdown(std::slice::from_ref(report))
    );
    let file = out.join("results.md");
    std::fs::write(&file, md).map_err(|e| fail(format!("{}: {e}", file.display())))
}

/// What drew each split's frames, in words.
fn renderers(report: &EvalReport) -> String {
    let mut all = std::collections::BTreeSet::new();
    for s in &report.splits {
        all.extend(s.renderers.iter().map(String::as_str));
    }
    match all.len() {
        0 => "an unrecorded renderer".into(),
        _ => all.into_iter().collect::<Vec<_>>().join(" and "),
    }
}

/// Which of each split's episodes ran, in words: a table from a `--skip` run must not read as
/// one over the split's first episodes. Where every shard is in the report, a split that
/// holds fewer episodes than were asked for is named with the range it really ran.
fn episode_range(report: &EvalReport) -> String {
    let first = report.skipped_per_split + 1;
    let asked = match report.episodes_per_split {
        0 if report.skipped_per_split == 0 => return "all episodes of each split".into(),
        0 => return format!("episodes {first} to the end of each split"),
        n => report.skipped_per_split + n,
    };
    let complete = report.shards.len() as u32 == report.shard_count;
    let last = |s: &SplitResult| report.skipped_per_split + s.episodes.len() as u32;
    if !complete || report.splits.iter().all(|s| last(s) == asked) {
        return format!("episodes {first}–{asked} of each split");
    }
    let ranges: Vec<String> = report
        .splits
        .iter()
        .map(|s| match last(s) {
            l if l < first => format!("no episodes of {}", s.split),
            l if l == first => format!("episode {first} of {}", s.split),
            l => format!("episodes {first}–{l} of {}", s.split),
        })
        .collect();
    ranges.join(", ")
}

/// What a column of the table shows.
#[derive(Clone, Copy)]
enum Column {
    /// A split's `mean` of this key.
    Mean(&'static str),
    /// The 95% interval of this success rate over the split's episodes.
    Interval(&'static str),
    /// The share of the split's steps this per-episode count of steps makes up.
    StepShare(&'static str),
}

/// The columns of the table. "contact" is the share of steps on which the robot touched an
/// obstacle; the last is the high level's agreement with the oracle, blank for agents that
/// choose no sub-goals.
const COLUMNS: [(&str, Column); 9] = [
    ("SR", Column::Mean("success_paper")),
    ("SR strict", Column::Mean("success_strict")),
    ("strict 95%", Column::Interval("success_strict")),
    ("SPL", Column::Mean("spl")),
    ("nDTW", Column::Mean("ndtw")),
    ("TL m", Column::Mean("tl")),
    ("NE m", Column::Mean("ne")),
    ("contact", Column::StepShare("collisions")),
    ("sub-goal acc", Column::Mean(report::SUBGOAL_AGREEMENT)),
];

/// A column's cell for a split, or none where it has no value.
fn cell(s: &SplitResult, column: Column) -> Option<String> {
    match column {
        Column::Mean(key) => s
            .mean
            .get(key)
            .and_then(Value::as_f64)
            .map(|v| format!("{v:.3}")),
        Column::Interval(key) => interval::success_interval95(&s.episodes, key)
            .map(|[lo, hi]| format!("{lo:.3}–{hi:.3}")),
        Column::StepShare(key) => step_share(&s.episodes, key).map(|v| format!("{v:.3}")),
    }
}

/// Σ `key` over Σ `steps` of `episodes`; none where an episode lacks either (files from
/// before it was recorded) or no step was taken.
fn step_share(episodes: &[Value], key: &str) -> Option<f64> {
    let (mut counted, mut steps) = (0.0, 0.0);
    for e in episodes {
        counted += e.get(key)?.as_f64()?;
        steps += e.get("steps")?.as_f64()?;
    }
    (steps > 0.0).then(|| counted / steps)
}

/// The paper-style table as Markdown: a row per agent and split.
pub fn markdown(reports: &[EvalReport]) -> String {
    let mut t = String::from("| agent | split | episodes |");
    for (h, _) in COLUMNS {
        let _ = write!(t, " {h} |");
    }
    t.push_str("\n|---|---|---:|");
    for _ in COLUMNS {
        t.push_str("---:|");
    }
    t.push('\n');
    for r in reports {
        for s in &r.splits {
            let _ = write!(t, "| {} | {} | {} |", r.agent, s.split, s.episodes.len());
            for (_, c) in COLUMNS {
                let _ = write!(t, " {} |", cell(s, c).as_deref().unwrap_or("–"));
            }
            t.push('\n');
        }
    }
    t.push_str(&ne_notes(reports));
    t.push_str(INTERVAL_NOTE);
    t
}

/// Under either table: what the interval is.
const INTERVAL_NOTE: &str = "\nstrict 95%: Wilson's interval for the strict SR, over the \
                             episodes' count divided by the design effect of their scenes.\n";

/// Under either table, a line for each split whose NE mean leaves out unreachable ends.
fn ne_notes(reports: &[EvalReport]) -> String {
    let mut notes = String::new();
    for r in reports {
        for s in &r.splits {
            if let Some(note) = report::ne_unreachable_note(&s.mean, s.episodes.len()) {
                let _ = write!(notes, "\n{} on {}: {note}\n", r.agent, s.split);
            }
        }
    }
    notes
}

/// The same table in fixed-width text, for a terminal.
pub fn text(reports: &[EvalReport]) -> String {
    let mut t = format!("{:<18} {:<12} {:>8}", "agent", "split", "episodes");
    for (h, _) in COLUMNS {
        let _ = write!(t, " {h:>12}");
    }
    t.push('\n');
    for r in reports {
        for s in &r.splits {
            let _ = write!(t, "{:<18} {:<12} {:>8}", r.agent, s.split, s.episodes.len());
            for (_, c) in COLUMNS {
                let _ = write!(t, " {:>12}", cell(s, c).as_deref().unwrap_or("–"));
            }
            t.push('\n');
        }
    }
    t.push_str(&ne_notes(reports));
    t.push_str(INTERVAL_NOTE);
    t
}

#[cfg(test)]
mod tests {
    use serde_json::json;

    use super::step_share;

    #[test]
    fn the_contact_share_is_over_all_steps_and_blank_without_counts() {
        let episodes = [
            json!({"collisions": 30.0, "steps": 100.0}),
            json!({"collisions": 0.0, "steps": 300.0}),
        ];
        assert_eq!(step_share(&episodes, "collisions"), Some(0.075));
        assert_eq!(step_share(&episodes[..0], "collisions"), None);
        assert_eq!(step_share(&[json!({"steps": 10.0})], "collisions"), None);
    }
}

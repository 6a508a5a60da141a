//! `robovln eval compare A B`: two evaluations of the same episodes, side by side, with the
//! difference A − B on each success metric and its 95% interval. Two agents driven over the
//! same episodes succeed and fail on many of the same, so paired episode by episode a
//! difference is usually told more surely than by setting two tables' intervals side by side.

use std::collections::BTreeMap;
use std::fmt::Write as _;

use serde_json::Value;

use super::interval::paired_difference95;
use super::{EvalReport, SplitResult};
use crate::run::RunError;

/// The metrics compared, as (heading, per-episode key).
const METRICS: [(&str, &str); 3] = [
    ("SR", "success_paper"),
    ("SR strict", "success_strict"),
    ("SPL", "spl"),
];

/// One metric on one split.
#[derive(Debug, Clone, PartialEq)]
pub struct Row {
    pub split: String,
    /// The episodes both evaluations ran, and their scenes.
    pub episodes: usize,
    pub scenes: usize,
    pub metric: &'static str,
    pub a: f64,
    pub b: f64,
    /// A − B, and its 95% interval where there are two scenes or more.
    pub difference: f64,
    pub interval: Option<[f64; 2]>,
}

/// The rows for every split both reports hold, over the episodes both ran. Episodes of one
/// id in other scenes mean other datasets; no episode in common is nothing to compare.
pub fn compare(a: &EvalReport, b: &EvalReport, names: [&str; 2]) -> Result<Vec<Row>, RunError> {
    let mut rows = Vec::new();
    for sa in &a.splits {
        let Some(sb) = b.splits.iter().find(|s| s.split == sa.split) else {
            continue;
        };
        let pairs = paired_episodes(sa, sb, names)?;
        if pairs.is_empty() {
            continue;
        }
        let scenes = pairs
            .iter()
            .map(|(scene, _, _)| *scene)
            .collect::<std::collections::BTreeSet<_>>()
            .len();
        for (metric, key) in METRICS {
            let values: Vec<(&str, f64, f64)> = pairs
                .iter()
                .filter_map(|(scene, ea, eb)| Some((*scene, ea[key].as_f64()?, eb[key].as_f64()?)))
                .collect();
            if values.is_empty() {
                continue;
            }
            let n = values.len() as f64;
            let diffs: Vec<(&str, f64)> = values.iter().map(|(s, x, y)| (*s, x - y)).collect();
            let (difference, interval) = match paired_difference95(&diffs) {
                Some([d, lo, hi]) => (d, Some([lo, hi])),
                None => (diffs.iter().map(|(_, d)| d).sum::<f64>() / n, None),
            };
            rows.push(Row {
                split: sa.split.clone(),
                episodes: values.len(),
                scenes,
                metric,
                a: values.iter().map(|(_, x, _)| x).sum::<f64>() / n,
                b: values.iter().map(|(_, _, y)| y).sum::<f64>() / n,
                difference,
                interval,
            });
        }
    }
    if rows.is_empty() {
        return Err(RunError::BadInput(format!(
            "{} and {}: no split with episodes both ran",
            names[0], names[1]
        )));
    }
    Ok(rows)
}

/// A line per split both reports hold whose frames were drawn by other renderers, or known to
/// be drawn by one and not recorded by the other. The CPU ray caster and wgpu differ at
/// silhouettes, and that turns a few episodes' outcomes, so part of A − B there may be the
/// renderers' rather than the agents'.
pub fn renderer_warnings(a: &EvalReport, b: &EvalReport, names: [&str; 2]) -> Vec<String> {
    let drawn = |s: &SplitResult| match s.renderers.is_empty() {
        true => "a renderer it does not record".to_string(),
        false => s.renderers.join(" and "),
    };
    a.splits
        .iter()
        .filter_map(|sa| {
            let sb = b.splits.iter().find(|s| s.split == sa.split)?;
            let unknown = sa.renderers.is_empty() && sb.renderers.is_empty();
            (!unknown && sa.renderers != sb.renderers).then(|| {
                format!(
                    "{}: {} drew its frames with {}, and {} with {}; the renderers differ at \
                     silhouettes, which turns a few episodes, so part of A − B may be theirs",
                    sa.split,
                    names[0],
                    drawn(sa),
                    names[1],
                    drawn(sb)
                )
            })
        })
        .collect()
}

/// The episodes of `b` matched to those of `a` by id, with their scene.
fn paired_episodes<'a>(
    a: &'a SplitResult,
    b: &'a SplitResult,
    names: [&str; 2],
) -> Result<Vec<(&'a str, &'a Value, &'a Value)>, RunError> {
    let by_id: BTreeMap<u64, &Value> = b
        .episodes
        .iter()
        .filter_map(|e| Some((e["episode_id"].as_u64()?, e)))
        .collect();
    let mut pairs = Vec::new();
    for ea in &a.episodes {
        let Some(eb) = ea["episode_id"].as_u64().and_then(|id| by_id.get(&id)) else {
            continue;
        };
        let scene = ea["scene_id"].as_str().unwrap_or("");
        if eb["scene_id"].as_str().unwrap_or("") != scene {
            return Err(RunError::BadInput(format!(
                "{} and {}: episode {} of {} is in scene {scene:?} in one and {} in the other; \
                 evaluations of other datasets cannot be compared",
                names[0], names[1], ea["episode_id"], a.split, eb["scene_id"]
            )));
        }
        pairs.push((scene, ea, *eb));
    }
    Ok(pairs)
}

/// What the interval is, under the table.
const NOTE: &str = "A − B over the episodes both ran, paired episode by episode; its 95% \
                    interval is Student's t over the scenes (their cluster-robust standard \
                    error, scenes − 1 degrees of freedom). An interval that holds 0 does not tell \
                    A from B on that split.\n";

fn signed(v: f64) -> String {
    format!("{v:+.3}")
}

fn interval(r: &Row) -> String {
    match r.interval {
        Some([lo, hi]) => format!("{} … {}", signed(lo), signed(hi)),
        None => "–".into(),
    }
}

/// The table's columns: heading, width in fixed-width text, and whether it reads from the
/// left (words) rather than the right (numbers).
const COLUMNS: [(&str, usize, bool); 8] = [
    ("split", 12, true),
    ("episodes", 8, false),
    ("scenes", 6, false),
    ("metric", 10, true),
    ("A", 7, false),
    ("B", 7, false),
    ("A − B", 7, false),
    ("95% of A − B", 17, false),
];

/// A row's cells, in the order of [`COLUMNS`].
fn cells(r: &Row) -> [String; 8] {
    [
        r.split.clone(),
        r.episodes.to_string(),
        r.scenes.to_string(),
        r.metric.into(),
        format!("{:.3}", r.a),
        format!("{:.3}", r.b),
        signed(r.difference),
        interval(r),
    ]
}

/// The rows as Markdown.
pub fn markdown(rows: &[Row]) -> String {
    let mut t = format!("| {} |\n|", COLUMNS.map(|(h, _, _)| h).join(" | "));
    for (_, _, left) in COLUMNS {
        t.push_str(if left { "---|" } else { "---:|" });
    }
    t.push('\n');
    for r in rows {
        let _ = writeln!(t, "| {} |", cells(r).join(" | "));
    }
    t.push('\n');
    t.push_str(NOTE);
    t
}

/// The rows in fixed-width text.
pub fn text(rows: &[Row]) -> String {
    let line = |cells: [String; 8]| {
        let padded: Vec<String> = COLUMNS
            .iter()
            .zip(cells)
            .map(|(&(_, width, left), c)| match left {
                true => format!("{c:<width$}"),
                false => format!("{c:>width$}"),
            })
            .collect();
        padded.join(" ") + "\n"
    };
    let mut t = line(COLUMNS.map(|(h, _, _)| h.to_string()));
    for r in rows {
        t.push_str(&line(cells(r)));
    }
    t.push('\n');
    t.push_str(NOTE);
    t
}

#[cfg(test)]
mod tests {
    use serde_json::json;

    use super::*;

    fn report(split: &str, episodes: Vec<Value>) -> EvalReport {
        drawn_by(split, episodes, &[])
    }

    fn drawn_by(split: &str, episodes: Vec<Value>, renderers: &[&str]) -> EvalReport {
        EvalReport {
            format: super::super::FORMAT.into(),
            agent: "hcm".into(),
            weights: "W".into(),
            dataset: "D".into(),
            episodes_per_split: 0,
            skipped_per_split: 0,
            shards: vec![0],
            shard_count: 1,
            splits: vec![SplitResult {
                split: split.into(),
                episodes,
                mean: Default::default(),
                renderers: renderers.iter().map(|r| r.to_string()).collect(),
            }],
            episodes_per_minute: 0.0,
        }
    }

    fn episode(id: u64, scene: &str, strict: f64) -> Value {
        json!({"episode_id": id, "scene_id": scene, "success_paper": 1.0,
               "success_strict": strict, "spl": strict / 2.0})
    }

    #[test]
    fn the_episodes_both_ran_are_paired_by_id() {
        // A succeeds on 1 and 3; B, in another order and with an extra episode, on 3 alone.
        let a = report(
            "val_seen",
            vec![
                episode(1, "s", 1.0),
                episode(2, "t", 0.0),
                episode(3, "t", 1.0),
            ],
        );
        let b = report(
            "val_seen",
            vec![
                episode(3, "t", 1.0),
                episode(9, "u", 1.0),
                episode(2, "t", 0.0),
                episode(1, "s", 0.0),
            ],
        );
        let rows = compare(&a, &b, ["A", "B"]).unwrap();
        assert_eq!(rows.len(), 3);
        let strict = &rows[1];
        assert_eq!(
            (strict.metric, strict.episodes, strict.scenes),
            ("SR strict", 3, 2)
        );
        assert!((strict.a - 2.0 / 3.0).abs() < 1e-12 && (strict.b - 1.0 / 3.0).abs() < 1e-12);
        assert!((strict.difference - 1.0 / 3.0).abs() < 1e-12);
        let [lo, hi] = strict.interval.unwrap();
        assert!(lo < strict.difference && strict.difference < hi);
        // The paper rule: the same on every episode, no difference and no doubt about it.
        assert_eq!(
            (rows[0].difference, rows[0].interval),
            (0.0, Some([0.0, 0.0]))
        );
        assert!(
            markdown(&rows).contains("| val_seen | 3 | 2 | SR strict | 0.667 | 0.333 | +0.333 |")
        );
    }

    #[test]
    fn other_datasets_and_nothing_in_common_are_refused() {
        let a = report("val_seen", vec![episode(1, "s", 1.0)]);
        let moved = report("val_seen", vec![episode(1, "elsewhere", 1.0)]);
        let err = compare(&a, &moved, ["A", "B"]).unwrap_err().to_string();
        assert!(
            err.contains("episode 1") && err.contains("other datasets"),
            "{err}"
        );
        let other_split = report("val_unseen", vec![episode(1, "s", 1.0)]);
        let err = compare(&a, &other_split, ["A", "B"])
            .unwrap_err()
            .to_string();
        assert!(err.contains("no split"), "{err}");
        let disjoint = report("val_seen", vec![episode(2, "s", 1.0)]);
        assert!(compare(&a, &disjoint, ["A", "B"]).is_err());
    }

    #[test]
    fn other_renderers_are_warned_of_split_by_split() {
        let e = || vec![episode(1, "s", 1.0)];
        let cpu = drawn_by("val_seen", e(), &["cpu"]);
        let lavapipe = drawn_by("val_seen", e(), &["wgpu: llvmpipe"]);
        let unrecorded = report("val_seen", e());
        assert!(renderer_warnings(&cpu, &cpu.clone(), ["A", "B"]).is_empty());
        assert!(renderer_warnings(&unrecorded, &unrecorded.clone(), ["A", "B"]).is_empty());
        let w = renderer_warnings(&cpu, &lavapipe, ["A", "B"]);
        assert_eq!(w.len(), 1);
        assert!(
            w[0].starts_with("val_seen: A drew its frames with cpu, and B with wgpu: llvmpipe"),
            "{}",
            w[0]
        );
        let w = renderer_warnings(&unrecorded, &cpu, ["old", "new"]);
        assert!(
            w.len() == 1 && w[0].contains("old drew its frames with a renderer it does not record"),
            "{w:?}"
        );
        // Another split is not this one's business.
        let elsewhere = drawn_by("val_unseen", e(), &["wgpu: llvmpipe"]);
        assert!(renderer_warnings(&cpu, &elsewhere, ["A", "B"]).is_empty());
    }
}

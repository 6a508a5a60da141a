//! `robovln scene stats`: the procedural houses against the Sweet Home 3D homes, figure by
//! figure, as a table of quartiles, JSON and a picture.

use std::fmt::Write as _;
use std::path::PathBuf;

use rayon::prelude::*;
use robovln_config::Config;
use robovln_sim::Scene;
use robovln_sim::scene::procedural::FurnitureLibrary;
use robovln_sim::scene::{procedural, sh3d};
use serde_json::json;

use super::dataset_cmd::plan;
use super::{CliError, output};
use crate::dataset::build::procedural_seeds;
use crate::dataset::world_figure;
use crate::dataset::world_stats::{FIGURES, SceneStats, SetStats, factor_apart, measure};

/// The figures whose medians the procedural houses should match the homes' on.
pub const MATCHED: [&str; 3] = ["room area", "furniture per m2", "narrowest passage"];
/// How far apart (the larger median over the smaller) a matched figure may be.
pub const MATCH_FACTOR: f64 = 1.5;

/// Where a scene of a set comes from.
enum Source {
    Procedural(u64),
    Home(PathBuf),
}

/// Measures the benchmark's procedural scenes and the homes, and reports both.
pub fn run(
    cfg: &Config,
    procedural: Option<u32>,
    homes: Option<PathBuf>,
    png: Option<PathBuf>,
    json: bool,
) -> Result<(), CliError> {
    let plan = plan(cfg, None, procedural, homes)?;
    let library = crate::dataset::furniture::library(cfg)?;
    let seeds = procedural_seeds(
        cfg.dataset.seed,
        (plan.seen_scenes + plan.unseen_scenes) as usize,
    );
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(plan.threads)
        .build()
        .map_err(|e| CliError::Runtime(format!("cannot start {} threads: {e}", plan.threads)))?;
    let mut sources: Vec<Source> = seeds.into_iter().map(Source::Procedural).collect();
    sources.extend(plan.homes.iter().cloned().map(Source::Home));
    let bar = crate::progress::bar(sources.len() as u64, "scenes", "measuring");
    let measured: Vec<Result<Option<(bool, SceneStats)>, CliError>> = pool.install(|| {
        sources
            .par_iter()
            .enumerate()
            .map(|(i, source)| {
                let (home, scene) = load(cfg, library.as_ref(), source)?;
                let stats = match measure(&scene, cfg, cfg.dataset.seed ^ i as u64) {
                    Ok(stats) => stats,
                    // As `dataset build` does, a home the robot cannot stand in is left out.
                    Err(e) if home => {
                        tracing::warn!("{e}; the home is left out");
                        return Ok(None);
                    }
                    Err(e) => return Err(e.into()),
                };
                bar.inc(1);
                Ok(Some((home, stats)))
            })
            .collect()
    });
    bar.finish_and_clear();
    let measured: Vec<(bool, SceneStats)> = measured
        .into_iter()
        .collect::<Result<Vec<_>, _>>()?
        .into_iter()
        .flatten()
        .collect();
    let of = |home: bool| -> Vec<SceneStats> {
        measured
            .iter()
            .filter(|m| m.0 == home)
            .map(|m| m.1.clone())
            .collect()
    };
    let mut sets = vec![SetStats::of("procedural", &of(false))];
    if !plan.homes.is_empty() {
        sets.push(SetStats::of("homes", &of(true)));
    } else {
        tracing::warn!(
            "no Sweet Home 3D homes: only the procedural set is measured (run `robovln assets \
             fetch`, or pass --homes DIR)"
        );
    }
    if let Some(path) = &png {
        world_figure::save(&sets, path)?;
        tracing::info!(png = %path.display(), "figure written");
    }
    if json {
        let value = json!({
            "sets": sets,
            "matched": matched(&sets).iter().map(|(name, f, ok)| json!({
                "figure": name, "factor": f, "within": ok,
            })).collect::<Vec<_>>(),
            "match_factor": MATCH_FACTOR,
        });
        output::json(&value)
    } else {
        output::stdout(&table(&sets))
    }
}

fn load(
    cfg: &Config,
    library: Option<&FurnitureLibrary>,
    source: &Source,
) -> Result<(bool, Scene), CliError> {
    Ok(match source {
        Source::Procedural(seed) => (
            false,
            procedural::generate_with(*seed, &cfg.scene, library)?,
        ),
        Source::Home(path) => (true, sh3d::load(path)?),
    })
}

/// For each of [`MATCHED`], the factor between the two sets' medians and whether it is within
/// [`MATCH_FACTOR`]; empty with fewer than two sets.
fn matched(sets: &[SetStats]) -> Vec<(&'static str, f64, bool)> {
    let [a, b] = sets else { return Vec::new() };
    MATCHED
        .iter()
        .filter_map(|&name| {
            let f = factor_apart(a.median(name)?, b.median(name)?);
            Some((name, f, f <= MATCH_FACTOR))
        })
        .collect()
}

/// The quartiles of each set, figure by figure, and the factor between the medians.
fn table(sets: &[SetStats]) -> String {
    let mut t = String::new();
    let _ = write!(t, "{:<24}", "figure (p25 / median / p75)");
    for s in sets {
        let _ = write!(t, "  {:>30}", format!("{} ({} scenes)", s.name, s.scenes));
    }
    if sets.len() == 2 {
        let _ = write!(t, "  {:>8}", "apart");
    }
    t.push('\n');
    let checked = matched(sets);
    for (i, (name, unit)) in FIGURES.iter().enumerate() {
        let label = if unit.is_empty() {
            (*name).to_owned()
        } else {
            format!("{name} [{unit}]")
        };
        let _ = write!(t, "{label:<24}");
        for s in sets {
            let f = s.figures[i];
            let cell = format!("{} / {} / {}", fmt(f.p25), fmt(f.median), fmt(f.p75));
            let _ = write!(t, "  {cell:>30}");
        }
        if let [a, b] = sets {
            let f = factor_apart(a.figures[i].median, b.figures[i].median);
            let mark = match checked.iter().find(|c| c.0 == *name) {
                Some((_, _, true)) => " ok",
                Some((_, _, false)) => " FAR",
                None => "",
            };
            let _ = write!(t, "  {:>5.2}x{mark}", f);
        }
        t.push('\n');
    }
    if !checked.is_empty() {
        let _ = writeln!(
            t,
            "ok / FAR: the medians of {} are within {MATCH_FACTOR}x of each other, or not",
            MATCHED.join(", ")
        );
    }
    t
}

fn fmt(v: f64) -> String {
    if v.abs() >= 1000.0 {
        format!("{v:.0}")
    } else if v.abs() >= 10.0 {
        format!("{v:.1}")
    } else {
        format!("{v:.2}")
    }
}

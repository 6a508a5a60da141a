//! `robovln scene catalog`: the furniture asset library, category by category, with every model
//! loaded so a broken entry is found here and not in the middle of a dataset build.

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::Path;

use rayon::prelude::*;
use robovln_sim::scene::catalog::{Catalog, CatalogEntry};
use serde_json::json;

use super::{CliError, output};

/// What one loaded model holds.
struct Loaded<'a> {
    entry: &'a CatalogEntry,
    triangles: usize,
    textured: usize,
    textures: usize,
    notes: Vec<String>,
}

/// Loads every model of the catalog under `root` and prints them per category.
pub fn run(root: &Path, threads: usize, json: bool) -> Result<(), CliError> {
    let catalog = Catalog::load(root)?;
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads.max(1))
        .build()
        .map_err(|e| CliError::Runtime(format!("cannot start {threads} threads: {e}")))?;
    let bar = crate::progress::bar(catalog.entries.len() as u64, "models", "loading");
    // Every model's outcome in catalog order, so the error reported is the first entry's.
    let loaded: Vec<Result<Loaded<'_>, CliError>> = pool.install(|| {
        catalog
            .entries
            .par_iter()
            .map(|entry| {
                let model = catalog.model(entry)?;
                bar.inc(1);
                let textured = model
                    .obj
                    .material
                    .iter()
                    .zip(&model.obj.corner_uvs)
                    .filter(|(m, uv)| {
                        uv.is_some()
                            && m.is_some_and(|k| model.texture_of[usize::from(k)].is_some())
                    })
                    .count();
                Ok(Loaded {
                    entry,
                    triangles: model.obj.triangles.len(),
                    textured,
                    textures: model.textures.len(),
                    notes: model.notes,
                })
            })
            .collect()
    });
    bar.finish_and_clear();
    let loaded = loaded.into_iter().collect::<Result<Vec<_>, _>>()?;
    tracing::info!(
        models = loaded.len(),
        sources = catalog.sources.len(),
        "catalog loaded"
    );
    if json {
        output::json(&report_json(&catalog, &loaded))
    } else {
        output::stdout(&table(&catalog, &loaded))
    }
}

/// The loaded models grouped by category, in name order.
fn by_category<'a, 'b>(loaded: &'b [Loaded<'a>]) -> BTreeMap<&'a str, Vec<&'b Loaded<'a>>> {
    let mut groups: BTreeMap<&str, Vec<&Loaded<'_>>> = BTreeMap::new();
    for l in loaded {
        groups.entry(l.entry.category.as_str()).or_default().push(l);
    }
    groups
}

fn median(mut values: Vec<usize>) -> usize {
    values.sort_unstable();
    values.get(values.len() / 2).copied().unwrap_or(0)
}

fn table(catalog: &Catalog, loaded: &[Loaded<'_>]) -> String {
    let mut text = String::new();
    for source in &catalog.sources {
        let _ = writeln!(text, "source {}", source.path().display());
    }
    let _ = writeln!(
        text,
        "{:<20} {:>7} {:>9} {:>14} {:>16} {:>6}",
        "category", "models", "textured", "triangles p50", "textured tris %", "notes"
    );
    let row = |text: &mut String, name: &str, group: &[&Loaded<'_>]| {
        let tris: usize = group.iter().map(|l| l.triangles).sum();
        let textured: usize = group.iter().map(|l| l.textured).sum();
        let _ = writeln!(
            text,
            "{:<20} {:>7} {:>9} {:>14} {:>16.1} {:>6}",
            name,
            group.len(),
            group.iter().filter(|l| l.textures > 0).count(),
            median(group.iter().map(|l| l.triangles).collect()),
            100.0 * textured as f64 / tris.max(1) as f64,
            group.iter().map(|l| l.notes.len()).sum::<usize>(),
        );
    };
    for (category, group) in by_category(loaded) {
        row(&mut text, category, &group);
    }
    let all: Vec<&Loaded<'_>> = loaded.iter().collect();
    row(&mut text, "all", &all);
    let _ = writeln!(
        text,
        "notes: textures a model names and its files do not hold; its material shows its colour (--json lists them)"
    );
    text
}

fn report_json(catalog: &Catalog, loaded: &[Loaded<'_>]) -> serde_json::Value {
    let categories: serde_json::Map<String, serde_json::Value> = by_category(loaded)
        .into_iter()
        .map(|(category, group)| {
            let value = json!({
                "models": group.len(),
                "textured_models": group.iter().filter(|l| l.textures > 0).count(),
                "median_triangles": median(group.iter().map(|l| l.triangles).collect()),
            });
            (category.to_owned(), value)
        })
        .collect();
    let models: Vec<serde_json::Value> = loaded
        .iter()
        .map(|l| {
            json!({
                "source": catalog.sources[l.entry.source].path(),
                "number": l.entry.number,
                "id": l.entry.id,
                "name": l.entry.name,
                "category": l.entry.category,
                "size_m": l.entry.size,
                "door_or_window": l.entry.door_or_window,
                "model": l.entry.model,
                "triangles": l.triangles,
                "textured_triangles": l.textured,
                "textures": l.textures,
                "notes": l.notes,
            })
        })
        .collect();
    json!({ "categories": categories, "models": models })
}

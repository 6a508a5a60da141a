//! `robovln bench`: measurements on this machine, each beside a baseline from the same run.

use std::fmt::Write as _;
use std::path::PathBuf;

use clap::Subcommand;
use robovln_sim::scene::procedural;
use serde_json::json;

use super::{CliError, ConfigSource, assets_cmd, output, scene_cmd};
use crate::bench::sim::{self, SimReport};

#[derive(Debug, Subcommand)]
pub enum BenchCommand {
    /// Time the world's step without rendering (oracle query, dynamics and collision, as an
    /// episode drives them) and the navigability build, on one core.
    ///
    /// Scenes: a procedural apartment and every fetched Sweet Home 3D example home (`robovln
    /// assets fetch`), or the scenes given. The collision query is timed with its broad phase
    /// and, as the baseline, by the exact mesh test alone. Targets: step p99 under 20 µs up to
    /// 100k triangles; navigability under 2 s.
    Sim {
        /// Scenes to measure instead (GLB, glTF, Sweet Home 3D .xml or .sh3d).
        scenes: Vec<PathBuf>,
        /// Seed of the procedural apartment.
        #[arg(long, default_value_t = 7)]
        seed: u64,
        /// Steps driven per scene.
        #[arg(long, default_value_t = 20_000, value_parser = clap::value_parser!(u64).range(100..=10_000_000))]
        steps: u64,
        /// Print one JSON object instead of a table.
        #[arg(long)]
        json: bool,
        #[command(flatten)]
        source: ConfigSource,
    },
}

pub fn run(cmd: BenchCommand) -> Result<(), CliError> {
    match cmd {
        BenchCommand::Sim {
            scenes,
            seed,
            steps,
            json,
            source,
        } => {
            let config = source.load(Vec::new())?;
            let mut rows = Vec::new();
            let mut notes = Vec::new();
            let scenes_given = !scenes.is_empty();
            let paths = if !scenes_given {
                rows.push(measure_one(
                    format!("procedural-{seed}"),
                    &procedural::generate(seed, &config.scene)?,
                    &config,
                    steps,
                )?);
                let homes = assets_cmd::fetched_homes(&config.run.assets_dir);
                if homes.is_empty() {
                    notes.push(format!(
                        "no Sweet Home 3D homes under {}: run `robovln assets fetch` to measure them",
                        config.run.assets_dir.display()
                    ));
                }
                homes
            } else {
                scenes
            };
            for path in &paths {
                let scene = scene_cmd::import(path)?;
                let name = if scenes_given {
                    path.display().to_string()
                } else {
                    scene.name.clone()
                };
                rows.push(measure_one(name, &scene, &config, steps)?);
            }
            if json {
                output::json(&json!({
                    "scenes": rows.iter().map(|(n, r)| row_json(n, r)).collect::<Vec<_>>(),
                    "notes": notes,
                }))
            } else {
                output::stdout(&table(&rows, &notes))
            }
        }
    }
}

fn measure_one(
    name: String,
    scene: &robovln_sim::Scene,
    config: &robovln_config::Config,
    steps: u64,
) -> Result<(String, SimReport), CliError> {
    tracing::info!(scene = %name, triangles = scene.mesh.triangles.len(), "measuring");
    // Refuses a scene the robot cannot drive in, naming it, before timing anything.
    scene_cmd::navigability(scene, config, &name)?;
    let report = sim::measure(scene, config, usize::try_from(steps).unwrap_or(usize::MAX))?;
    if report.collision_disagreements > 0 {
        return Err(CliError::Runtime(format!(
            "{name}: the broad phase disagreed with the exact collision test {} times",
            report.collision_disagreements
        )));
    }
    Ok((name, report))
}

fn ratio(baseline: f64, measured: f64) -> f64 {
    if measured > 0.0 {
        baseline / measured
    } else {
        f64::INFINITY
    }
}

fn row_json(name: &str, r: &SimReport) -> serde_json::Value {
    json!({
        "scene": name,
        "triangles": r.triangles,
        "navgrid_build_ms": (r.navgrid_ms * 100.0).round() / 100.0,
        "step": r.step.to_json(),
        "oracle": r.oracle.to_json(),
        "physics": r.physics.to_json(),
        "physics_in_contact": r.physics_in_contact.map(|p| p.to_json()),
        "contact_share": (r.contact_share() * 1e4).round() / 1e4,
        "collision_query": r.collision.to_json(),
        "collision_query_exact_only": r.collision_exact.to_json(),
        "broad_phase_speedup_p50": (ratio(r.collision_exact.p50, r.collision.p50) * 100.0).round() / 100.0,
        "goals_reached": r.goals_reached,
        "goals_attempted": r.goals_attempted,
    })
}

fn table(rows: &[(String, SimReport)], notes: &[String]) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "{:<32} {:>7} {:>9} {:>9} {:>9} {:>10} {:>8} {:>11} {:>9} {:>8}",
        "scene",
        "tris",
        "step p50",
        "step p99",
        "step max",
        "contact",
        "in-cont",
        "collide p50",
        "vs exact",
        "navgrid"
    );
    let _ = writeln!(
        s,
        "{:<32} {:>7} {:>9} {:>9} {:>9} {:>10} {:>8} {:>11} {:>9} {:>8}",
        "", "", "µs", "µs", "µs", "of steps", "p99 µs", "µs", "speedup", "ms"
    );
    for (name, r) in rows {
        let _ = writeln!(
            s,
            "{:<32} {:>7} {:>9.2} {:>9.2} {:>9.1} {:>9.2}% {:>8} {:>11.3} {:>8.1}× {:>8.1}",
            name,
            r.triangles,
            r.step.p50,
            r.step.p99,
            r.step.max,
            100.0 * r.contact_share(),
            r.physics_in_contact
                .map_or("-".to_string(), |p| format!("{:.1}", p.p99)),
            r.collision.p50,
            ratio(r.collision_exact.p50, r.collision.p50),
            r.navgrid_ms,
        );
    }
    let _ = writeln!(
        s,
        "\nOne core, one step = oracle query + dynamics + collision while following the oracle \
         between {GOALS} goals; 'in-cont' is physics on steps that touched an obstacle; 'vs exact' is \
         the collision query's p50 with the broad phase against the exact mesh test alone.",
        GOALS = sim::GOALS
    );
    for n in notes {
        let _ = writeln!(s, "note: {n}");
    }
    s
}

//! `robovln bench`: measurements on this machine, each beside a baseline from the same run.

use std::path::PathBuf;

use clap::Subcommand;
use robovln_sim::scene::procedural;
use robovln_sim::sensor;
use serde_json::json;

use super::{CliError, ConfigSource, assets_cmd, output, scene_cmd};
use crate::bench::{policy, render};

mod policy_report;
mod render_report;
mod sim_report;

use policy_report::{one_thread_for_candle, policy_json, policy_table};
use render_report::{render_json, render_table};
use sim_report::{measure_one, row_json, table};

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
    /// One low-level policy step at batch 1 on one thread, for the small profile (LSTM 256)
    /// and the paper's (RGB 256 + depth 128 + embedding 32, LSTM 512): `policy::rt` against
    /// candle on the same weights and inputs, and against a naive loop.
    ///
    /// Reports p50 and p99 in µs, the ratios and the largest output difference. Targets: at
    /// least 3× candle for small, 2× for paper, outputs within 1e-5 of candle's.
    Policy {
        /// Steps timed per implementation and profile.
        #[arg(long, default_value_t = 2000, value_parser = clap::value_parser!(u64).range(10..=1_000_000))]
        steps: u64,
        /// Print one JSON object instead of a table.
        #[arg(long)]
        json: bool,
    },
    /// Frames per second of each renderer available here (the CPU ray caster on one thread and
    /// on `sensor.threads`, and wgpu when an adapter exists) at 64², 128² and 256².
    ///
    /// Scenes: a procedural apartment, the fetched Sweet Home 3D home nearest 30k triangles and
    /// the largest one. Reports how closely wgpu matches the CPU at 128², and the ratio to
    /// Habitat-Sim's published 2,050 RGB-D frames per second at 128² on a GPU. Targets: CPU
    /// 64² under 1 ms on one core for a 30k-triangle home; wgpu on lavapipe at least 1,000
    /// frames per second at 128² for the procedural scene.
    Render {
        /// Seed of the procedural apartment.
        #[arg(long, default_value_t = 7)]
        seed: u64,
        /// Print one JSON object instead of a table.
        #[arg(long)]
        json: bool,
        #[command(flatten)]
        source: ConfigSource,
    },
}

pub fn run(cmd: BenchCommand) -> Result<(), CliError> {
    match cmd {
        BenchCommand::Policy { steps, json } => {
            let steps = usize::try_from(steps).unwrap_or(usize::MAX);
            one_thread_for_candle();
            let mut reports = Vec::new();
            for p in &policy::PROFILES {
                tracing::info!(profile = p.name, steps, "timing a low-level step");
                reports.push(policy::measure(p, steps).map_err(CliError::Runtime)?);
            }
            if json {
                output::json(&policy_json(&reports))
            } else {
                output::stdout(&policy_table(&reports))
            }
        }
        BenchCommand::Render { seed, json, source } => {
            let config = source.load(Vec::new())?;
            let mut scenes = vec![(
                format!("procedural-{seed}"),
                procedural::generate(seed, &config.scene)?,
            )];
            let mut notes = Vec::new();
            let mut homes = Vec::new();
            for path in assets_cmd::fetched_homes(&config.run.assets_dir) {
                homes.push(scene_cmd::import(&path)?);
            }
            homes.sort_by_key(|h| h.mesh.triangles.len());
            if homes.is_empty() {
                notes.push(format!(
                    "no Sweet Home 3D homes under {}: run `robovln assets fetch` to measure them",
                    config.run.assets_dir.display()
                ));
            }
            let nearest_30k = homes
                .iter()
                .min_by_key(|h| h.mesh.triangles.len().abs_diff(30_000))
                .cloned();
            let largest = homes.pop();
            for home in nearest_30k.into_iter().chain(largest) {
                if scenes.iter().all(|(n, _)| *n != home.name) {
                    scenes.push((home.name.clone(), home));
                }
            }
            let threads = sensor::cpu_threads(&config);
            let mut measured = Vec::new();
            for (name, scene) in &scenes {
                tracing::info!(scene = %name, triangles = scene.mesh.triangles.len(), "rendering");
                measured.push((name.clone(), render::measure(scene, &config, threads)?));
            }
            if let Some(why) = measured.iter().find_map(|(_, m)| m.wgpu_missing.clone()) {
                notes.push(format!("wgpu not measured: {why}"));
            }
            if json {
                output::json(&render_json(&measured, &notes))
            } else {
                output::stdout(&render_table(&measured, &notes))
            }
        }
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

/// `baseline / measured`, infinite when the measurement is zero.
pub(super) fn ratio(baseline: f64, measured: f64) -> f64 {
    if measured > 0.0 {
        baseline / measured
    } else {
        f64::INFINITY
    }
}

/// Rounded to two decimals.
pub(super) fn r2(v: f64) -> f64 {
    (v * 100.0).round() / 100.0
}

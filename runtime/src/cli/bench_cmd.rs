//! `robovln bench`: measurements on this machine, each beside a baseline from the same run.

use std::fmt::Write as _;
use std::path::PathBuf;

use clap::Subcommand;
use robovln_sim::scene::procedural;
use robovln_sim::sensor;
use serde_json::json;

use super::{CliError, ConfigSource, assets_cmd, output, scene_cmd};
use crate::bench::policy::{self, PolicyReport};
use crate::bench::render::{self, HABITAT_SIM_FPS_128, SceneRender};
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

fn r2(v: f64) -> f64 {
    (v * 100.0).round() / 100.0
}

fn render_json(measured: &[(String, SceneRender)], notes: &[String]) -> serde_json::Value {
    let scenes: Vec<_> = measured
        .iter()
        .map(|(name, m)| {
            json!({
                "scene": name,
                "triangles": m.triangles,
                "renderers": m.rows.iter().map(|r| json!({
                    "backend": r.backend,
                    "device": r.device,
                    "threads": r.threads,
                    "size": r.size,
                    "fps": r2(r.fps),
                    "frame": r.frame.to_json(),
                    "vs_habitat_sim_128": (r.size == 128).then(|| r2(r.fps / HABITAT_SIM_FPS_128)),
                })).collect::<Vec<_>>(),
                "parity": m.parity.map(|p| json!({
                    "size": p.size,
                    "depth_within_1cm": (p.depth_within_1cm * 1e5).round() / 1e5,
                    "colour_identical": (p.colour_identical * 1e5).round() / 1e5,
                })),
            })
        })
        .collect();
    json!({
        "scenes": scenes,
        "habitat_sim_fps_128": HABITAT_SIM_FPS_128,
        "habitat_sim_device": "GPU (published figure)",
        "notes": notes,
    })
}

fn render_table(measured: &[(String, SceneRender)], notes: &[String]) -> String {
    let mut s = String::new();
    let mut devices: Vec<String> = Vec::new();
    let _ = writeln!(
        s,
        "{:<32} {:>7} {:<8} {:>4} {:>10} {:>10} {:>10} {:>9}",
        "scene", "tris", "renderer", "size", "frames/s", "p50 ms", "p99 ms", "vs Habitat"
    );
    for (name, m) in measured {
        for r in &m.rows {
            let label = match r.threads {
                Some(t) => format!("cpu×{t}"),
                None => r.backend.to_string(),
            };
            if !devices.contains(&r.device) {
                devices.push(r.device.clone());
            }
            let habitat = if r.size == 128 {
                format!("{:.2}×", r.fps / HABITAT_SIM_FPS_128)
            } else {
                String::new()
            };
            let _ = writeln!(
                s,
                "{:<32} {:>7} {:<8} {:>4} {:>10.1} {:>10.3} {:>10.3} {:>9}",
                name,
                m.triangles,
                label,
                r.size,
                r.fps,
                r.frame.p50 / 1e3,
                r.frame.p99 / 1e3,
                habitat
            );
        }
        if let Some(p) = m.parity {
            let _ = writeln!(
                s,
                "{:<32} parity at {}²: depth within 1 cm on {:.2}% of pixels, colour identical on {:.2}%",
                name,
                p.size,
                p.depth_within_1cm * 100.0,
                p.colour_identical * 100.0
            );
        }
    }
    let _ = writeln!(s, "\ndevices:");
    for d in devices {
        let _ = writeln!(s, "  {d}");
    }
    let _ = writeln!(
        s,
        "'vs Habitat' is frames/s over Habitat-Sim's published {HABITAT_SIM_FPS_128} RGB-D frames/s at 128² on a GPU."
    );
    for n in notes {
        let _ = writeln!(s, "note: {n}");
    }
    s
}

/// Pins candle's matrix products to one thread, as the comparison is at one thread.
fn one_thread_for_candle() {
    for var in ["RAYON_NUM_THREADS", "CANDLE_NUM_THREADS"] {
        if std::env::var_os(var).is_none() {
            // SAFETY: called from the main thread before candle or anything else that reads
            // the environment has started another thread.
            unsafe { std::env::set_var(var, "1") };
        }
    }
}

fn policy_json(reports: &[PolicyReport]) -> serde_json::Value {
    let rows: Vec<_> = reports
        .iter()
        .map(|r| {
            let p = r.profile;
            json!({
                "profile": p.name,
                "rgb_features": p.rgb,
                "depth_features": p.depth,
                "embedding": p.embedding,
                "hidden": p.hidden,
                "weight_bytes": r.weight_bytes,
                "rt": r.rt.to_json(),
                "rt_half_precision": r.rt_half.to_json(),
                "half_precision_max_error_vs_f32": r.half_error,
                "half_precision_speedup_vs_candle_p50": r.candle.map(|c| r2(ratio(c.p50, r.rt_half.p50))),
                "candle": r.candle.map(|c| c.to_json()),
                "naive": r.naive.to_json(),
                "speedup_vs_candle_p50": r.candle.map(|c| r2(ratio(c.p50, r.rt.p50))),
                "speedup_vs_naive_p50": r2(ratio(r.naive.p50, r.rt.p50)),
                "max_output_difference": r.max_difference,
                "compared_with": if r.candle.is_some() { "candle" } else { "naive" },
            })
        })
        .collect();
    json!({ "profiles": rows, "batch": 1, "threads": 1 })
}

fn policy_table(reports: &[PolicyReport]) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "{:<8} {:>7} {:>9} {:>9} {:>10} {:>10} {:>10} {:>10} {:>9} {:>9} {:>10}",
        "profile",
        "weights",
        "rt p50",
        "rt p99",
        "candle p50",
        "candle p99",
        "naive p50",
        "naive p99",
        "×candle",
        "×naive",
        "max |Δ|"
    );
    for r in reports {
        let c = |f: fn(&crate::bench::Percentiles) -> f64| {
            r.candle
                .as_ref()
                .map_or("-".to_string(), |p| format!("{:.1}", f(p)))
        };
        let _ = writeln!(
            s,
            "{:<8} {:>5.1}MB {:>9.1} {:>9.1} {:>10} {:>10} {:>10.1} {:>10.1} {:>9} {:>8.1}× {:>10.2e}",
            r.profile.name,
            r.weight_bytes as f64 / 1e6,
            r.rt.p50,
            r.rt.p99,
            c(|p| p.p50),
            c(|p| p.p99),
            r.naive.p50,
            r.naive.p99,
            r.candle.map_or("-".to_string(), |p| format!(
                "{:.1}×",
                ratio(p.p50, r.rt.p50)
            )),
            ratio(r.naive.p50, r.rt.p50),
            r.max_difference
        );
    }
    for r in reports {
        let _ = writeln!(
            s,
            "{:<8} half-precision LSTM: p50 {:.1} µs, p99 {:.1} µs, {} candle; outputs within {:.2e} of f32",
            r.profile.name,
            r.rt_half.p50,
            r.rt_half.p99,
            r.candle.map_or("-".to_string(), |p| format!(
                "{:.1}×",
                ratio(p.p50, r.rt_half.p50)
            )),
            r.half_error
        );
    }
    let _ = writeln!(
        s,
        "\nµs per low-level step (LSTM + heads), batch 1, one thread; ratios of p50."
    );
    s
}

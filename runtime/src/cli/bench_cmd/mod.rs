//! `robovln bench`: measurements on this machine, each beside a baseline from the same run.

use std::path::PathBuf;

use clap::Subcommand;
use robovln_sim::scene::procedural;
use robovln_sim::sensor;
use serde_json::json;

use super::{CliError, ConfigSource, assets_cmd, output, scene_cmd};
use crate::bench::{policy, render, timer};
use crate::roles::control::ControlStage;
use crate::rt_setup;
use robovln_config::Config;

mod policy_report;
mod render_report;
mod runtime_report;
mod sim_report;

use policy_report::{policy_json, policy_table};
use render_report::{render_json, render_table};
use runtime_report::{
    closed_loop, ipc_json, ipc_table, loop_json, loop_table, timer_json, timer_table,
};
use sim_report::{measure_one, row_json, table};

#[derive(Debug, Subcommand)]
pub enum BenchCommand {
    /// Wake lateness of the control loop's timer at 30 Hz and 1 kHz, after the real-time
    /// set-up: the machine's floor (a bare absolute-deadline loop), the runtime's loop (its
    /// schedule, `timing.spin_us`, a controller step per tick), and the naive `sleep(period)`,
    /// whose lateness adds up into drift.
    ///
    /// Reports p50, p99, p99.9 and max, overruns, drift and the runtime's lateness as a ratio to
    /// the floor, and names the machine.
    Loop {
        /// Seconds timed per rate (150 ticks at 30 Hz and 5,000 at 1 kHz by default).
        #[arg(long, default_value_t = 5, value_parser = clap::value_parser!(u64).range(1..=3600))]
        seconds: u64,
        /// Print one JSON object instead of a table.
        #[arg(long)]
        json: bool,
        #[command(flatten)]
        source: ConfigSource,
    },
    /// One-way and round-trip latency over the run's shared-memory transport (iceoryx2, with
    /// event wake-ups) between two threads, for an `Observation` at its 256² capacity and a
    /// 64-byte message, against a copying `std::sync::mpsc` channel.
    Ipc {
        /// Messages timed per message and transport.
        #[arg(long, default_value_t = 2000, value_parser = clap::value_parser!(u64).range(10..=1_000_000))]
        samples: u64,
        /// Print one JSON object instead of a table.
        #[arg(long)]
        json: bool,
        #[command(flatten)]
        source: ConfigSource,
    },
    /// Every benchmark with its defaults: loop, ipc, sim, policy and render.
    All {
        /// Print one JSON object instead of tables.
        #[arg(long)]
        json: bool,
        #[command(flatten)]
        source: ConfigSource,
    },
    /// Time the world's step without rendering, then the closed loop (oracle query, dynamics and collision, as an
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
        /// Episodes of the closed loop (lockstep, expert, `run.split`), run as threads and as
        /// three processes for ticks per second and the real-time factor; 0 skips it.
        #[arg(long, default_value_t = 3, value_parser = clap::value_parser!(u32).range(0..=10_000))]
        loop_episodes: u32,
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
    /// frames per second at 128² for the procedural scene. For a scene with textures, each
    /// renderer's 64² frame time textured against the same mesh untextured.
    Render {
        /// Seed of the procedural apartment.
        #[arg(long, default_value_t = 7)]
        seed: u64,
        /// A scene file to measure as well (glTF/GLB, Sweet Home 3D); repeatable.
        #[arg(long = "scene", value_name = "FILE")]
        scenes: Vec<PathBuf>,
        /// Print one JSON object instead of a table.
        #[arg(long)]
        json: bool,
        #[command(flatten)]
        source: ConfigSource,
    },
}

pub fn run(cmd: BenchCommand) -> Result<(), CliError> {
    let (json, (value, table)) = match cmd {
        BenchCommand::Loop {
            seconds,
            json,
            source,
        } => (json, timer(&source.load(Vec::new())?, seconds)?),
        BenchCommand::Ipc {
            samples,
            json,
            source,
        } => (json, ipc(&source.load(Vec::new())?, samples)?),
        BenchCommand::Policy { steps, json } => (json, policy_bench(steps)?),
        BenchCommand::Render {
            seed,
            scenes,
            json,
            source,
        } => (
            json,
            render_bench(&source.load(Vec::new())?, seed, &scenes)?,
        ),
        BenchCommand::Sim {
            scenes,
            seed,
            steps,
            loop_episodes,
            json,
            source,
        } => (
            json,
            sim_bench(
                &source.load(Vec::new())?,
                scenes,
                seed,
                steps,
                loop_episodes,
            )?,
        ),
        BenchCommand::All { json, source } => {
            let config = source.load(Vec::new())?;
            let parts = [
                ("loop", timer(&config, 5)?),
                ("ipc", ipc(&config, 2000)?),
                ("sim", sim_bench(&config, Vec::new(), 7, 20_000, 3)?),
                ("policy", policy_bench(2000)?),
                ("render", render_bench(&config, 7, &[])?),
            ];
            let value = json!(
                parts
                    .iter()
                    .map(|(k, (v, _))| ((*k).to_owned(), v.clone()))
                    .collect::<serde_json::Map<_, _>>()
            );
            let table = parts
                .iter()
                .map(|(k, (_, t))| format!("== bench {k} ==\n{t}"))
                .collect::<Vec<_>>()
                .join("\n");
            (json, (value, table))
        }
    };
    if json {
        output::json(&value)
    } else {
        output::stdout(&table)
    }
}

/// A benchmark's result: its JSON and its table.
type Measured = (serde_json::Value, String);

fn timer(config: &Config, seconds: u64) -> Result<Measured, CliError> {
    // The controller's own start-up, so the timer is measured as the loop runs.
    let setup = rt_setup::apply(&config.timing).map_err(|e| CliError::BadInput(e.to_string()))?;
    let spin_ns = u64::from(config.timing.spin_us) * 1000;
    // The loop ticks the expert's stage: the timer is what is measured, not a learned agent.
    let mut expert = config.clone();
    expert.agent.kind = robovln_config::AgentKind::Expert;
    let mut stage = ControlStage::new(&expert).map_err(|e| CliError::Runtime(e.to_string()))?;
    let mut rows = Vec::new();
    for rate_hz in [30.0, 1000.0] {
        let ticks = (rate_hz * seconds as f64) as u64;
        tracing::info!(rate_hz, ticks, "timing the loop's wake-ups");
        rows.extend(timer::measure(rate_hz, ticks, spin_ns, &mut stage));
    }
    let mut value = timer_json(&rows);
    value["realtime_setup"] = json!(setup);
    let mut table = timer_table(&rows);
    for step in setup.iter().filter(|s| !s.ok) {
        table.push_str(&format!("not done: {}: {}\n", step.step, step.detail));
    }
    Ok((value, table))
}

fn ipc(config: &Config, samples: u64) -> Result<Measured, CliError> {
    tracing::info!(samples, "timing the transport");
    let rows = crate::bench::ipc::measure(samples, &config.ipc)
        .map_err(|e| CliError::Runtime(e.to_string()))?;
    Ok((ipc_json(&rows), ipc_table(&rows)))
}

fn policy_bench(steps: u64) -> Result<Measured, CliError> {
    let steps = usize::try_from(steps).unwrap_or(usize::MAX);
    // Candle's matrix products on one thread, as the comparison is at one thread.
    super::candle_threads(1);
    let mut reports = Vec::new();
    for p in &policy::PROFILES {
        tracing::info!(profile = p.name, steps, "timing a low-level step");
        reports.push(policy::measure(p, steps).map_err(CliError::Runtime)?);
    }
    Ok((policy_json(&reports), policy_table(&reports)))
}

fn render_bench(config: &Config, seed: u64, extra: &[PathBuf]) -> Result<Measured, CliError> {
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
    for path in extra {
        let scene = scene_cmd::import(path)?;
        scenes.push((path.display().to_string(), scene));
    }
    let threads = sensor::cpu_threads(config);
    let mut measured = Vec::new();
    for (name, scene) in &scenes {
        tracing::info!(scene = %name, triangles = scene.mesh.triangles.len(), "rendering");
        measured.push((name.clone(), render::measure(scene, config, threads)?));
    }
    if let Some(why) = measured.iter().find_map(|(_, m)| m.wgpu_missing.clone()) {
        notes.push(format!("wgpu not measured: {why}"));
    }
    Ok((
        render_json(&measured, &notes),
        render_table(&measured, &notes),
    ))
}

fn sim_bench(
    config: &Config,
    scenes: Vec<PathBuf>,
    seed: u64,
    steps: u64,
    loop_episodes: u32,
) -> Result<Measured, CliError> {
    let mut rows = Vec::new();
    let mut notes = Vec::new();
    let scenes_given = !scenes.is_empty();
    let paths = if !scenes_given {
        rows.push(measure_one(
            format!("procedural-{seed}"),
            &procedural::generate(seed, &config.scene)?,
            config,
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
        rows.push(measure_one(name, &scene, config, steps)?);
    }
    let closed = if loop_episodes > 0 {
        closed_loop(config, loop_episodes)?
    } else {
        Vec::new()
    };
    let value = json!({
        "machine": crate::bench::machine(),
        "scenes": rows.iter().map(|(n, r)| row_json(n, r)).collect::<Vec<_>>(),
        "closed_loop": loop_json(&closed),
        "notes": notes,
    });
    let mut text = table(&rows, &notes);
    if !closed.is_empty() {
        text.push_str(&loop_table(&closed));
    }
    Ok((value, text))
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

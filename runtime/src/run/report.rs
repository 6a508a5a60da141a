//! The outputs of a run, from what the roles wrote into its directory: `metrics.json`,
//! `report.md`, a top-down map per episode, and the tables `robovln run` prints.

use std::fmt::Write as _;
use std::path::Path;

use nalgebra::Point2;
use robovln_config::Config;
use robovln_config::Mode;
use robovln_sim::map::TopDownMap;
use robovln_sim::robot::RobotSpec;
use serde_json::{Value, json};

use super::RunError;
use crate::dataset::check::load_split;
use crate::dataset::{Split, scenes_dir};
use crate::roles::control::STAGES;

/// Task metrics in the order of the table, with their column names.
const METRICS: [(&str, &str); 8] = [
    ("success_paper", "SR"),
    ("success_strict", "SR strict"),
    ("spl", "SPL"),
    ("ndtw", "nDTW"),
    ("tl", "TL m"),
    ("ne", "NE m"),
    ("os", "OS"),
    ("sdtw", "SDTW"),
];

fn read(dir: &Path, file: &str) -> Result<Value, RunError> {
    let path = dir.join(file);
    let text = std::fs::read_to_string(&path).map_err(|e| {
        RunError::Runtime(format!(
            "{}: cannot read what the role reported: {e}",
            path.display()
        ))
    })?;
    serde_json::from_str(&text).map_err(|e| RunError::Runtime(format!("{}: {e}", path.display())))
}

/// What a run gave, for the caller to print.
#[derive(Debug, Clone)]
pub struct RunReport {
    /// `metrics.json` as written.
    pub metrics: Value,
    /// The metrics and latency tables.
    pub tables: String,
}

/// The per-episode task metrics a run averages.
pub const TASK_METRICS: [&str; 10] = [
    "ne",
    "success_paper",
    "success_strict",
    "os",
    "spl",
    "spl_paper",
    "tl",
    "ndtw",
    "sdtw",
    "steps",
];

/// The per-episode share of the high level's sub-goals that matched the oracle's label, for
/// agents that choose sub-goals.
pub const SUBGOAL_AGREEMENT: &str = "subgoal_agreement";

/// The count, beside the means, of the episodes without an NE: they ended where the goal cannot
/// be reached on the navigation grid (the geodesic distance is infinite, null in JSON).
pub const NE_UNREACHABLE: &str = "ne_unreachable";

/// The mean of each of [`TASK_METRICS`] and of [`SUBGOAL_AGREEMENT`] over the per-episode rows
/// that have a number for it (every row but NE's unreachable ends, and the sub-goal agreement
/// of agents that choose none), null where none has; and [`NE_UNREACHABLE`]. An unreachable end
/// is left out of NE's mean rather than counted as zero, which would flatter it.
pub fn task_mean(episodes: &[Value]) -> serde_json::Map<String, Value> {
    let mean_of = |key: &str| {
        let values: Vec<f64> = episodes.iter().filter_map(|e| e[key].as_f64()).collect();
        if values.is_empty() {
            Value::Null
        } else {
            json!(values.iter().sum::<f64>() / values.len() as f64)
        }
    };
    let mut mean: serde_json::Map<String, Value> = TASK_METRICS
        .iter()
        .map(|key| ((*key).to_owned(), mean_of(key)))
        .collect();
    let unreachable = episodes.iter().filter(|e| e["ne"].is_null()).count();
    mean.insert(NE_UNREACHABLE.into(), json!(unreachable));
    let agreement = mean_of(SUBGOAL_AGREEMENT);
    if !agreement.is_null() {
        mean.insert(SUBGOAL_AGREEMENT.into(), agreement);
    }
    mean
}

/// A line under a table of means that says how many episodes NE's mean leaves out, if any.
pub fn ne_unreachable_note(
    mean: &serde_json::Map<String, Value>,
    episodes: usize,
) -> Option<String> {
    match mean.get(NE_UNREACHABLE).and_then(Value::as_u64) {
        Some(n) if n > 0 => Some(format!(
            "NE leaves out {n} of {episodes} episodes, which ended where the goal cannot be reached."
        )),
        _ => None,
    }
}

/// `reasoner.json`'s sub-goal counts over the whole run, without the per-episode ones (the
/// episode rows carry those); null for agents that choose no sub-goals.
fn subgoal_summary(subgoals: &Value) -> Value {
    if subgoals["agreement"].is_null() {
        return Value::Null;
    }
    let mut s = subgoals.clone();
    if let Some(o) = s.as_object_mut() {
        o.remove("episodes");
    }
    s
}

/// Writes the outputs of the run in `dir`.
pub fn write(
    cfg: &Config,
    dir: &Path,
    wall_seconds: f64,
    in_process: bool,
) -> Result<RunReport, RunError> {
    let sim = read(dir, "sim.json")?;
    let control = read(dir, "controller.json")?;
    // A reasoner that failed may have written nothing; the run's other outputs still stand.
    let reasoner = read(dir, "reasoner.json").unwrap_or(Value::Null);
    let agreement: std::collections::BTreeMap<u64, Value> = reasoner["subgoals"]["episodes"]
        .as_array()
        .into_iter()
        .flatten()
        .filter_map(|e| Some((e["episode_id"].as_u64()?, e["agreement"].clone())))
        .collect();
    let episodes: Vec<Value> = sim["episodes"]
        .as_array()
        .cloned()
        .unwrap_or_default()
        .into_iter()
        .map(|e| {
            let mut row = json!({
                "episode_id": e["episode_id"],
                "scene_id": e["scene_id"],
                "collisions": e["collisions"],
            });
            if let (Some(row), Some(m)) = (row.as_object_mut(), e["metrics"].as_object()) {
                for (k, v) in m {
                    row.insert(k.clone(), v.clone());
                }
                if let Some(a) = e["episode_id"].as_u64().and_then(|id| agreement.get(&id)) {
                    row.insert(SUBGOAL_AGREEMENT.into(), a.clone());
                }
            }
            row
        })
        .collect();
    let mean = task_mean(&episodes);
    let sim_seconds: f64 = episodes
        .iter()
        .filter_map(|e| e["steps"].as_f64())
        .sum::<f64>()
        / cfg.timing.rate_hz;
    let hash = cfg.hash();
    let budgets = budgets(cfg, &control["latency_us"]);
    let metrics = json!({
        "agent": cfg.agent.kind.name(),
        "split": cfg.run.split,
        "mode": cfg.run.mode.name(),
        "processes": if in_process { "threads" } else { "three processes" },
        "config_hash": hash.to_string(),
        "task": { "episodes": episodes, "mean": mean },
        "renderers": sim["renderers"],
        "latency_us": control["latency_us"],
        "budgets": budgets,
        "ticks": control["ticks"],
        "allocations_after_warmup": control["allocations_after_warmup"],
        "allocations_counted": control["allocations_counted"],
        "overruns": control["overruns"],
        "stale_ticks": control["stale_ticks"],
        "realtime_setup": control["realtime_setup"],
        "safety": control["safety"],
        "subgoals": subgoal_summary(&reasoner["subgoals"]),
        "wall_seconds": wall_seconds,
        "real_time_factor": if wall_seconds > 0.0 { sim_seconds / wall_seconds } else { 0.0 },
        "episodes_per_minute": episodes.len() as f64 * 60.0 / wall_seconds.max(1e-9),
        "training": training(cfg),
    });
    let text = serde_json::to_string_pretty(&metrics)
        .map_err(|e| RunError::Runtime(format!("cannot encode metrics: {e}")))?;
    std::fs::write(dir.join("metrics.json"), text + "\n").map_err(|e| {
        RunError::Runtime(format!(
            "{}: cannot write: {e}",
            dir.join("metrics.json").display()
        ))
    })?;

    let tables = tables(&metrics);
    let mut md = String::new();
    let _ = writeln!(
        md,
        "# Run report\n\nAgent `{}` on `{}`, {} mode, {}; config hash `{}`.\n",
        metrics["agent"].as_str().unwrap_or(""),
        cfg.run.split,
        metrics["mode"].as_str().unwrap_or(""),
        metrics["processes"].as_str().unwrap_or(""),
        hash
    );
    let _ = writeln!(md, "```\n{tables}```\n");
    let _ = writeln!(
        md,
        "Allocations in the control loop after {} warm-up ticks: {}{}.\n",
        control["warmup_ticks"],
        control["allocations_after_warmup"],
        if control["allocations_counted"].as_bool() == Some(true) {
            ""
        } else {
            " (not counted: no counting allocator)"
        }
    );
    let _ = writeln!(
        md,
        "Wall time {wall_seconds:.1} s, {:.1}× real time, {:.1} episodes a minute.",
        metrics["real_time_factor"].as_f64().unwrap_or(0.0),
        metrics["episodes_per_minute"].as_f64().unwrap_or(0.0)
    );
    if let Some(why) = untaught_renderers(&metrics) {
        tracing::warn!("{why}");
        let _ = writeln!(md, "\n**Warning:** {why}.");
    }
    if let Some(rate) = metrics["training"]["steps_per_second"].as_f64() {
        let _ = writeln!(
            md,
            "\nThe weights trained for {} epochs at {rate:.0} demonstration steps a second.",
            metrics["training"]["epochs"]
        );
    }
    std::fs::write(dir.join("report.md"), md).map_err(|e| {
        RunError::Runtime(format!(
            "{}: cannot write: {e}",
            dir.join("report.md").display()
        ))
    })?;
    super::latency_figure::save(
        &metrics["latency_us"],
        &metrics["budgets"],
        &dir.join("latency.png"),
    )
    .map_err(RunError::Runtime)?;
    if cfg.record.maps {
        maps(cfg, dir, &sim)?;
    }
    Ok(RunReport { metrics, tables })
}

/// How a learned agent's weights were trained, from the `train.json` beside them: epochs,
/// demonstration steps a second over the whole run, and the best val_seen loss. Null for the
/// expert and the random agent, or when the log is not there.
fn training(cfg: &Config) -> Value {
    if matches!(
        cfg.agent.kind,
        robovln_config::AgentKind::Expert | robovln_config::AgentKind::Random
    ) {
        return Value::Null;
    }
    let path = cfg.agent.weights_dir.join("train.json");
    let Some(log) = std::fs::read_to_string(&path)
        .ok()
        .and_then(|t| serde_json::from_str::<Value>(&t).ok())
    else {
        return Value::Null;
    };
    let epochs = log["epochs"].as_array().cloned().unwrap_or_default();
    let steps: f64 = epochs.iter().filter_map(|e| e["steps"].as_f64()).sum();
    let seconds: f64 = epochs
        .iter()
        .filter_map(|e| Some(e["steps"].as_f64()? / e["steps_per_second"].as_f64()?))
        .sum();
    json!({
        "log": path.display().to_string(),
        "epochs": epochs.len(),
        "steps": steps,
        "steps_per_second": if seconds > 0.0 { steps / seconds } else { 0.0 },
        "best_val_seen_loss": log["best_val_seen_loss"],
        "demos_renderers": log.get("demos_renderers").cloned().unwrap_or_else(|| json!([])),
    })
}

/// What drew this run's frames that drew none of the frames its weights were taught on, as
/// a warning; none when the training log names no renderer (demos older than the record).
fn untaught_renderers(metrics: &Value) -> Option<String> {
    let names = |v: &Value| serde_json::from_value::<Vec<String>>(v.clone()).unwrap_or_default();
    let taught = names(&metrics["training"]["demos_renderers"]);
    if taught.is_empty() {
        return None;
    }
    let untaught: Vec<String> = names(&metrics["renderers"])
        .into_iter()
        .filter(|r| !taught.contains(r))
        .collect();
    (!untaught.is_empty()).then(|| {
        format!(
            "the weights were taught on frames drawn by {} ({}); this run's were drawn by {}, \
             so its figures may differ from a run drawn as they were taught",
            taught.join(" and "),
            metrics["training"]["log"].as_str().unwrap_or("train.json"),
            untaught.join(" and ")
        )
    })
}

/// One line on how the high level's sub-goals compared with the oracle's: overall, and the
/// share of each label's steps it got right.
fn subgoal_line(subgoals: &Value) -> Option<String> {
    let agreement = subgoals["agreement"].as_f64()?;
    let rows = subgoals["confusion"].as_array()?;
    let total: u64 = rows
        .iter()
        .flat_map(|r| r.as_array().into_iter().flatten())
        .filter_map(Value::as_u64)
        .sum();
    let mut line = format!(
        "sub-goals: {:.1}% of {total} matched the oracle's label (by label:",
        100.0 * agreement
    );
    for (k, (row, name)) in rows.iter().zip(crate::dataset::stats::ACTIONS).enumerate() {
        let row: Vec<u64> = row
            .as_array()
            .into_iter()
            .flatten()
            .filter_map(Value::as_u64)
            .collect();
        let n: u64 = row.iter().sum();
        match row.get(k) {
            Some(&hit) if n > 0 => {
                let _ = write!(line, " {name} {:.0}%", 100.0 * hit as f64 / n as f64);
            }
            _ => {
                let _ = write!(line, " {name} -");
            }
        }
    }
    line.push(')');
    Some(line)
}

/// The stages that, in lockstep, include the wait for the reasoner's sub-goal of the same tick,
/// and so the high level's compute: a figure of the sim-in-the-loop protocol, not of the loop.
/// Their budgets are judged in realtime mode, where the controller reads latest values.
const WAIT_FOR_REASONER_IN_LOCKSTEP: [&str; 2] = ["input", "obs_to_cmd"];

/// The status of a stage [`budgets`] does not judge.
const NOT_JUDGED: &str = "lockstep";

/// Each stage's p99 against its warn and fail budgets from `[timing.budget]`.
fn budgets(cfg: &Config, latency: &Value) -> Value {
    let lockstep = cfg.run.mode == Mode::Lockstep;
    let mut out = serde_json::Map::new();
    for (stage, warn, fail) in cfg.timing.budget.stages() {
        let p99 = latency[stage]["p99_us"].as_f64().unwrap_or(0.0);
        let status = if lockstep && WAIT_FOR_REASONER_IN_LOCKSTEP.contains(&stage) {
            NOT_JUDGED
        } else if fail > 0 && p99 > f64::from(fail) {
            "fail"
        } else if warn > 0 && p99 > f64::from(warn) {
            "warn"
        } else {
            "ok"
        };
        out.insert(
            stage.to_owned(),
            json!({ "p99_us": p99, "warn_us": warn, "fail_us": fail, "status": status }),
        );
    }
    Value::Object(out)
}

/// The stages whose p99 is over their fail budget.
pub fn failed_budgets(metrics: &Value) -> Vec<String> {
    metrics["budgets"]
        .as_object()
        .into_iter()
        .flatten()
        .filter(|(_, b)| b["status"] == "fail")
        .map(|(stage, b)| {
            format!(
                "{stage}: p99 {} µs over the fail budget of {} µs",
                b["p99_us"], b["fail_us"]
            )
        })
        .collect()
}

/// The metrics table and the latency table.
pub fn tables(metrics: &Value) -> String {
    let mut s = String::new();
    let mean = &metrics["task"]["mean"];
    let episodes = metrics["task"]["episodes"].as_array().map_or(0, Vec::len);
    let _ = write!(s, "{:<10}", "episodes");
    for (_, name) in METRICS {
        let _ = write!(s, " {name:>9}");
    }
    let _ = write!(s, "\n{episodes:<10}");
    for (key, _) in METRICS {
        let _ = write!(s, " {:>9.3}", mean[key].as_f64().unwrap_or(f64::NAN));
    }
    let _ = writeln!(s, "\n");
    if let Some(line) = mean
        .as_object()
        .and_then(|m| ne_unreachable_note(m, episodes))
    {
        let _ = writeln!(s, "{line}\n");
    }
    if let Some(line) = subgoal_line(&metrics["subgoals"]) {
        let _ = writeln!(s, "{line}\n");
    }
    let _ = writeln!(
        s,
        "{:<12} {:>9} {:>9} {:>9} {:>9} {:>9}  {:<6} (µs, after warm-up)",
        "stage", "p50", "p90", "p99", "p99.9", "max", "budget"
    );
    for stage in STAGES {
        let h = &metrics["latency_us"][stage];
        let f = |k: &str| h[k].as_f64().unwrap_or(0.0);
        if h["count"].as_u64() == Some(0) {
            // Lockstep ticks are woken by their observation: they have no wake lateness.
            let _ = writeln!(s, "{stage:<12} {:>9}  (not measured in this mode)", "-");
            continue;
        }
        let _ = writeln!(
            s,
            "{:<12} {:>9.1} {:>9.1} {:>9.1} {:>9.1} {:>9.1}  {:<6}",
            stage,
            f("p50_us"),
            f("p90_us"),
            f("p99_us"),
            f("p999_us"),
            f("max_us"),
            metrics["budgets"][stage]["status"].as_str().unwrap_or("")
        );
    }
    let unjudged: Vec<&str> = STAGES
        .into_iter()
        .filter(|stage| metrics["budgets"][*stage]["status"] == NOT_JUDGED)
        .collect();
    if !unjudged.is_empty() {
        let _ = writeln!(
            s,
            "({}: not judged in lockstep, where the controller waits for the reasoner's \
             sub-goal of the same tick, so they include the high level's compute)",
            unjudged.join(" and ")
        );
    }
    let _ = writeln!(
        s,
        "\nallocations in the loop after warm-up: {}; overruns: {}; ticks with stale inputs: {}",
        metrics["allocations_after_warmup"], metrics["overruns"], metrics["stale_ticks"]
    );
    s
}

/// A top-down map per episode: the scene, the expert's path, the driven path and the goal
/// radius.
fn maps(cfg: &Config, dir: &Path, sim: &Value) -> Result<(), RunError> {
    let split = Split::parse(&cfg.run.split)
        .ok_or_else(|| RunError::BadInput(format!("run.split = {:?}", cfg.run.split)))?;
    let loaded = load_split(&cfg.dataset.dir, split)?;
    let gt = loaded.ground_truth.unwrap_or_default();
    let maps_dir = dir.join("maps");
    std::fs::create_dir_all(&maps_dir)
        .map_err(|e| RunError::Runtime(format!("{}: cannot create: {e}", maps_dir.display())))?;
    let spec = RobotSpec::from_config(cfg);
    for e in sim["episodes"].as_array().into_iter().flatten() {
        let Some(id) = e["episode_id"].as_u64() else {
            continue;
        };
        let Some(episode) = loaded.episodes.episodes.iter().find(|x| x.episode_id == id) else {
            continue;
        };
        let scene = robovln_sim::scene::load(&scenes_dir(&cfg.dataset.dir).join(&episode.scene_id))
            .map_err(|er| RunError::BadInput(er.to_string()))?;
        let grid = spec
            .nav_grid(&scene, cfg.scene.nav_cell_m)
            .map_err(|er| RunError::BadInput(er.to_string()))?;
        let mut map = TopDownMap::new(&scene, &grid);
        if let Some(truth) = gt.get(&id) {
            let reference: Vec<Point2<f64>> = truth.locations.iter().map(|p| p.xy()).collect();
            map.stroke(&reference, [40, 120, 220], 3.0, false);
        }
        let driven: Vec<Point2<f64>> = e["driven"]
            .as_array()
            .into_iter()
            .flatten()
            .filter_map(|p| Some(Point2::new(p[0].as_f64()?, p[1].as_f64()?)))
            .collect();
        map.stroke(&driven, [220, 60, 40], 2.0, false);
        map.circle(&episode.goal_xy(), episode.goal_radius, [30, 160, 60], 2.0);
        map.save(&maps_dir.join(format!("episode-{id}.png")))
            .map_err(|er| RunError::Runtime(er.to_string()))?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)] // a test that cannot unwrap has failed

    use super::*;

    #[test]
    fn an_unreachable_end_is_left_out_of_the_ne_mean_and_counted() {
        let episodes = [
            json!({ "ne": 2.0, "success_strict": 1.0 }),
            json!({ "ne": null, "success_strict": 0.0 }),
            json!({ "ne": 4.0, "success_strict": 0.0 }),
        ];
        let mean = task_mean(&episodes);
        // Counted as zero, the unreachable end would give 2.0.
        assert_eq!(mean["ne"], 3.0);
        assert_eq!(mean[NE_UNREACHABLE], 1);
        assert_eq!(mean["success_strict"], 1.0 / 3.0);
        assert!(mean.get(SUBGOAL_AGREEMENT).is_none(), "{mean:?}");
        let note = ne_unreachable_note(&mean, episodes.len()).unwrap();
        assert!(note.contains("1 of 3 episodes"), "{note}");
    }

    #[test]
    fn lockstep_leaves_the_stages_that_wait_for_the_reasoner_unjudged() {
        let mut cfg = Config::default();
        cfg.timing.budget.input_fail_us = 1000;
        cfg.timing.budget.obs_to_cmd_fail_us = 1000;
        cfg.timing.budget.policy_fail_us = 1000;
        let slow = json!({ "p99_us": 5000.0 });
        let latency = json!({ "input": slow, "policy": slow, "obs_to_cmd": slow });
        let status = |cfg: &Config, stage: &str| budgets(cfg, &latency)[stage]["status"].clone();
        cfg.run.mode = Mode::Lockstep;
        assert_eq!(status(&cfg, "input"), NOT_JUDGED);
        assert_eq!(status(&cfg, "obs_to_cmd"), NOT_JUDGED);
        assert_eq!(status(&cfg, "policy"), "fail");
        cfg.run.mode = Mode::Realtime;
        assert_eq!(status(&cfg, "input"), "fail");
        assert_eq!(status(&cfg, "obs_to_cmd"), "fail");
    }

    #[test]
    fn every_end_reachable_gives_no_note_and_no_rows_give_no_numbers() {
        let mean = task_mean(&[json!({ "ne": 1.5, "subgoal_agreement": 0.5 })]);
        assert_eq!(mean[NE_UNREACHABLE], 0);
        assert_eq!(mean[SUBGOAL_AGREEMENT], 0.5);
        assert_eq!(ne_unreachable_note(&mean, 1), None);
        let none = task_mean(&[]);
        assert!(none["ne"].is_null() && none["spl"].is_null(), "{none:?}");
    }
}

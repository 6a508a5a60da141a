//! `bench loop`, `bench ipc` and the closed loop of `bench sim`: the runtime's timer, its
//! transport and the whole sim-in-the-loop, each as a table or JSON, naming the machine.

use std::fmt::Write as _;

use robovln_config::Config;
use serde_json::{Value, json};

use super::{r2, ratio};
use crate::bench::ipc::IpcRow;
use crate::bench::machine;
use crate::bench::timer::TimerRow;
use crate::cli::CliError;
use crate::latency::Summary;
use crate::run;

fn summary_json(s: &Summary) -> Value {
    json!({
        "count": s.count,
        "p50_us": r2(s.p50_us),
        "p99_us": r2(s.p99_us),
        "p999_us": r2(s.p999_us),
        "max_us": r2(s.max_us),
    })
}

fn summary_cells(s: &Summary) -> String {
    format!(
        "{:>9.1} {:>9.1} {:>9.1} {:>9.1}",
        s.p50_us, s.p99_us, s.p999_us, s.max_us
    )
}

/// Per rate, the runtime loop's p50 and p99 lateness over the bare loop's.
fn over_floor(rows: &[TimerRow]) -> Vec<(f64, f64, f64)> {
    let mut out = Vec::new();
    for bare in rows.iter().filter(|r| r.method == "bare") {
        if let Some(rt) = rows
            .iter()
            .find(|r| r.method == "runtime" && r.rate_hz == bare.rate_hz)
        {
            out.push((
                bare.rate_hz,
                ratio(rt.late.p50_us, bare.late.p50_us),
                ratio(rt.late.p99_us, bare.late.p99_us),
            ));
        }
    }
    out
}

pub(super) fn timer_json(rows: &[TimerRow]) -> Value {
    json!({
        "machine": machine(),
        "runtime_over_floor": over_floor(rows).iter().map(|(hz, p50, p99)| json!({
            "rate_hz": hz, "p50": r2(*p50), "p99": r2(*p99),
        })).collect::<Vec<_>>(),
        "rows": rows.iter().map(|r| json!({
            "method": r.method,
            "rate_hz": r.rate_hz,
            "ticks": r.ticks,
            "wake_late": summary_json(&r.late),
            "overruns": r.overruns,
            "drift_us": r2(r.drift_us),
        })).collect::<Vec<_>>(),
    })
}

pub(super) fn timer_table(rows: &[TimerRow]) -> String {
    let mut s = format!("wake lateness on {}\n\n", machine());
    let _ = writeln!(
        s,
        "{:>8} {:<10} {:>7} {:>9} {:>9} {:>9} {:>9} {:>9} {:>11}",
        "rate Hz",
        "method",
        "ticks",
        "p50 µs",
        "p99 µs",
        "p99.9 µs",
        "max µs",
        "overruns",
        "drift µs"
    );
    for r in rows {
        let _ = writeln!(
            s,
            "{:>8} {:<10} {:>7} {} {:>9} {:>11.1}",
            r.rate_hz,
            r.method,
            r.ticks,
            summary_cells(&r.late),
            r.overruns,
            r.drift_us
        );
    }
    s.push('\n');
    for (hz, p50, p99) in over_floor(rows) {
        let _ = writeln!(
            s,
            "{hz} Hz: the runtime wakes {p50:.2}× the floor's lateness at p50, {p99:.2}× at p99"
        );
    }
    s.push_str(
        "\nbare: clock_nanosleep to absolute deadlines and nothing else, this machine's floor;\n\
         runtime: the controller's schedule (timing.spin_us of spin) with a controller step per \
         tick;\nrelative: sleep(period) after each wake, whose lateness adds up into drift.\n",
    );
    s
}

pub(super) fn ipc_json(rows: &[IpcRow]) -> Value {
    json!({
        "machine": machine(),
        "rows": rows.iter().map(|r| json!({
            "message": r.message,
            "bytes": r.bytes,
            "transport": r.transport,
            "one_way": summary_json(&r.one_way),
            "round_trip": summary_json(&r.round_trip),
        })).collect::<Vec<_>>(),
        "one_way_p50_ratio_mpsc_over_iceoryx2": ratios(rows),
    })
}

/// Per message, the baseline's one-way p50 over iceoryx2's.
fn ratios(rows: &[IpcRow]) -> Value {
    let mut out = serde_json::Map::new();
    for m in ["observation", "ping"] {
        let p50 = |t: &str| {
            rows.iter()
                .find(|r| r.message == m && r.transport == t)
                .map(|r| r.one_way.p50_us)
        };
        if let (Some(ours), Some(base)) = (p50("iceoryx2"), p50("mpsc")) {
            out.insert(m.to_owned(), json!(r2(ratio(base, ours))));
        }
    }
    Value::Object(out)
}

pub(super) fn ipc_table(rows: &[IpcRow]) -> String {
    let mut s = format!("transport latency between two threads on {}\n\n", machine());
    let _ = writeln!(
        s,
        "{:<12} {:>8} {:<9} {:<10} {:>9} {:>9} {:>9} {:>9}",
        "message", "bytes", "transport", "", "p50 µs", "p99 µs", "p99.9 µs", "max µs"
    );
    for r in rows {
        for (what, h) in [("one way", &r.one_way), ("round trip", &r.round_trip)] {
            let _ = writeln!(
                s,
                "{:<12} {:>8} {:<9} {:<10} {}",
                r.message,
                r.bytes,
                r.transport,
                what,
                summary_cells(h)
            );
        }
    }
    let _ = writeln!(
        s,
        "\none-way p50, mpsc / iceoryx2: {}\nEvery message finds its receiver asleep, so each \
         includes an event wake-up; mpsc copies the payload, iceoryx2 lends it.",
        ratios(rows)
    );
    s
}

/// One closed-loop measurement: the expert over `episodes` episodes, as threads or processes.
#[derive(Debug, Clone)]
pub(super) struct LoopRow {
    processes: &'static str,
    ticks: u64,
    wall_s: f64,
    real_time_factor: f64,
    obs_to_cmd: Value,
}

/// Runs the lockstep sim-in-the-loop with the expert, in threads and in three processes.
pub(super) fn closed_loop(cfg: &Config, episodes: u32) -> Result<Vec<LoopRow>, CliError> {
    let mut cfg = cfg.clone();
    cfg.run.episodes = episodes;
    cfg.run.mode = robovln_config::Mode::Lockstep;
    cfg.agent.kind = robovln_config::AgentKind::Expert;
    run::ensure_dataset(&cfg)?;
    let base = std::env::temp_dir().join(format!("robovln-bench-sim-{}", std::process::id()));
    let mut rows = Vec::new();
    for (in_process, name) in [(true, "threads"), (false, "three processes")] {
        cfg.run.in_process = in_process;
        let dir = base.join(if in_process { "threads" } else { "processes" });
        let domain = format!("robovln-bench/sim-{}-{}", std::process::id(), rows.len());
        tracing::info!("closed loop over {episodes} episodes, {name}");
        let r = run::execute(&cfg, &dir, domain)?;
        let m = &r.metrics;
        rows.push(LoopRow {
            processes: name,
            ticks: m["ticks"].as_u64().unwrap_or(0),
            wall_s: m["wall_seconds"].as_f64().unwrap_or(0.0),
            real_time_factor: m["real_time_factor"].as_f64().unwrap_or(0.0),
            obs_to_cmd: m["latency_us"]["obs_to_cmd"].clone(),
        });
    }
    let _ = std::fs::remove_dir_all(&base);
    Ok(rows)
}

pub(super) fn loop_json(rows: &[LoopRow]) -> Value {
    Value::Array(
        rows.iter()
            .map(|r| {
                json!({
                    "processes": r.processes,
                    "ticks": r.ticks,
                    "wall_seconds": r2(r.wall_s),
                    "ticks_per_second": r2(r.ticks as f64 / r.wall_s.max(1e-9)),
                    "real_time_factor": r2(r.real_time_factor),
                    "obs_to_cmd_us": r.obs_to_cmd,
                })
            })
            .collect(),
    )
}

pub(super) fn loop_table(rows: &[LoopRow]) -> String {
    let mut s = String::from(
        "\nclosed loop: lockstep sim-in-the-loop with the expert (render, reasoner, controller, \
         recorder)\n",
    );
    let _ = writeln!(
        s,
        "{:<16} {:>7} {:>9} {:>9} {:>12} {:>16}",
        "roles as", "ticks", "wall s", "ticks/s", "× real time", "obs→cmd p99 µs"
    );
    for r in rows {
        let _ = writeln!(
            s,
            "{:<16} {:>7} {:>9.2} {:>9.0} {:>12.1} {:>16.1}",
            r.processes,
            r.ticks,
            r.wall_s,
            r.ticks as f64 / r.wall_s.max(1e-9),
            r.real_time_factor,
            r.obs_to_cmd["p99_us"].as_f64().unwrap_or(0.0)
        );
    }
    s
}

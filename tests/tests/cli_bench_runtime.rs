//! `robovln bench loop | ipc | sim`: the runtime's benchmarks run, time what they say, and
//! name the machine. Their numbers are reported, never asserted: these machines are shared.

#![allow(clippy::unwrap_used)] // a test that cannot unwrap has failed

use robovln_tests::{robovln, small_benchmark};
use serde_json::Value;

fn json_of(args: &[&str]) -> Value {
    let o = robovln(args);
    assert!(
        o.status.success(),
        "{args:?}: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    serde_json::from_slice(&o.stdout).unwrap()
}

#[test]
fn bench_loop_times_every_tick_at_both_rates_every_way() {
    let v = json_of(&["bench", "loop", "--seconds", "1", "--json"]);
    assert!(v["machine"].as_str().unwrap().contains("cores"), "{v}");
    let rows = v["rows"].as_array().unwrap();
    let shape: Vec<(f64, &str, u64)> = rows
        .iter()
        .map(|r| {
            (
                r["rate_hz"].as_f64().unwrap(),
                r["method"].as_str().unwrap(),
                r["wake_late"]["count"].as_u64().unwrap(),
            )
        })
        .collect();
    assert_eq!(
        shape,
        [
            (30.0, "bare", 30),
            (30.0, "runtime", 30),
            (30.0, "relative", 30),
            (1000.0, "bare", 1000),
            (1000.0, "runtime", 1000),
            (1000.0, "relative", 1000)
        ]
    );
    for r in rows {
        let w = &r["wake_late"];
        assert!(w["p50_us"].as_f64() <= w["p99_us"].as_f64(), "{r}");
        assert!(w["p99_us"].as_f64() <= w["max_us"].as_f64(), "{r}");
    }
    assert!(v["realtime_setup"].is_array());
    let ratios = v["runtime_over_floor"].as_array().unwrap();
    assert_eq!(ratios.len(), 2);
    assert!(
        ratios.iter().all(|r| r["p50"].as_f64().unwrap() > 0.0),
        "{v}"
    );
}

#[test]
fn bench_ipc_times_both_messages_on_both_transports() {
    let v = json_of(&["bench", "ipc", "--samples", "50", "--json"]);
    let rows = v["rows"].as_array().unwrap();
    assert_eq!(rows.len(), 4);
    for r in rows {
        assert_eq!(r["one_way"]["count"], 50, "{r}");
        assert_eq!(r["round_trip"]["count"], 50, "{r}");
    }
    assert!(v["one_way_p50_ratio_mpsc_over_iceoryx2"]["observation"].is_number());
}

#[test]
fn bench_sim_runs_the_closed_loop_in_threads_and_processes() {
    let data = format!("dataset.dir={}", small_benchmark().display());
    let v = json_of(&[
        "bench",
        "sim",
        "--steps",
        "100",
        "--loop-episodes",
        "1",
        "--set",
        &data,
        "--set",
        "run.assets_dir=/nonexistent",
        "--json",
    ]);
    let rows = v["closed_loop"].as_array().unwrap();
    let names: Vec<&str> = rows
        .iter()
        .map(|r| r["processes"].as_str().unwrap())
        .collect();
    assert_eq!(names, ["threads", "three processes"]);
    // The same episode either way.
    assert_eq!(rows[0]["ticks"], rows[1]["ticks"]);
    for r in rows {
        assert!(r["ticks"].as_u64().unwrap() > 10, "{r}");
        assert!(r["real_time_factor"].as_f64().unwrap() > 0.0, "{r}");
    }
}

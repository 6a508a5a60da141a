//! `robovln eval stop-grid`: a floor scored from the shipped HCM's record is what an
//! evaluation at that floor gives, episode by episode; records that cannot say, and floors
//! out of range, exit 2.

#![allow(clippy::unwrap_used)] // a test that cannot unwrap has failed

use std::path::{Path, PathBuf};

use robovln_tests::{assert_refused, robovln, small_benchmark};
use serde_json::Value;

fn shipped() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../assets/small")
}

/// The shipped HCM over the first `episodes` val_unseen episodes of the small benchmark, in
/// process: its eval.json.
fn eval(out: &Path, episodes: &str, extra: &[&str]) -> Value {
    let data = small_benchmark().display().to_string();
    let weights = shipped().display().to_string();
    let mut args = vec![
        "eval",
        "--agent",
        "hcm",
        "--weights",
        &weights,
        "--data",
        &data,
        "--split",
        "val_unseen",
        "--episodes",
        episodes,
        "--in-process",
        "--out",
        out.to_str().unwrap(),
        "--json",
        "--set",
        "record.image_every=0",
        "--set",
        "record.maps=false",
    ];
    args.extend_from_slice(extra);
    let o = robovln(&args);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    serde_json::from_slice(&o.stdout).unwrap()
}

fn grid(record: &Path, floors: &str, ticks: &str) -> std::process::Output {
    robovln(&[
        "eval",
        "stop-grid",
        record.to_str().unwrap(),
        "--floor",
        floors,
        "--from-tick",
        ticks,
        "--json",
    ])
}

fn steps(split: &Value) -> Vec<u64> {
    split["episodes"]
        .as_array()
        .unwrap()
        .iter()
        .map(|e| e["steps"].as_f64().unwrap() as u64)
        .collect()
}

#[test]
fn a_floor_scored_from_a_record_is_what_an_evaluation_at_it_gives() {
    let tmp = tempfile::tempdir().unwrap();
    let recorded = eval(&tmp.path().join("recorded"), "3", &["--record"]);
    let split = &recorded["splits"][0];
    let record = tmp.path().join("recorded/val_unseen/run.mcap");

    let o = grid(&record, "0.02,0.05,0.1,0.2", "0,30");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let g: Value = serde_json::from_slice(&o.stdout).unwrap();
    // As recorded, the grid scores what the evaluation did.
    assert_eq!(
        steps(split),
        g["recorded"]["steps"]
            .as_array()
            .unwrap()
            .iter()
            .map(|s| s.as_u64().unwrap())
            .collect::<Vec<_>>()
    );
    for (key, metric) in [("success_strict", "success_strict"), ("spl", "spl")] {
        let (a, b) = (
            g["recorded"][key].as_f64().unwrap(),
            split["mean"][metric].as_f64().unwrap(),
        );
        assert!((a - b).abs() < 1e-9, "{key}: {a} against {b}");
    }
    let cells = g["cells"].as_array().unwrap();
    assert_eq!(cells.len(), 8, "every floor at every tick");
    // The first floor that ends some episode sooner than it ran: run at it, every episode
    // ends where the grid said, and scores as it said.
    let sooner = cells
        .iter()
        .find(|c| c["steps"] != g["recorded"]["steps"])
        .expect("a floor of 0.02 from tick 0 stops the shipped HCM sooner somewhere");
    let floor = &sooner["floor"];
    let run = eval(
        &tmp.path().join("floored"),
        "3",
        &[
            "--set",
            &format!("agent.stop_phase_floor={}", floor["probability"]),
            "--set",
            &format!("agent.stop_phase_floor_tick={}", floor["from_tick"]),
        ],
    );
    let ran = &run["splits"][0];
    let predicted: Vec<u64> = sooner["steps"]
        .as_array()
        .unwrap()
        .iter()
        .map(|s| s.as_u64().unwrap())
        .collect();
    assert_eq!(steps(ran), predicted, "{floor}");
    for key in ["success_strict", "spl"] {
        let (a, b) = (
            sooner[key].as_f64().unwrap(),
            ran["mean"][key].as_f64().unwrap(),
        );
        assert!(
            (a - b).abs() < 1e-9,
            "{floor} {key}: {a} predicted, {b} run"
        );
    }

    // A record whose stop phase ran for three ticks cannot say where a sooner one ends.
    let ticks = eval(
        &tmp.path().join("ticks"),
        "1",
        &[
            "--record",
            "--set",
            "eval.max_steps=30",
            "--set",
            "agent.stop_phase_ticks=3",
        ],
    );
    assert_eq!(ticks["splits"][0]["episodes"].as_array().unwrap().len(), 1);
    assert_refused(
        &grid(&tmp.path().join("ticks/val_unseen/run.mcap"), "0.1", "0"),
        &["run.mcap", "agent.stop_phase_ticks = 3"],
    );
    // A floor of 1 or more is no floor; a file that is no record is refused.
    assert_refused(&grid(&record, "0.1,1", "0"), &["--floor 1"]);
    let missing = tmp.path().join("missing.mcap");
    assert_refused(&grid(&missing, "0.1", "0"), &["missing.mcap"]);
}

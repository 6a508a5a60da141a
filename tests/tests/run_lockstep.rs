//! `robovln run` end to end in lockstep: the expert over three processes and over threads,
//! repeatable run after run, undisturbed by a concurrent run, with no allocation in the loop.

#![allow(clippy::unwrap_used)] // a test that cannot unwrap has failed

use std::path::Path;

use robovln_runtime::replay::read_channels;
use robovln_tests::{assert_replays_bit_for_bit, robovln, robovln_bin, small_benchmark};
use serde_json::Value;

fn dataset() -> &'static Path {
    small_benchmark()
}

fn run(out: &Path, extra: &[&str]) -> Value {
    let data = format!("dataset.dir={}", dataset().display());
    let mut args = vec![
        "run",
        "--agent",
        "expert",
        "--episodes",
        "5",
        "--out",
        out.to_str().unwrap(),
        "--set",
        &data,
        "--set",
        "timing.strict_alloc=true",
        "--json",
    ];
    args.extend_from_slice(extra);
    let r = robovln(&args);
    assert!(
        r.status.success(),
        "run failed: {}",
        String::from_utf8_lossy(&r.stderr)
    );
    let printed: Value = serde_json::from_slice(&r.stdout).unwrap();
    let written: Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("metrics.json")).unwrap()).unwrap();
    assert_eq!(printed, written, "--json prints metrics.json");
    written
}

fn driven(out: &Path) -> Value {
    let sim: Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("sim.json")).unwrap()).unwrap();
    sim["episodes"]
        .as_array()
        .unwrap()
        .iter()
        .map(|e| e["driven"].clone())
        .collect()
}

#[test]
fn two_runs_give_identical_task_metrics_and_the_expert_succeeds() {
    let tmp = tempfile::tempdir().unwrap();
    let (a, b) = (tmp.path().join("A"), tmp.path().join("B"));
    let ma = run(&a, &[]);
    let mb = run(&b, &[]);
    assert_eq!(ma["task"], mb["task"], "task metrics differ between runs");
    assert_eq!(driven(&a), driven(&b));
    let episodes = ma["task"]["episodes"].as_array().unwrap();
    assert_eq!(episodes.len(), 5);
    let sr = ma["task"]["mean"]["success_strict"].as_f64().unwrap();
    assert!(sr >= 0.9, "the expert's strict success rate is {sr}");
    assert_eq!(ma["processes"], "three processes");
    assert_eq!(ma["allocations_after_warmup"], 0);
    assert_eq!(ma["allocations_counted"], true);
    // The expert's sub-goals are the oracle's own: no choice of a high level to compare.
    assert!(ma["subgoals"].is_null(), "{}", ma["subgoals"]);
    assert!(
        episodes
            .iter()
            .all(|e| e.get("subgoal_agreement").is_none())
    );
    for stage in ["input", "policy", "safety", "publish", "obs_to_cmd"] {
        assert!(
            ma["latency_us"][stage]["count"].as_u64().unwrap() > 0,
            "{stage}"
        );
    }
    for f in ["report.md", "config.toml", "maps/episode-1.png"] {
        assert!(a.join(f).exists(), "{f} written");
    }

    // The records hold the same decoded messages on every channel but the timing.
    let (ra, rb) = (
        read_channels(&a.join("run.mcap")).unwrap(),
        read_channels(&b.join("run.mcap")).unwrap(),
    );
    assert_eq!(ra.keys().collect::<Vec<_>>(), rb.keys().collect::<Vec<_>>());
    for (topic, messages) in &ra {
        assert!(!messages.is_empty(), "{topic} is empty");
        if topic != "/timing" {
            assert!(messages == &rb[topic], "{topic} differs between runs");
        }
    }
    let ticks: u64 = episodes
        .iter()
        .map(|e| e["steps"].as_f64().unwrap() as u64 + 1)
        .sum();
    assert_eq!(
        ra["/cmd"].len() as u64,
        ticks,
        "one command per tick, the stop included"
    );
    assert_eq!(ra["/recorder"][0]["dropped_ticks"], 0);
    assert_eq!(ra["/recorder"][0]["dropped_frames"], 0);
    let frames = ra["/camera/rgb"].len();
    assert!(frames > 0 && frames == ra["/camera/depth"].len());

    // A fresh controller fed the recorded inputs answers with the recorded commands.
    assert_replays_bit_for_bit(&a.join("run.mcap"), ticks);
}

#[test]
fn a_record_that_is_not_an_mcap_is_bad_input() {
    let tmp = tempfile::tempdir().unwrap();
    let fake = tmp.path().join("run.mcap");
    std::fs::write(&fake, b"not an mcap").unwrap();
    let r = robovln(&["replay", fake.to_str().unwrap()]);
    assert_eq!(r.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&r.stderr).contains("run.mcap"));
}

#[test]
fn threads_drive_the_same_trajectories_as_three_processes() {
    let tmp = tempfile::tempdir().unwrap();
    let (p, t) = (tmp.path().join("processes"), tmp.path().join("threads"));
    let mp = run(&p, &[]);
    let mt = run(&t, &["--in-process"]);
    assert_eq!(mt["processes"], "threads");
    assert_eq!(driven(&p), driven(&t));
    assert_eq!(mp["task"], mt["task"]);
    // --skip passes over the split's first episodes and takes --episodes from there: episodes
    // 3–5, which both runs hold, drive as they did.
    let skipped = run(&tmp.path().join("skip2"), &["--in-process", "--skip", "2"]);
    let all = mt["task"]["episodes"].as_array().unwrap();
    let rest = skipped["task"]["episodes"].as_array().unwrap();
    assert!(rest.len() >= 3, "{}", rest.len());
    assert_eq!(rest[..3], all[2..]);
    assert_ne!(rest[0], all[0]);
}

#[test]
fn concurrent_runs_under_their_own_domains_do_not_disturb_each_other() {
    let tmp = tempfile::tempdir().unwrap();
    let data = format!("dataset.dir={}", dataset().display());
    let spawn = |name: &str, domain: &str| {
        std::process::Command::new(robovln_bin())
            .args([
                "run",
                "--agent",
                "expert",
                "--episodes",
                "5",
                "--domain",
                domain,
                "--set",
                &data,
                "--out",
            ])
            .arg(tmp.path().join(name))
            .stdout(std::process::Stdio::null())
            .stderr(std::process::Stdio::piped())
            .spawn()
            .unwrap()
    };
    let first = spawn("one", "robovln/test-one");
    let second = spawn("two", "robovln/test-two");
    for child in [first, second] {
        let out = child.wait_with_output().unwrap();
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
    }
    assert_eq!(
        driven(&tmp.path().join("one")),
        driven(&tmp.path().join("two"))
    );
}

#[test]
fn an_agent_without_weights_is_refused_with_status_2_before_any_role_starts() {
    let tmp = tempfile::tempdir().unwrap();
    let data = format!("dataset.dir={}", dataset().display());
    let weights = format!("agent.weights_dir={}", tmp.path().join("none").display());
    let out = tmp.path().join("x");
    let r = robovln(&[
        "run",
        "--set",
        &data,
        "--set",
        &weights,
        "--out",
        out.to_str().unwrap(),
        "--agent",
        "cma",
    ]);
    assert_eq!(r.status.code(), Some(2));
    let err = String::from_utf8_lossy(&r.stderr);
    assert!(
        err.contains("error:")
            && err.contains("high_level.safetensors")
            && err.contains("robovln train --agent cma"),
        "{err}"
    );
    assert!(!out.join("sim.json").exists(), "no role ran");
}

#[test]
fn a_run_without_the_recorder_neither_writes_nor_lists_a_record() {
    let tmp = tempfile::tempdir().unwrap();
    let data = format!("dataset.dir={}", dataset().display());
    let out = tmp.path().join("quiet");
    let r = robovln(&[
        "run",
        "--agent",
        "expert",
        "--episodes",
        "1",
        "--in-process",
        "--set",
        &data,
        "--set",
        "record.enabled=false",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let said = String::from_utf8(r.stdout).unwrap();
    let closing = said.lines().rfind(|l| l.starts_with("outputs in")).unwrap();
    assert!(closing.ends_with("maps/"), "{closing}");
    assert!(!out.join("run.mcap").exists());
}

//! The runtime in real time: the roles as separate processes under one domain, each on its own
//! clock. Killing the reasoner makes the controller stop the robot on its own; killing the
//! controller too leaves the sim's watchdog to stop it; killing the recorder last leaves a
//! record that reads back up to its last chunk.

#![allow(clippy::unwrap_used)] // a test that cannot unwrap has failed

use std::io::{BufRead, BufReader};
use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::sync::mpsc;
use std::time::{Duration, Instant};

use robovln_runtime::replay::{read_channels, read_record};
use robovln_tests::{robovln, robovln_bin, small_benchmark};
use serde_json::Value;

/// Control period at the default 30 Hz [ms].
const PERIOD_MS: f64 = 1000.0 / 30.0;
/// The sub-goal staleness limit the test runs with [ms]; not a whole number of periods, so
/// the tick it expires on is not decided by rounding.
const SUBGOAL_STALE_MS: f64 = 250.0;

fn settings(dataset: &Path, domain: &str) -> Vec<String> {
    let mut args: Vec<String> = ["--mode", "realtime", "--domain", domain]
        .map(String::from)
        .to_vec();
    for s in [
        format!("dataset.dir={}", dataset.display()),
        // The expert: the test is about the roles' failure handling, not a learned agent.
        "agent.kind=expert".into(),
        "run.split=val_unseen".into(),
        "run.episodes=1".into(),
        // Eight seconds of episode: the kills come well inside it.
        "eval.max_steps=240".into(),
        format!("timing.subgoal_stale_ms={SUBGOAL_STALE_MS}"),
        "timing.observation_stale_ms=100".into(),
        "timing.command_timeout_ms=200".into(),
        "timing.strict_alloc=true".into(),
    ] {
        args.push("--set".into());
        args.push(s);
    }
    args
}

struct Role {
    name: &'static str,
    child: Child,
}

fn start(
    name: &'static str,
    common: &[String],
    extra: &[String],
    lines: &mpsc::Sender<String>,
) -> Role {
    let mut child = Command::new(robovln_bin())
        .arg(name)
        .args(common)
        .args(extra)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let stderr = child.stderr.take().unwrap();
    let tx = lines.clone();
    std::thread::spawn(move || {
        for line in BufReader::new(stderr).lines().map_while(Result::ok) {
            let _ = tx.send(format!("{name}: {line}"));
        }
    });
    Role { name, child }
}

fn wait_exit(role: &mut Role, within: Duration) -> std::process::ExitStatus {
    let began = Instant::now();
    loop {
        if let Some(status) = role.child.try_wait().unwrap() {
            return status;
        }
        if began.elapsed() > within {
            let _ = role.child.kill();
            panic!("{} did not finish within {within:?}", role.name);
        }
        std::thread::sleep(Duration::from_millis(50));
    }
}

fn f(v: &Value) -> f64 {
    v.as_f64().unwrap()
}

#[test]
fn killed_peers_end_in_a_stopped_robot_and_a_readable_record() {
    let dataset = small_benchmark();
    let tmp = tempfile::tempdir().unwrap();
    let run_dir = tmp.path().join("run");
    std::fs::create_dir_all(&run_dir).unwrap();
    let domain = format!("robovln-test/realtime-kill-{}", std::process::id());
    let common = settings(dataset, &domain);
    let dir = vec!["--run-dir".to_string(), run_dir.display().to_string()];
    let (tx, rx) = mpsc::channel();
    let mut log = Vec::new();

    let mut recorder = start("record", &common, &dir, &tx);
    let mut controller = start("control", &common, &dir, &tx);
    let mut reasoner = start("reason", &common, &dir, &tx);
    let mut sim = start("sim", &common, &dir, &tx);

    // The episode starts once every port is connected.
    let began = Instant::now();
    loop {
        let line = rx
            .recv_timeout(Duration::from_secs(60))
            .unwrap_or_else(|_| {
                panic!(
                    "the episode did not start within 60 s; log so far:\n{}",
                    log.join("\n")
                )
            });
        let started = line.starts_with("sim:") && line.contains("starts in");
        log.push(line);
        if started {
            break;
        }
        assert!(
            began.elapsed() < Duration::from_secs(60),
            "{}",
            log.join("\n")
        );
    }
    std::thread::sleep(Duration::from_millis(1500));
    reasoner.child.kill().unwrap();
    let _ = reasoner.child.wait();
    std::thread::sleep(Duration::from_millis(1500));
    assert!(
        controller.child.try_wait().unwrap().is_none(),
        "the controller outlives its reasoner"
    );
    controller.child.kill().unwrap();
    let _ = controller.child.wait();
    // The recorder last, once it has closed a chunk past the controller's death.
    std::thread::sleep(Duration::from_millis(1500));
    recorder.child.kill().unwrap();
    let _ = recorder.child.wait();

    let sim_status = wait_exit(&mut sim, Duration::from_secs(30));
    log.extend(rx.try_iter());
    let log = log.join("\n");
    assert!(sim_status.success(), "the sim finishes its episode:\n{log}");

    // The record written up to the kill reads back, with the controller's ticks up to its
    // death.
    let record = read_record(&run_dir.join("run.mcap")).unwrap();
    assert!(
        record.unfinished,
        "the recorder was killed before finishing its file"
    );
    let channels = record.channels;
    let cmds = &channels["/cmd"];
    let goals = &channels["/subgoal"];
    assert!(
        cmds.iter()
            .any(|c| c["source"] == "expert" && f(&c["v"]) > 0.0),
        "the robot drove before the kill"
    );
    // The last sub-goal the controller got, and the tick by which it must have stopped.
    let last_goal = goals
        .iter()
        .map(|g| g["loop_tick"].as_u64().unwrap())
        .max()
        .unwrap();
    let limit = (SUBGOAL_STALE_MS / PERIOD_MS).ceil() as u64 + 2;
    let after: Vec<&Value> = cmds
        .iter()
        .filter(|c| c["loop_tick"].as_u64().unwrap() >= last_goal + limit)
        .collect();
    for c in &after {
        assert!(
            f(&c["v"]) == 0.0 && f(&c["omega"]) == 0.0 && c["source"] == "safety",
            "tick {} of the controller, {limit} ticks after its last sub-goal, commands {c}",
            c["loop_tick"]
        );
    }
    // The controller kept ticking between the two kills (1.5 s, 45 ticks at 30 Hz).
    assert!(
        after.len() >= 25,
        "only {} ticks after the reasoner died",
        after.len()
    );

    // The controller's running summary, once a second while it lived.
    let diagnostics = &channels["/diagnostics"];
    assert!(diagnostics.len() >= 2, "{diagnostics:?}");
    let ticks: Vec<u64> = diagnostics
        .iter()
        .map(|d| d["ticks"].as_u64().unwrap())
        .collect();
    assert!(ticks.windows(2).all(|w| w[0] < w[1]), "{ticks:?}");
    assert!(
        diagnostics
            .iter()
            .all(|d| d["allocations"] == 0 && d["realtime"] == true)
    );

    // The sim's watchdog took over from the dead controller.
    let summary: Value =
        serde_json::from_str(&std::fs::read_to_string(run_dir.join("sim.json")).unwrap()).unwrap();
    let watchdog = &summary["watchdog"];
    assert!(watchdog["trips"].as_u64().unwrap() >= 1, "{summary}");
    assert!(
        watchdog["stopped_steps"].as_u64().unwrap() >= 30,
        "{summary}"
    );
    let episode = &summary["episodes"][0];
    assert_eq!(
        episode["final_velocity"],
        serde_json::json!([0.0, 0.0]),
        "{episode}"
    );
    assert!(log.contains("sim watchdog"), "{log}");
}

#[test]
fn a_supervised_real_time_run_reaches_the_goal() {
    let dataset = small_benchmark();
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("rt");
    let data = format!("dataset.dir={}", dataset.display());
    let r = robovln(&[
        "run",
        "--agent",
        "expert",
        "--mode",
        "realtime",
        "--episodes",
        "1",
        "--out",
        out.to_str().unwrap(),
        "--set",
        &data,
        "--set",
        "timing.strict_alloc=true",
        "--json",
    ]);
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let m: Value = serde_json::from_slice(&r.stdout).unwrap();
    assert_eq!(m["mode"], "realtime");
    assert_eq!(m["task"]["mean"]["success_strict"], 1.0, "{m}");
    assert_eq!(m["allocations_after_warmup"], 0);
    assert!(
        m["latency_us"]["wake"]["count"].as_u64().unwrap() > 30,
        "{m}"
    );
    assert!(m["overruns"].is_u64(), "{m}");
}

/// Runs `robovln ARGS`, sends SIGTERM to it alone (as a service manager does) `after` its
/// first episode starts, checks that it exits 130 saying it was interrupted, and returns its
/// log.
fn sigterm_after_the_first_episode_starts(args: &[&str], after: Duration) -> String {
    let mut child = Command::new(robovln_bin())
        .args(args)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let stderr = child.stderr.take().unwrap();
    let (tx, rx) = mpsc::channel();
    std::thread::spawn(move || {
        for line in BufReader::new(stderr).lines().map_while(Result::ok) {
            let _ = tx.send(line);
        }
    });
    let mut log = Vec::new();
    loop {
        let line = rx.recv_timeout(Duration::from_secs(60)).unwrap();
        let started = line.contains("starts in");
        log.push(line);
        if started {
            break;
        }
    }
    std::thread::sleep(after);
    assert!(send_sigterm(child.id()), "kill -TERM runs");
    let status = wait_exit(&mut Role { name: "run", child }, Duration::from_secs(30));
    log.extend(rx.try_iter());
    let log = log.join("\n");
    assert_eq!(status.code(), Some(130), "{log}");
    assert!(log.contains("interrupted"), "{log}");
    log
}

#[test]
fn sigterm_stops_every_role_and_closes_the_record() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("stopped");
    let data = format!("dataset.dir={}", small_benchmark().display());
    let out_arg = out.to_string_lossy();
    sigterm_after_the_first_episode_starts(
        &[
            "run",
            "--agent",
            "expert",
            "--mode",
            "realtime",
            "--episodes",
            "3",
            "--out",
            &out_arg,
            "--set",
            &data,
        ],
        Duration::from_secs(1),
    );
    let channels = read_channels(&out.join("run.mcap")).unwrap();
    assert!(
        channels["/cmd"].len() > 10,
        "the record holds the ticks before the signal"
    );
    let recorder: Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("recorder.json")).unwrap()).unwrap();
    assert!(recorder["ticks"].as_u64().unwrap() > 10, "{recorder}");
}

#[test]
fn sigterm_stops_a_lockstep_evaluation_whose_answers_never_keep_it_waiting() {
    // In lockstep every answer comes within a wait's slice, so a role that looked for the
    // signal only when a slice ran out went on to the end of the split.
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("eval");
    let data = format!("dataset.dir={}", small_benchmark().display());
    let out_arg = out.to_string_lossy();
    let log = sigterm_after_the_first_episode_starts(
        &[
            "eval",
            "--agent",
            "expert",
            "--split",
            "val_unseen",
            "--in-process",
            "--out",
            &out_arg,
            "--set",
            &data,
        ],
        Duration::ZERO,
    );
    // "episode 7 (1/6) starts in ...": the split's size, and its last episode never starts.
    let first = log.lines().find(|l| l.contains("starts in")).unwrap();
    let n: usize = first
        .split("(1/")
        .nth(1)
        .unwrap()
        .split(')')
        .next()
        .unwrap()
        .parse()
        .unwrap();
    assert!(n >= 4, "{first}");
    assert!(
        !log.contains(&format!("({n}/{n}) starts")),
        "it ran on to the end: {log}"
    );
    assert!(
        !out.join("eval.json").exists(),
        "no table is written for a split cut short"
    );
}

/// `kill -TERM pid`.
fn send_sigterm(pid: u32) -> bool {
    Command::new("kill")
        .args(["-TERM", &pid.to_string()])
        .status()
        .is_ok_and(|s| s.success())
}

//! `robovln eval`: the paper-style table of an agent on whole splits, sharded and merged back
//! to the same numbers as one run, or started past a split's first episodes; bad shards,
//! skips past the split's end, mismatched merges and a split the benchmark lacks exit 2.

#![allow(clippy::unwrap_used)] // a test that cannot unwrap has failed

use std::path::Path;

use robovln_tests::{assert_refused, robovln, small_benchmark};
use serde_json::Value;

fn eval(out: &Path, extra: &[&str]) -> std::process::Output {
    eval_agent("random", out, extra)
}

fn eval_agent(agent: &str, out: &Path, extra: &[&str]) -> std::process::Output {
    let data = small_benchmark().display().to_string();
    let mut args = vec![
        "eval",
        "--agent",
        agent,
        "--data",
        &data,
        "--split",
        "val_seen",
        "--split",
        "val_unseen",
        "--episodes",
        "3",
        "--in-process",
        "--out",
        out.to_str().unwrap(),
        "--json",
    ];
    args.extend_from_slice(extra);
    robovln(&args)
}

/// `robovln eval merge SHARDS... --out OUT --json`.
fn merge(shards: &[&Path], out: &Path) -> std::process::Output {
    let mut args = vec!["eval", "merge"];
    args.extend(shards.iter().map(|d| d.to_str().unwrap()));
    args.extend(["--out", out.to_str().unwrap(), "--json"]);
    robovln(&args)
}

fn report(o: &std::process::Output) -> Value {
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    serde_json::from_slice(&o.stdout).unwrap()
}

#[test]
fn shards_merge_into_the_whole_evaluation() {
    let tmp = tempfile::tempdir().unwrap();
    let whole = report(&eval(&tmp.path().join("whole"), &[]));
    assert_eq!(whole["agent"], "random");
    let splits = whole["splits"].as_array().unwrap();
    assert_eq!(splits.len(), 2);
    // The small benchmark has two val_seen episodes and more val_unseen ones.
    for (s, n) in splits.iter().zip([2, 3]) {
        assert_eq!(s["episodes"].as_array().unwrap().len(), n, "{s}");
        // What drew the frames, the ray caster or an adapter, is on record.
        let renderers = s["renderers"].as_array().unwrap();
        assert!(
            renderers.len() == 1
                && (renderers[0] == "cpu" || renderers[0].as_str().unwrap().starts_with("wgpu: ")),
            "{s}"
        );
        let sr = s["mean"]["success_paper"].as_f64().unwrap();
        assert!((0.0..=1.0).contains(&sr));
    }
    let header =
        |dir: &str| std::fs::read_to_string(tmp.path().join(dir).join("results.md")).unwrap();
    assert!(
        header("whole").contains("episodes 1–2 of val_seen, episodes 1–3 of val_unseen"),
        "{}",
        header("whole")
    );
    assert!(tmp.path().join("whole/val_unseen/metrics.json").is_file());

    let shard = |i: &str| {
        let dir = tmp.path().join(format!("shard{i}"));
        let r = report(&eval(&dir, &["--shard", &format!("{i}/2")]));
        (dir, r)
    };
    let (d0, s0) = shard("0");
    let (d1, s1) = shard("1");
    // Every other episode from the first, and from the second.
    let ids = |r: &Value| -> Vec<u64> {
        r["splits"][1]["episodes"]
            .as_array()
            .unwrap()
            .iter()
            .map(|e| e["episode_id"].as_u64().unwrap())
            .collect()
    };
    let all = ids(&whole);
    assert_eq!(ids(&s0), [all[0], all[2]]);
    assert_eq!(ids(&s1), [all[1]]);
    // --skip passes over the split's first episodes and takes --episodes from there on.
    let skipped = report(&eval(&tmp.path().join("skip1"), &["--skip", "1"]));
    assert_eq!(skipped["skipped_per_split"], 1);
    assert!(
        header("skip1").contains("episode 2 of val_seen, episodes 2–4 of val_unseen"),
        "{}",
        header("skip1")
    );
    assert_eq!(ids(&skipped)[..2], all[1..]);
    assert_eq!(
        skipped["splits"][1]["episodes"][0], whole["splits"][1]["episodes"][1],
        "an episode's metrics do not depend on where its run began"
    );

    let merged_dir = tmp.path().join("merged");
    let merged = report(&merge(&[&d0, &d1], &merged_dir));
    assert_eq!(
        merged["splits"], whole["splits"],
        "each episode gives the same metrics in a shard as in the whole run"
    );

    let o = robovln(&["eval", "table", merged_dir.to_str().unwrap(), "--markdown"]);
    assert!(o.status.success());
    let table = String::from_utf8_lossy(&o.stdout);
    assert!(table.contains("| random | val_unseen | 3 |"), "{table}");
    // The strict SR's interval, beside it, holds it.
    assert!(table.contains("| SR strict | strict 95% |"), "{table}");
    let row = table
        .lines()
        .find(|l| l.starts_with("| random | val_unseen |"))
        .unwrap();
    let cells: Vec<&str> = row.split('|').map(str::trim).collect();
    let strict: f64 = cells[5].parse().unwrap();
    let (lo, hi) = cells[6].split_once('–').unwrap();
    let (lo, hi): (f64, f64) = (lo.parse().unwrap(), hi.parse().unwrap());
    assert!(lo <= strict && strict <= hi && hi > lo, "{row}");

    // The merged shards and the whole run, compared, are the same episode for episode; the
    // run that skipped one shares all but that one with the whole run.
    let compare = |a: &str, b: &str| {
        let (a, b) = (tmp.path().join(a), tmp.path().join(b));
        robovln(&[
            "eval",
            "compare",
            a.to_str().unwrap(),
            b.to_str().unwrap(),
            "--markdown",
        ])
    };
    let o = compare("whole", "merged");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let same = String::from_utf8_lossy(&o.stdout);
    let rows: Vec<Vec<&str>> = same
        .lines()
        .filter(|l| l.starts_with("| val_"))
        .map(|l| l.split('|').map(str::trim).collect())
        .collect();
    assert_eq!(rows.len(), 6, "three metrics on two splits: {same}");
    for cells in &rows {
        assert_eq!(cells[7], "+0.000", "no difference: {same}");
        assert_eq!(cells[5], cells[6], "{same}");
    }
    assert!(!same.contains("Warning"), "one renderer drew both: {same}");
    // The same episodes drawn by another renderer are compared, with a warning on each split.
    let mut redrawn = whole.clone();
    for s in redrawn["splits"].as_array_mut().unwrap() {
        s["renderers"] = serde_json::json!(["wgpu: another adapter"]);
    }
    std::fs::create_dir_all(tmp.path().join("redrawn")).unwrap();
    std::fs::write(
        tmp.path().join("redrawn/eval.json"),
        serde_json::to_string(&redrawn).unwrap(),
    )
    .unwrap();
    let o = compare("whole", "redrawn");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let warned = String::from_utf8_lossy(&o.stdout);
    for split in ["val_seen", "val_unseen"] {
        assert!(
            warned.contains(&format!("Warning: {split}: "))
                && warned.contains("with wgpu: another adapter; the renderers differ"),
            "{warned}"
        );
    }
    let o = compare("whole", "skip1");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let overlap = String::from_utf8_lossy(&o.stdout);
    assert!(
        overlap.contains("| val_seen | 1 |") && overlap.contains("| val_unseen | 2 |"),
        "{overlap}"
    );
    let o = compare("whole", "nowhere");
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("nowhere"));

    // A shard missing, or one given twice, is refused.
    let bad = tmp.path().join("bad");
    for shards in [vec![d0.as_path()], vec![&d0, &d0]] {
        let o = merge(&shards, &bad);
        assert_eq!(o.status.code(), Some(2));
        assert!(String::from_utf8_lossy(&o.stderr).contains("shard"));
    }
    // The other shard of a run that skipped episodes belongs to another evaluation.
    let skipped_shard = tmp.path().join("skipped_shard0");
    report(&eval(&skipped_shard, &["--skip", "1", "--shard", "0/2"]));
    let o = merge(&[&skipped_shard, &d1], &bad);
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("another evaluation") && err.contains("skipped"),
        "{err}"
    );
}

#[test]
fn bad_shards_missing_weights_and_a_stop_rule_the_weights_cannot_follow_exit_2() {
    let tmp = tempfile::tempdir().unwrap();
    for bad in ["2/2", "1", "a/b", "0/0"] {
        let o = eval(&tmp.path().join("x"), &["--shard", bad]);
        assert_eq!(o.status.code(), Some(2), "{bad}");
        assert!(
            String::from_utf8_lossy(&o.stderr).contains("--shard"),
            "{bad}"
        );
    }
    let o = eval(&tmp.path().join("x"), &["--skip", "1000"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(
        String::from_utf8_lossy(&o.stderr).contains("run.skip_episodes = 1000"),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let none = tmp.path().join("none");
    let o = eval_agent(
        "hcm",
        &tmp.path().join("y"),
        &["--weights", none.to_str().unwrap()],
    );
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("high_level.safetensors"));
    // The shipped high level has no progress head to stop by.
    let shipped = Path::new(env!("CARGO_MANIFEST_DIR")).join("../assets/small");
    let o = eval_agent(
        "hcm",
        &tmp.path().join("z"),
        &[
            "--weights",
            shipped.to_str().unwrap(),
            "--set",
            "agent.stop_phase_progress=0.9",
        ],
    );
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("agent.stop_phase_progress") && err.contains("high_level.safetensors"),
        "{err}"
    );
}

#[test]
fn a_split_the_benchmark_was_built_without_is_refused_and_the_benchmark_left_as_it_was() {
    let tmp = tempfile::tempdir().unwrap();
    let data = small_benchmark();
    let train = data.join("train/train.json.gz");
    let before = std::fs::read(&train).unwrap();
    let o = robovln(&[
        "eval",
        "--agent",
        "random",
        "--data",
        data.to_str().unwrap(),
        "--split",
        "test_homes",
        "--episodes",
        "1",
        "--in-process",
        "--out",
        tmp.path().join("e").to_str().unwrap(),
    ]);
    assert_refused(
        &o,
        &[
            "no test_homes split",
            "robovln assets fetch",
            "robovln dataset build",
            data.to_str().unwrap(),
        ],
    );
    assert!(!data.join("test_homes").exists());
    assert_eq!(std::fs::read(&train).unwrap(), before);
}

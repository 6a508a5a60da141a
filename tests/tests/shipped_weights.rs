//! The HCM weights shipped under `assets/small` are the default agent's: they load under the
//! embedded default config, stay under the 10 MB the issue allows, and drive an episode
//! through the three-process runtime without allocating in the control loop; the record of
//! that run replays bit for bit.

#![allow(clippy::unwrap_used)] // a test that cannot unwrap has failed

use std::path::PathBuf;

use robovln_tests::{assert_replays_bit_for_bit, copy_files, robovln, small_benchmark};
use serde_json::Value;

fn shipped() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../assets/small")
}

#[test]
fn the_shipped_weights_are_small_and_record_the_default_agent() {
    let dir = shipped();
    let mut total = 0;
    for f in ["high_level.safetensors", "low_level.safetensors"] {
        let file = dir.join(f);
        total += std::fs::metadata(&file)
            .unwrap_or_else(|e| panic!("{}: {e}", file.display()))
            .len();
    }
    assert!(total < 10_000_000, "{total} bytes");
    let high =
        robovln_policy::rt::weights::TensorFile::read(&dir.join("high_level.safetensors")).unwrap();
    assert_eq!(high.metadata["agent"], "hcm");
    assert_eq!(high.metadata["profile"], "small");
    // The training log ships beside them, so a run reports how they were trained.
    let log: Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("train.json")).unwrap()).unwrap();
    assert_eq!(log["agent"], "hcm");
}

#[test]
fn the_default_agent_drives_with_the_shipped_weights() {
    let tmp = tempfile::tempdir().unwrap();
    // A copy, so that the replay below can be given another low level.
    let copy = copy_of_shipped(tmp.path());
    let o = run_one_episode(&copy, 60, &tmp.path().join("run"));
    let m: Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(m["agent"], "hcm", "hcm is the default agent");
    assert_eq!(m["processes"], "three processes");
    assert_eq!(m["allocations_after_warmup"], 0);
    assert!(m["ticks"].as_u64().unwrap() > 0, "{m}");
    assert!(m["training"]["steps_per_second"].as_f64().unwrap() > 0.0);

    // The high level's agreement with the oracle is what the record shows: its sub-goal
    // against the oracle's label of the observation it answered.
    let record = tmp.path().join("run/run.mcap");
    let channels = robovln_runtime::replay::read_channels(&record).unwrap();
    let oracle: std::collections::BTreeMap<u64, u64> = channels["/observation"]
        .iter()
        .map(|o| (o["tick"].as_u64().unwrap(), o["oracle"].as_u64().unwrap()))
        .collect();
    let sent = &channels["/subgoal"];
    let agreed = sent
        .iter()
        .filter(|g| oracle[&g["tick"].as_u64().unwrap()] == g["subgoal"].as_u64().unwrap())
        .count();
    let confusion: u64 = m["subgoals"]["confusion"]
        .as_array()
        .unwrap()
        .iter()
        .flat_map(|r| r.as_array().unwrap())
        .map(|n| n.as_u64().unwrap())
        .sum();
    assert_eq!(confusion, sent.len() as u64, "every decision counted once");
    let share = agreed as f64 / sent.len() as f64;
    assert!((m["subgoals"]["agreement"].as_f64().unwrap() - share).abs() < 1e-12);
    assert_eq!(
        m["task"]["episodes"][0]["subgoal_agreement"].as_f64(),
        Some(share)
    );
    assert_eq!(m["task"]["mean"]["subgoal_agreement"].as_f64(), Some(share));
    let report = std::fs::read_to_string(tmp.path().join("run/report.md")).unwrap();
    assert!(
        report.contains(&format!(
            "sub-goals: {:.1}% of {} matched the oracle's label",
            100.0 * share,
            sent.len()
        )),
        "{report}"
    );

    // The controller, fed the recorded observations and sub-goals (with their visual
    // features), gives the recorded commands again ...
    assert_replays_bit_for_bit(&record, m["ticks"].as_u64().unwrap());

    // ... and tells when its low level is not the one recorded.
    let low = copy.join("low_level.safetensors");
    let mut file = robovln_policy::rt::weights::TensorFile::read(&low).unwrap();
    for t in file.tensors.values_mut() {
        t.values.iter_mut().for_each(|v| *v *= 0.5);
    }
    file.write(&low).unwrap();
    let r = robovln(&["replay", record.to_str().unwrap()]);
    assert_eq!(
        r.status.code(),
        Some(1),
        "{}",
        String::from_utf8_lossy(&r.stderr)
    );
    assert!(String::from_utf8_lossy(&r.stderr).contains("replayed"));
}

/// A copy of the shipped weights directory, as `DIR/weights`.
fn copy_of_shipped(dir: &std::path::Path) -> PathBuf {
    let copy = dir.join("weights");
    copy_files(&shipped(), &copy);
    copy
}

/// The default agent with the weights in `weights`, over the first val_seen episode cut at
/// `max_steps`, with `timing.strict_alloc` on, recorded under `out`: the run's output, which
/// must succeed.
fn run_one_episode(
    weights: &std::path::Path,
    max_steps: u32,
    out: &std::path::Path,
) -> std::process::Output {
    let o = robovln(&[
        "run",
        "--split",
        "val_seen",
        "--episodes",
        "1",
        "--out",
        out.to_str().unwrap(),
        "--set",
        &format!("dataset.dir={}", small_benchmark().display()),
        "--set",
        &format!("agent.weights_dir={}", weights.display()),
        "--set",
        &format!("eval.max_steps={max_steps}"),
        "--set",
        "timing.strict_alloc=true",
        "--json",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    o
}

/// The sub-goals the shipped agent sent over one short episode, with `high_level` as its high
/// level, by tick.
fn subgoals_with(high_level: &std::path::Path, out: &std::path::Path) -> Vec<(u64, u64)> {
    let weights = copy_of_shipped(out);
    std::fs::copy(high_level, weights.join("high_level.safetensors")).unwrap();
    let o = run_one_episode(&weights, 90, &out.join("run"));
    let m: Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(m["allocations_after_warmup"], 0);
    let channels = robovln_runtime::replay::read_channels(&out.join("run/run.mcap")).unwrap();
    channels["/subgoal"]
        .iter()
        .map(|g| (g["tick"].as_u64().unwrap(), g["subgoal"].as_u64().unwrap()))
        .collect()
}

/// `robovln policy store FROM --dtype DTYPE --out TO`.
fn policy_store(from: &std::path::Path, dtype: &str, to: &std::path::Path) -> std::process::Output {
    robovln(&[
        "policy",
        "store",
        from.to_str().unwrap(),
        "--dtype",
        dtype,
        "--out",
        to.to_str().unwrap(),
    ])
}

/// `policy store`, which must succeed: the largest rounding error it reports.
fn store(from: &std::path::Path, dtype: &str, to: &std::path::Path) -> f32 {
    let o = policy_store(from, dtype, to);
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    out.split("largest rounding error ")
        .nth(1)
        .and_then(|r| r.split([',', '\n']).next())
        .unwrap_or_else(|| panic!("{out}"))
        .parse()
        .unwrap()
}

#[test]
fn the_shipped_high_level_stored_in_f16_is_half_the_size_and_drives_as_in_f32() {
    let tmp = tempfile::tempdir().unwrap();
    // From the shipped file in whatever precision it is stored, f32 widens exactly.
    let f32_file = tmp.path().join("high_level_f32.safetensors");
    assert_eq!(
        store(&shipped().join("high_level.safetensors"), "f32", &f32_file),
        0.0
    );
    let f16_file = tmp.path().join("high_level_f16.safetensors");
    let error = store(&f32_file, "f16", &f16_file);
    // Rounding to the nearest f16 moves a value by at most half a step, 2^-11 of its size.
    let read = |p: &std::path::Path| robovln_policy::rt::weights::TensorFile::read(p).unwrap();
    let largest = read(&f32_file)
        .tensors
        .values()
        .flat_map(|t| t.values.iter().map(|v| v.abs()))
        .fold(0.0_f32, f32::max);
    assert!(
        error <= largest / 2048.0 * 1.001,
        "{error} (largest weight {largest})"
    );
    let size = |p: &std::path::Path| std::fs::metadata(p).unwrap().len() as f64;
    let ratio = size(&f16_file) / size(&f32_file);
    assert!((0.49..0.51).contains(&ratio), "{ratio}");
    // ... and back to f32 with nothing lost.
    let back = tmp.path().join("back.safetensors");
    assert_eq!(store(&f16_file, "f32", &back), 0.0);
    assert_eq!(read(&back).tensors, read(&f16_file).tensors);

    // Rounded, the high level decides as it did on (nearly) every tick of an episode.
    let exact = subgoals_with(&f32_file, &tmp.path().join("f32"));
    let rounded = subgoals_with(&f16_file, &tmp.path().join("f16"));
    assert_eq!(exact.len(), rounded.len());
    assert!(exact.len() >= 10, "{exact:?}");
    let differ = exact.iter().zip(&rounded).filter(|(a, b)| a != b).count();
    assert!(
        differ * 10 <= exact.len(),
        "{differ} of {} differ",
        exact.len()
    );
}

#[test]
fn policy_store_names_a_missing_file_and_a_value_past_f16() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("out.safetensors");
    let missing = tmp.path().join("nothing.safetensors");
    let o = policy_store(&missing, "f16", &out);
    robovln_tests::assert_refused(&o, &["nothing.safetensors", "cannot read"]);

    let big = tmp.path().join("big.safetensors");
    let mut file = robovln_policy::rt::weights::TensorFile::default();
    file.insert("head.weight", &[2], vec![0.5, 7.0e4]);
    file.write(&big).unwrap();
    let o = policy_store(&big, "f16", &out);
    robovln_tests::assert_refused(&o, &["tensor head.weight", "70000 at flat index 1"]);
    assert!(!out.exists(), "nothing is left where the copy would go");
    assert_eq!(
        std::fs::read_dir(tmp.path()).unwrap().count(),
        1,
        "no partial file"
    );
}

//! `robovln train`: a few steps on collected demonstrations make the loss fall, export weights
//! the runtime's `rt` low level loads, and a run cut short resumes; bad input exits 2.

#![allow(clippy::unwrap_used)] // a test that cannot unwrap has failed

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use robovln_policy::rt::low_level::LowLevelPolicy;
use robovln_tests::{robovln, small_benchmark};
use serde_json::Value;

/// One train and one val_seen episode, collected once per test binary.
fn demos() -> &'static Path {
    static DIR: OnceLock<(tempfile::TempDir, PathBuf)> = OnceLock::new();
    &DIR.get_or_init(|| {
        let tmp = tempfile::tempdir().unwrap();
        let out = tmp.path().join("demos");
        let data = small_benchmark().display().to_string();
        let o = robovln(&[
            "collect",
            "--data",
            &data,
            "--out",
            out.to_str().unwrap(),
            "--episodes",
            "1",
        ]);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        (tmp, out)
    })
    .1
}

fn train(out: &Path, extra: &[&str]) -> std::process::Output {
    let data = small_benchmark().display().to_string();
    let demos = demos().display().to_string();
    let mut args = vec![
        "train",
        "--data",
        &data,
        "--demos",
        &demos,
        "--out",
        out.to_str().unwrap(),
        "--set",
        "train.tbptt_steps=25",
        "--set",
        "train.learning_rate=0.003",
        "--json",
    ];
    args.extend_from_slice(extra);
    robovln(&args)
}

fn log_of(o: &std::process::Output) -> Value {
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    serde_json::from_slice(&o.stdout).unwrap()
}

#[test]
fn an_epoch_lowers_the_loss_exports_rt_weights_and_a_second_resumes() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("w");
    let first = log_of(&train(
        &out,
        &["--agent", "hcm", "--set", "train.max_epochs=1"],
    ));
    assert_eq!(first["stopped"], "max_epochs");
    assert_eq!(first["epochs"].as_array().unwrap().len(), 1);
    for f in [
        "checkpoint.safetensors",
        "low_level.safetensors",
        "encoders.safetensors",
        "loss.png",
    ] {
        assert!(out.join(f).is_file(), "{f}");
    }
    let rt = LowLevelPolicy::load(&out.join("low_level.safetensors")).unwrap();
    assert_eq!(rt.spec().hidden, 256, "the small profile's LSTM");

    let o = train(&out, &["--agent", "hcm", "--set", "train.max_epochs=2"]);
    assert!(String::from_utf8_lossy(&o.stderr).contains("resuming after epoch 1"));
    let second = log_of(&o);
    let epochs = second["epochs"].as_array().unwrap();
    assert_eq!(epochs.len(), 2);
    assert_eq!(
        epochs[0], first["epochs"][0],
        "the first epoch is kept as it was"
    );
    // Trained on the same episode again, the model fits it better.
    let loss = |e: &Value| e["train_loss"].as_f64().unwrap();
    assert!(loss(&epochs[1]) < loss(&epochs[0]), "{epochs:?}");
}

#[test]
fn agents_not_built_and_demos_of_another_dataset_exit_2() {
    let tmp = tempfile::tempdir().unwrap();
    let o = train(&tmp.path().join("a"), &["--agent", "seq2seq"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("agent.kind"));

    // The same episodes under another dataset directory, one of its files changed.
    let other = tmp.path().join("other");
    for split in ["train", "val_seen"] {
        std::fs::create_dir_all(other.join(split)).unwrap();
        for f in [format!("{split}.json.gz"), format!("{split}_gt.json.gz")] {
            std::fs::copy(
                small_benchmark().join(split).join(&f),
                other.join(split).join(&f),
            )
            .unwrap();
        }
    }
    std::fs::write(other.join("val_seen/val_seen_gt.json.gz"), b"changed").unwrap();
    let demos = demos().display().to_string();
    let o = robovln(&[
        "train",
        "--agent",
        "hcm",
        "--data",
        other.to_str().unwrap(),
        "--demos",
        &demos,
        "--out",
        tmp.path().join("b").to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("another dataset") && err.contains("manifest.json"),
        "{err}"
    );
}

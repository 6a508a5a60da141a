//! `robovln collect`: expert demonstrations, the same bytes on any number of threads, that
//! re-drive the dataset's ground truth exactly and refuse to pair with another dataset.

#![allow(clippy::unwrap_used)] // a test that cannot unwrap has failed

use std::path::Path;

use robovln_runtime::dataset::{Split, split_gt_file};
use robovln_runtime::demos;
use robovln_sim::episode::GroundTruthActions;
use robovln_sim::episode::vlnce::read_ground_truth;
use robovln_sim::oracle::HighLevelAction;
use robovln_tests::{robovln, small_benchmark};

fn collect(out: &Path, extra: &[&str]) -> std::process::Output {
    let data = small_benchmark().display().to_string();
    let mut args = vec![
        "collect",
        "--data",
        &data,
        "--out",
        out.to_str().unwrap(),
        "--episodes",
        "2",
        "--set",
        "run.assets_dir=/nonexistent",
    ];
    args.extend_from_slice(extra);
    robovln(&args)
}

#[test]
fn demos_repeat_byte_for_byte_and_re_drive_the_ground_truth() {
    let tmp = tempfile::tempdir().unwrap();
    let (a, b) = (tmp.path().join("a"), tmp.path().join("b"));
    // On two threads and on one.
    for (dir, threads) in [(&a, "run.threads=2"), (&b, "run.threads=1")] {
        let o = collect(dir, &["--set", threads]);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    }
    let manifest = demos::open(&a, small_benchmark()).unwrap();
    let names: Vec<&str> = manifest.splits.iter().map(|s| s.split.as_str()).collect();
    assert_eq!(names, ["train", "val_seen"]);
    for s in &manifest.splits {
        assert_eq!(s.episodes, 2);
        for chunk in &s.chunks {
            assert_eq!(
                std::fs::read(a.join(chunk)).unwrap(),
                std::fs::read(b.join(chunk)).unwrap(),
                "{chunk} differs between one thread and two"
            );
        }
    }

    let train = &manifest.splits[0];
    let chunk = demos::read_chunk(&a, &train.chunks[0]).unwrap();
    assert_eq!(chunk.steps() as u64, train.steps);
    let truth: std::collections::BTreeMap<_, _> =
        read_ground_truth(&split_gt_file(small_benchmark(), Split::Train))
            .unwrap()
            .into_iter()
            .collect();
    for (i, id) in chunk.episode_id.iter().enumerate() {
        let (from, to) = (chunk.offset[i] as usize, chunk.offset[i + 1] as usize);
        let GroundTruthActions::Velocity(actions) = &truth[id].actions else {
            panic!("the benchmark's ground truth is continuous");
        };
        assert_eq!(
            to - from,
            actions.len(),
            "episode {id}: one step per expert action"
        );
        for (t, act) in actions.iter().enumerate() {
            assert_eq!(
                chunk.action[from + t],
                [act[0] as f32, act[1] as f32],
                "episode {id} step {t}"
            );
        }
        // The episode ends in the stop phase, and the last step is the declared stop.
        assert_eq!(chunk.subgoal[to - 1], HighLevelAction::Stop as u8);
        assert_eq!(&chunk.stop[from..to - 1], vec![0; to - from - 1].as_slice());
        assert_eq!(chunk.stop[to - 1], 1);
        // Frames are rendered: not all black, and depth inside the camera's range.
        let frame = &chunk.rgb[from * 64 * 64 * 3..(from + 1) * 64 * 64 * 3];
        assert!(frame.iter().any(|&p| p > 0));
        assert!(
            chunk.depth_mm[from * 64 * 64..(from + 1) * 64 * 64]
                .iter()
                .any(|&d| d > 0)
        );
    }
}

#[test]
fn demos_from_another_dataset_and_bad_splits_are_refused() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("d");
    assert!(collect(&out, &["--split", "train"]).status.success());
    // The same files under another directory are the same dataset.
    let copy = tmp.path().join("copy");
    std::fs::create_dir_all(&copy).unwrap();
    let from = small_benchmark().join("train");
    std::fs::create_dir_all(copy.join("train")).unwrap();
    for f in ["train.json.gz", "train_gt.json.gz"] {
        std::fs::copy(from.join(f), copy.join("train").join(f)).unwrap();
    }
    assert!(demos::open(&out, &copy).is_ok());
    // A changed ground truth is another dataset.
    let gt = split_gt_file(&copy, Split::Train);
    let mut bytes = std::fs::read(&gt).unwrap();
    bytes.push(0);
    std::fs::write(&gt, bytes).unwrap();
    let err = demos::open(&out, &copy).unwrap_err().to_string();
    assert!(
        err.contains("another dataset") && err.contains("manifest.json"),
        "{err}"
    );

    let o = collect(&tmp.path().join("x"), &["--split", "nowhere"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("--split nowhere"));
    let o = robovln(&["collect", "--data", "/nonexistent", "--out", "/tmp/never"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("/nonexistent"));
}

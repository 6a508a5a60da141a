//! `robovln collect`: expert demonstrations, the same bytes on any number of threads, that
//! re-drive the dataset's ground truth exactly and refuse to pair with another dataset; and
//! `collect --along`, which adds an agent's recorded train episodes with the oracle's labels.

#![allow(clippy::unwrap_used)] // a test that cannot unwrap has failed

use std::path::Path;

use robovln_runtime::dataset::{Split, split_gt_file};
use robovln_runtime::demos;
use robovln_sim::episode::GroundTruthActions;
use robovln_sim::episode::vlnce::read_ground_truth;
use robovln_sim::oracle::HighLevelAction;
use robovln_tests::{assert_refused, assets_dir, collect_demos, robovln, small_benchmark};

fn collect(out: &Path, extra: &[&str]) -> std::process::Output {
    // Collection needs no optional asset unless a frozen encoder's maps are cached.
    let args = [&["--set", "run.assets_dir=/nonexistent"][..], extra].concat();
    collect_demos(out, 2, &args)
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
    // What drew the frames is on record, as an evaluation records it.
    let drawn = &manifest.renderers;
    assert!(
        drawn.len() == 1 && (drawn[0] == "cpu" || drawn[0].starts_with("wgpu: ")),
        "{drawn:?}"
    );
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
    assert_eq!(
        train.chunk_steps,
        [train.steps],
        "each chunk's steps counted"
    );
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
    assert_refused(&o, &["--split nowhere"]);
    let o = robovln(&["collect", "--data", "/nonexistent", "--out", "/tmp/never"]);
    assert_refused(&o, &["/nonexistent"]);
}

/// Runs the expert over the first episode of `split` in process, recording, and returns the
/// record.
fn record_run(dir: &Path, split: &str) -> std::path::PathBuf {
    record_run_with(dir, split, &[])
}

fn record_run_with(dir: &Path, split: &str, extra: &[&str]) -> std::path::PathBuf {
    let data = format!("dataset.dir={}", small_benchmark().display());
    let mut args = vec![
        "run",
        "--agent",
        "expert",
        "--split",
        split,
        "--episodes",
        "1",
        "--in-process",
        "--out",
        dir.to_str().unwrap(),
        "--set",
        &data,
        "--set",
        "record.image_every=0",
        "--set",
        "record.maps=false",
        "--set",
        "run.assets_dir=/nonexistent",
    ];
    args.extend_from_slice(extra);
    let o = robovln(&args);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    dir.join("run.mcap")
}

fn along(demos: &Path, record: &Path) -> std::process::Output {
    along_with(demos, record, &[])
}

fn along_with(demos: &Path, record: &Path, extra: &[&str]) -> std::process::Output {
    let data = small_benchmark().display().to_string();
    let mut args = vec![
        "collect",
        "--data",
        &data,
        "--out",
        demos.to_str().unwrap(),
        "--along",
        record.to_str().unwrap(),
        "--set",
        "run.assets_dir=/nonexistent",
    ];
    args.extend_from_slice(extra);
    robovln(&args)
}

#[test]
fn a_recorded_run_adds_its_episodes_with_the_oracles_labels_and_no_low_level_targets() {
    let tmp = tempfile::tempdir().unwrap();
    let demos_dir = tmp.path().join("demos");
    assert!(collect(&demos_dir, &["--split", "train"]).status.success());
    let record = record_run(&tmp.path().join("run"), "train");
    let o = along(&demos_dir, &record);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(String::from_utf8_lossy(&o.stdout).contains("driven by expert"));

    let m = demos::open(&demos_dir, small_benchmark()).unwrap();
    let train = &m.splits[0];
    assert_eq!(train.episodes, 3, "two collected, one added");
    assert_eq!(m.aggregated.len(), 1);
    // Drawn on this machine alike, the collection's renderer and the added episodes' are one.
    assert_eq!(m.renderers.len(), 1, "{:?}", m.renderers);
    let added = &m.aggregated[0];
    assert_eq!(added.chunks, ["train-learner-0000.safetensors.zst"]);
    assert_eq!(train.chunks.last(), added.chunks.last());
    let chunk = demos::read_chunk(&demos_dir, &added.chunks[0]).unwrap();
    assert_eq!(chunk.steps() as u64, added.steps);
    assert_eq!(
        chunk.steps() as u64,
        train.steps - {
            let first = demos::read_chunk(&demos_dir, &train.chunks[0]).unwrap();
            first.steps() as u64
        }
    );
    assert!(chunk.expert.iter().all(|&e| e == 0), "the agent drove");
    assert_eq!(
        train.chunk_steps,
        [train.steps - added.steps, added.steps],
        "the added chunk's steps counted after the collection's"
    );

    // One step per recorded command, labelled as the recorded observation was.
    let channels = robovln_runtime::replay::read_channels(&record).unwrap();
    let oracle: Vec<u8> = channels["/observation"]
        .iter()
        .map(|m| m["oracle"].as_u64().unwrap() as u8)
        .collect();
    assert_eq!(channels["/cmd"].len(), chunk.steps());
    assert_eq!(chunk.subgoal, oracle);
    let v: Vec<f32> = channels["/cmd"]
        .iter()
        .map(|m| m["v"].as_f64().unwrap() as f32)
        .collect();
    assert_eq!(chunk.action.iter().map(|a| a[0]).collect::<Vec<_>>(), v);

    // Rendered from the same start as the expert's demonstration of the episode: the first
    // frames agree, so poses and yaw mean the same in the record and in `collect`.
    let expert = demos::read_chunk(&demos_dir, &train.chunks[0]).unwrap();
    let id = chunk.episode_id[0];
    let e = expert.episode_id.iter().position(|&x| x == id).unwrap();
    let at = expert.offset[e] as usize;
    let px = 64 * 64;
    assert_eq!(
        chunk.rgb[..px * 3],
        expert.rgb[at * px * 3..(at + 1) * px * 3]
    );
    assert_eq!(
        chunk.depth_mm[..px],
        expert.depth_mm[at * px..(at + 1) * px]
    );

    // A second record goes into the next chunk and leaves the first alone.
    let o = along(&demos_dir, &record);
    assert!(o.status.success());
    let m = demos::open(&demos_dir, small_benchmark()).unwrap();
    assert_eq!(
        m.aggregated[1].chunks,
        ["train-learner-0001.safetensors.zst"]
    );
    assert_eq!(m.splits[0].episodes, 4);
}

#[test]
fn with_expert_commands_the_agents_poses_teach_the_low_level_the_experts_commands_from_there() {
    let tmp = tempfile::tempdir().unwrap();
    let demos_dir = tmp.path().join("demos");
    assert!(collect(&demos_dir, &["--split", "train"]).status.success());
    // The expert drove: taught from its own poses, the labels must be near its own commands.
    let record = record_run(&tmp.path().join("run"), "train");
    let o = along_with(&demos_dir, &record, &["--expert-commands"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let m = demos::open(&demos_dir, small_benchmark()).unwrap();
    assert!(m.aggregated[0].expert_commands, "the manifest says so");
    let chunk = demos::read_chunk(&demos_dir, &m.aggregated[0].chunks[0]).unwrap();
    let stop = HighLevelAction::Stop as u8;
    for (k, (&g, &e)) in chunk.subgoal.iter().zip(&chunk.expert).enumerate() {
        assert_eq!(
            e,
            u8::from(g != stop),
            "step {k}: taught outside the stop phase"
        );
    }
    let channels = robovln_runtime::replay::read_channels(&record).unwrap();
    let driven: Vec<[f32; 2]> = channels["/cmd"]
        .iter()
        .map(|m| {
            [
                m["v"].as_f64().unwrap() as f32,
                m["omega"].as_f64().unwrap() as f32,
            ]
        })
        .collect();
    let taught: Vec<_> = (0..chunk.steps())
        .filter(|&k| chunk.expert[k] == 1)
        .collect();
    assert!(taught.len() > 100, "{} steps taught", taught.len());
    let turning: Vec<_> = taught
        .iter()
        .filter(|&&k| driven[k][1].abs() > 0.2)
        .collect();
    let agree = turning
        .iter()
        .filter(|&&&k| chunk.action[k][1].signum() == driven[k][1].signum())
        .count();
    assert!(
        agree * 10 >= turning.len() * 8,
        "{agree} of {} turns to the same side",
        turning.len()
    );
    let speed_gap: f32 = taught
        .iter()
        .map(|&k| (chunk.action[k][0] - driven[k][0]).abs())
        .sum::<f32>()
        / taught.len() as f32;
    assert!(speed_gap < 0.15, "mean speed gap {speed_gap} m/s");
    // Not the recorded commands copied: the labels are the controller's own.
    assert_ne!(
        taught.iter().map(|&k| chunk.action[k]).collect::<Vec<_>>(),
        taught.iter().map(|&k| driven[k]).collect::<Vec<_>>()
    );
    // Without the flag nothing is taught, and the manifest says that too.
    assert!(along(&demos_dir, &record).status.success());
    let m = demos::open(&demos_dir, small_benchmark()).unwrap();
    assert!(!m.aggregated[1].expert_commands);
}

#[test]
fn the_oracles_stop_radius_widens_the_stop_phase_and_a_record_must_share_it() {
    let tmp = tempfile::tempdir().unwrap();
    let (near, wide) = (tmp.path().join("near"), tmp.path().join("wide"));
    assert!(collect(&near, &["--split", "train"]).status.success());
    let o = collect(
        &wide,
        &[
            "--split",
            "train",
            "--set",
            "dataset.oracle_stop_radius_m=2",
        ],
    );
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let (mn, mw) = (
        demos::open(&near, small_benchmark()).unwrap(),
        demos::open(&wide, small_benchmark()).unwrap(),
    );
    assert_eq!(
        (mn.oracle_stop_radius_m, mw.oracle_stop_radius_m),
        (0.5, 2.0)
    );
    let a = demos::read_chunk(&near, &mn.splits[0].chunks[0]).unwrap();
    let b = demos::read_chunk(&wide, &mw.splits[0].chunks[0]).unwrap();
    assert_eq!(
        (a.action.clone(), a.pose.clone()),
        (b.action.clone(), b.pose.clone())
    );
    let stop = HighLevelAction::Stop as u8;
    let count = |c: &demos::Chunk| c.subgoal.iter().filter(|&&g| g == stop).count();
    assert!(count(&b) > count(&a), "{} against {}", count(&b), count(&a));
    for (t, (&x, &y)) in a.subgoal.iter().zip(&b.subgoal).enumerate() {
        assert!(
            x != stop || y == stop,
            "step {t}: a stop within 0.5 m is one within 2 m"
        );
    }
    for i in 0..b.episode_id.len() {
        let (from, to) = (b.offset[i] as usize, b.offset[i + 1] as usize);
        // With a metre or less of the expert's track left, the goal (where the track ends,
        // give or take the expert's last half metre) is within 2 m however the track winds.
        let mut left = 0.0f32;
        for t in (from..to).rev() {
            if t + 1 < to {
                let (p, q) = (b.pose[t], b.pose[t + 1]);
                left += (q[0] - p[0]).hypot(q[1] - p[1]);
            }
            if left <= 1.0 {
                assert_eq!(b.subgoal[t], stop, "episode {}: step {t}", b.episode_id[i]);
            }
        }
        assert_ne!(
            b.subgoal[from], stop,
            "episodes start at least 5 m from the goal"
        );
    }

    // A record labelled at the default radius would mix labels into these demos.
    let record = record_run(&tmp.path().join("run"), "train");
    assert_refused(
        &along(&wide, &record),
        &[
            "run.mcap",
            "dataset.oracle_stop_radius_m = 0.5",
            "within 2 m",
        ],
    );
    // --wider-stop takes only a wider one: a narrower one would unteach these demos' stops.
    let o = along_with(&wide, &record, &["--wider-stop"]);
    assert_refused(&o, &["run.mcap", "within 2 m"]);
    assert!(!String::from_utf8_lossy(&o.stderr).contains("--wider-stop"));
}

#[test]
fn a_record_labelled_at_a_wider_stop_radius_joins_only_with_wider_stop_and_keeps_its_radius() {
    let tmp = tempfile::tempdir().unwrap();
    let demos_dir = tmp.path().join("demos");
    assert!(collect(&demos_dir, &["--split", "train"]).status.success());
    let near = record_run(&tmp.path().join("near"), "train");
    let wide = record_run_with(
        &tmp.path().join("wide"),
        "train",
        &["--set", "dataset.oracle_stop_radius_m=2"],
    );
    assert_refused(
        &along(&demos_dir, &wide),
        &["wide/run.mcap", "= 2 m", "within 0.5 m", "--wider-stop"],
    );
    assert!(along(&demos_dir, &near).status.success());
    let o = along_with(&demos_dir, &wide, &["--wider-stop"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(
        String::from_utf8_lossy(&o.stdout).contains("its stop phase labelled within 2 m"),
        "{}",
        String::from_utf8_lossy(&o.stdout)
    );

    let m = demos::open(&demos_dir, small_benchmark()).unwrap();
    assert_eq!(
        m.oracle_stop_radius_m, 0.5,
        "the expert's labels are as they were"
    );
    let radii: Vec<Option<f64>> = m
        .aggregated
        .iter()
        .map(|a| a.oracle_stop_radius_m)
        .collect();
    assert_eq!(radii, [None, Some(2.0)]);
    let chunk = |k: usize| demos::read_chunk(&demos_dir, &m.aggregated[k].chunks[0]).unwrap();
    let (a, b) = (chunk(0), chunk(1));
    assert_eq!(a.episode_id, b.episode_id);
    let stop = HighLevelAction::Stop as u8;
    let count = |c: &demos::Chunk| c.subgoal.iter().filter(|&&g| g == stop).count();
    assert!(count(&b) > count(&a), "{} against {}", count(&b), count(&a));

    let o = along_with(&demos_dir, &near, &["--wider-stop"]);
    assert!(
        o.status.success(),
        "the same radius joins with the flag as without it"
    );
}

#[test]
fn a_record_of_another_split_or_no_demos_directory_exits_2() {
    let tmp = tempfile::tempdir().unwrap();
    let demos_dir = tmp.path().join("demos");
    assert!(collect(&demos_dir, &["--split", "train"]).status.success());
    let record = record_run(&tmp.path().join("run"), "val_seen");
    assert_refused(&along(&demos_dir, &record), &["run.mcap", "val_seen split"]);
    assert_refused(
        &along(&tmp.path().join("none"), &record),
        &["manifest.json"],
    );
    let o = along(&demos_dir, &tmp.path().join("missing.mcap"));
    assert_refused(&o, &["missing.mcap"]);
}

#[test]
fn demos_that_cache_mobilenet_maps_take_a_record_only_with_the_same_encoder_and_cache_its_maps() {
    let tmp = tempfile::tempdir().unwrap();
    let demos_dir = tmp.path().join("demos");
    let assets = format!("run.assets_dir={}", assets_dir().display());
    let rgb = ["--set", "agent.rgb_encoder=mobilenet_v2", "--set", &assets];
    let o = collect(&demos_dir, &[&["--split", "train"][..], &rgb].concat());
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(String::from_utf8_lossy(&o.stdout).contains("mobilenet_v2 feature map cached"));
    let record = record_run(&tmp.path().join("run"), "train");

    // Frames without their maps would leave the cache with holes: refused, naming the fix.
    for extra in [
        &[][..],
        &[&rgb[..], &["--set", "agent.rgb_input_px=128"]].concat(),
    ] {
        assert_refused(
            &along_with(&demos_dir, &record, extra),
            &[
                "manifest.json",
                "agent.rgb_encoder = mobilenet_v2 and agent.rgb_input_px = 64",
            ],
        );
    }

    let o = along_with(&demos_dir, &record, &rgb);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let m = demos::open(&demos_dir, small_benchmark()).unwrap();
    let chunk = demos::read_chunk(&demos_dir, &m.aggregated[0].chunks[0]).unwrap();
    let maps = chunk.rgb_map.as_ref().unwrap();
    assert_eq!(maps.len(), chunk.steps());
    // Each map is MobileNetV2's on the chunk's own frame, in half precision.
    use robovln_policy::model::pretrained::mobilenet::{DIR, MobileNetV2};
    let net = MobileNetV2::load(&assets_dir().join(DIR)).unwrap();
    let last = chunk.steps() - 1;
    for k in [0, last] {
        let frame = &chunk.rgb[k * 64 * 64 * 3..(k + 1) * 64 * 64 * 3];
        let x = robovln_policy::model::hcm::rgb_tensor(frame, 1, 64, 64, &candle_core::Device::Cpu)
            .unwrap();
        let want: Vec<f32> = net
            .feature_map(&x, 64)
            .unwrap()
            .flatten_all()
            .unwrap()
            .to_vec1()
            .unwrap();
        let got = maps.map(k);
        assert_eq!(got.len(), want.len());
        for (g, w) in got.iter().zip(&want) {
            assert!(
                (g.to_f32() - w).abs() <= 1e-3 * w.abs().max(1.0),
                "step {k}: {g} {w}"
            );
        }
    }
}

//! `robovln dataset build | stats | check` end to end: byte-identical builds, files that load
//! back into equal episodes, the kept share, and exit status 2 naming the episode for a bad
//! dataset file.

#![allow(clippy::unwrap_used)] // a test that cannot unwrap has failed

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use robovln_runtime::dataset::expert::{ExpertSpec, drive};
use robovln_runtime::dataset::{SPLITS, Split, check, scenes_dir, split_file, split_gt_file};
use robovln_sim::episode::GroundTruthActions;
use robovln_sim::episode::generate::EpisodeSpec;
use robovln_sim::episode::vlnce;
use robovln_sim::episode::vocab::Vocabulary;
use robovln_sim::metrics::{self, DrivenTrajectory, MetricSpec};
use robovln_sim::nav::GeodesicField;
use robovln_sim::robot::{Robot, RobotSpec};
use robovln_tests::{assets_dir, robovln};
use serde_json::Value;

fn build(out: &Path, threads: &str) {
    let assets = format!("run.assets_dir={}", assets_dir().display());
    let threads = format!("run.threads={threads}");
    let out_arg = out.to_str().unwrap();
    let run = robovln(&[
        "dataset",
        "build",
        "--out",
        out_arg,
        "--procedural",
        "12",
        "--seed",
        "1",
        "--set",
        &assets,
        "--set",
        &threads,
    ]);
    assert!(
        run.status.success(),
        "build failed: {}",
        String::from_utf8_lossy(&run.stderr)
    );
}

/// The dataset most tests read, built once per test binary.
fn dataset() -> &'static Path {
    static DIR: OnceLock<(tempfile::TempDir, PathBuf)> = OnceLock::new();
    &DIR.get_or_init(|| {
        let tmp = tempfile::tempdir().unwrap();
        let out = tmp.path().join("benchmark");
        build(&out, "2");
        (tmp, out)
    })
    .1
}

fn splits_present(dir: &Path) -> Vec<Split> {
    SPLITS
        .into_iter()
        .filter(|s| split_file(dir, *s).exists())
        .collect()
}

#[test]
fn two_builds_with_one_seed_give_identical_files() {
    let a = dataset();
    let tmp = tempfile::tempdir().unwrap();
    let b = tmp.path().join("again");
    // A different thread count too: the output must not depend on scheduling.
    build(&b, "1");
    let splits = splits_present(a);
    assert!(
        splits.len() >= 3,
        "train, val_seen and val_unseen at least: {splits:?}"
    );
    for s in splits {
        for file in [split_file(a, s), split_gt_file(a, s)] {
            let twin = b.join(file.strip_prefix(a).unwrap());
            assert!(
                std::fs::read(&file).unwrap() == std::fs::read(&twin).unwrap(),
                "{} differs between builds",
                file.display()
            );
        }
    }
}

#[test]
fn files_load_back_into_equal_episodes() {
    let dir = dataset();
    let tmp = tempfile::tempdir().unwrap();
    for s in splits_present(dir) {
        let file = vlnce::read_episodes(&split_file(dir, s)).unwrap();
        assert!(!file.episodes.is_empty(), "{} is empty", s.name());
        let again = tmp.path().join(format!("{}.json.gz", s.name()));
        vlnce::write_episodes(&again, &file).unwrap();
        assert_eq!(vlnce::read_episodes(&again).unwrap(), file);
        assert_eq!(
            std::fs::read(&again).unwrap(),
            std::fs::read(split_file(dir, s)).unwrap(),
            "{}: writing what was read gives the same bytes",
            s.name()
        );
        let gt = vlnce::read_ground_truth(&split_gt_file(dir, s)).unwrap();
        assert_eq!(gt.len(), file.episodes.len());
        for ((id, truth), e) in gt.iter().zip(&file.episodes) {
            assert_eq!(*id, e.episode_id);
            assert_eq!(truth.locations.len(), truth.actions.len());
            assert_eq!(truth.locations[0], e.start_position);
            assert!(matches!(truth.actions, GroundTruthActions::Velocity(_)));
        }
    }
}

#[test]
fn a_given_vocabulary_encodes_every_split_and_a_bad_one_exits_2_naming_the_file() {
    let vocab: Value =
        serde_json::from_slice(&std::fs::read(dataset().join("vocab.json")).unwrap()).unwrap();
    let mut words: Vec<String> = serde_json::from_value(vocab["word_list"].clone()).unwrap();
    // A word no instruction uses, sorted in: every later word's index moves by one.
    let at = 2 + words[2..].partition_point(|w| w.as_str() < "aardvark");
    words.insert(at, "aardvark".into());
    let tmp = tempfile::tempdir().unwrap();
    let given = tmp.path().join("vocab.json");
    std::fs::write(
        &given,
        serde_json::json!({ "word_list": words }).to_string(),
    )
    .unwrap();
    let out = tmp.path().join("benchmark");
    let (out_arg, given_arg) = (out.to_str().unwrap(), given.to_str().unwrap());
    let build = |extra: &[&str]| {
        let mut args = vec!["dataset", "build", "--out", out_arg, "--procedural", "2"];
        args.extend_from_slice(&["--set", "run.assets_dir=/nonexistent"]);
        args.extend_from_slice(extra);
        robovln(&args)
    };
    let o = build(&["--vocab", given_arg]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let written: Value =
        serde_json::from_slice(&std::fs::read(out.join("vocab.json")).unwrap()).unwrap();
    assert_eq!(written["word_list"], serde_json::json!(words));
    let vocabulary = Vocabulary::from_word_list(words).unwrap();
    let mut moved = 0;
    for split in [Split::Train, Split::ValUnseen] {
        for e in vlnce::read_episodes(&split_file(&out, split))
            .unwrap()
            .episodes
        {
            let tokens = &e.instruction_tokens;
            assert_eq!(
                *tokens,
                vocabulary.encode(&e.instruction_text, tokens.len()),
                "{}",
                e.instruction_text
            );
            moved += tokens.iter().filter(|&&t| t as usize > at).count();
        }
    }
    assert!(moved > 0, "some words sort after the one inserted");

    std::fs::write(
        &given,
        r#"{"word_list": ["<PAD>", "<UNK>", "stop", "left"]}"#,
    )
    .unwrap();
    let o = build(&["--vocab", given_arg]);
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("vocab.json") && err.contains("sorted"),
        "{err}"
    );
}

#[test]
fn stats_report_the_kept_share_and_the_counts() {
    let dir = dataset();
    let stats: Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("stats.json")).unwrap()).unwrap();
    let share = stats["kept_share"].as_f64().unwrap();
    assert!(share > 0.5 && share <= 1.0, "kept share {share}");
    let total = &stats["total"];
    assert!(total["expert_steps_mean"].as_f64().unwrap() >= 150.0);
    let shares: f64 = total["oracle_action_shares"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_f64().unwrap())
        .sum();
    assert!((shares - 1.0).abs() < 1e-9);
    for s in splits_present(dir) {
        let file = vlnce::read_episodes(&split_file(dir, s)).unwrap();
        let kept = stats["splits"][s.name()]["kept"].as_u64().unwrap();
        assert_eq!(kept, file.episodes.len() as u64);
    }

    let printed = robovln(&["dataset", "stats", dir.to_str().unwrap()]);
    assert!(printed.status.success());
    let table = String::from_utf8(printed.stdout).unwrap();
    assert!(
        table.contains("val_unseen") && table.contains("kept "),
        "{table}"
    );
    let png = std::fs::read(dir.join("stats.png")).unwrap();
    assert!(png.starts_with(b"\x89PNG"));

    let json = robovln(&["dataset", "stats", dir.to_str().unwrap(), "--json"]);
    let parsed: Value = serde_json::from_slice(&json.stdout).unwrap();
    assert_eq!(parsed["kept_share"], stats["kept_share"]);
}

#[test]
fn the_expert_driven_again_from_the_files_reproduces_its_ground_truth() {
    // From the saved GLB scene and the episode alone, the expert drives the same trajectory
    // as during the build: the files carry everything a replay needs.
    let dir = dataset();
    let cfg = robovln_config::Config::default();
    let file = vlnce::read_episodes(&split_file(dir, Split::ValUnseen)).unwrap();
    let gt = vlnce::read_ground_truth(&split_gt_file(dir, Split::ValUnseen)).unwrap();
    let e = &file.episodes[0];
    let scene = robovln_sim::scene::load(&scenes_dir(dir).join(&e.scene_id)).unwrap();
    let spec = RobotSpec::from_config(&cfg);
    let grid = spec.nav_grid(&scene, cfg.scene.nav_cell_m).unwrap();
    let robot = Robot::new(spec, &scene);
    let field = GeodesicField::toward(&grid, &e.goal_xy()).unwrap();
    let dense = EpisodeSpec::from_config(&cfg)
        .expert_points(&grid, &e.start_xy(), &e.goal_xy())
        .unwrap();
    let reference = robovln_policy::rt::controller::ReferencePath::new(&dense).unwrap();
    let track = drive(
        &robot,
        &grid,
        &field,
        &ExpertSpec::from_config(&cfg),
        &reference,
        e.start_xy(),
        e.start_yaw(),
    );
    let truth: Vec<_> = gt[0].1.locations.iter().map(|p| p.xy()).collect();
    assert_eq!(track.locations, truth, "the replay is bit-identical");
    assert_eq!(
        gt[0].1.actions,
        GroundTruthActions::Velocity(track.actions.clone())
    );

    let m = metrics::evaluate(
        &DrivenTrajectory {
            positions: truth.clone(),
            stopped: true,
        },
        e.geodesic_distance,
        &truth,
        metrics::geodesic(&grid, &field),
        MetricSpec::from_config(&cfg),
    );
    assert_eq!(m.ndtw, 1.0);
    assert_eq!(m.success_strict, 1.0);
    assert!(m.ne < 0.5, "the expert stops at the goal: NE {}", m.ne);
    assert!(
        m.spl > 0.8,
        "the expert's path is near the shortest: SPL {}",
        m.spl
    );
}

/// A copy of the dataset's val_unseen split with its first episode changed by `edit`.
fn with_edited_episode(edit: impl Fn(&mut Value)) -> (tempfile::TempDir, PathBuf) {
    let src = dataset();
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("edited");
    let split = dir.join("val_unseen");
    std::fs::create_dir_all(&split).unwrap();
    // The scenes are shared by a link; only the split file changes.
    std::os::unix::fs::symlink(scenes_dir(src), scenes_dir(&dir)).unwrap();
    let mut root = vlnce::read_json(&split_file(src, Split::ValUnseen)).unwrap();
    edit(&mut root["episodes"][0]);
    vlnce::write_json(&split_file(&dir, Split::ValUnseen), &root).unwrap();
    (tmp, dir)
}

fn check_fails(dir: &Path) -> String {
    let run = robovln(&["dataset", "check", dir.to_str().unwrap()]);
    assert_eq!(run.status.code(), Some(2), "bad input exits 2");
    String::from_utf8(run.stderr).unwrap()
}

#[test]
fn the_built_dataset_checks_clean() {
    let dir = dataset();
    let run = robovln(&["dataset", "check", dir.to_str().unwrap()]);
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
    let out = String::from_utf8(run.stdout).unwrap();
    assert!(out.contains("val_unseen") && out.contains("ok"), "{out}");
    let report = check::check_split(&robovln_config::Config::default(), dir, Split::Train).unwrap();
    assert!(report.episodes > 0 && report.episodes == report.with_ground_truth);
}

#[test]
fn a_missing_key_exits_2_naming_the_episode_and_key() {
    let (_tmp, dir) = with_edited_episode(|e| {
        e.as_object_mut().unwrap().remove("goals");
    });
    let err = check_fails(&dir);
    assert!(
        err.contains("episode 1") && err.contains("missing key `goals`"),
        "{err}"
    );
}

#[test]
fn a_wrong_type_exits_2_naming_the_episode_and_key() {
    let (_tmp, dir) = with_edited_episode(|e| e["info"]["geodesic_distance"] = "far".into());
    let err = check_fails(&dir);
    assert!(
        err.contains("episode 1") && err.contains("`info.geodesic_distance`"),
        "{err}"
    );
}

#[test]
fn an_absent_scene_exits_2_naming_the_episode() {
    let (_tmp, dir) = with_edited_episode(|e| e["scene_id"] = "procedural/nowhere.glb".into());
    let err = check_fails(&dir);
    assert!(
        err.contains("episode 1") && err.contains("nowhere.glb"),
        "{err}"
    );
    assert!(err.contains("absent"), "{err}");
}

#[test]
fn a_start_off_the_navigable_area_exits_2_naming_the_episode() {
    let (_tmp, dir) = with_edited_episode(|e| {
        e["start_position"] = serde_json::json!([500.0, 0.0, -500.0]);
    });
    let err = check_fails(&dir);
    assert!(
        err.contains("episode 1") && err.contains("outside the navigable area"),
        "{err}"
    );
}

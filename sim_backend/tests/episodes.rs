//! Episode files: exact round trips, the published VLN-CE layout, and the errors for bad
//! files; instructions and their variety.

#![allow(clippy::unwrap_used)] // a test that cannot unwrap has failed

use std::collections::BTreeSet;
use std::io::Write;

use nalgebra::Point3;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use robovln_config::Config;
use robovln_sim::episode::generate::{EpisodeSpec, Sampler};
use robovln_sim::episode::vlnce::{self, EpisodeFile};
use robovln_sim::episode::vocab::Vocabulary;
use robovln_sim::episode::{Episode, GroundTruth, GroundTruthActions, instruction};
use robovln_sim::robot::RobotSpec;
use robovln_sim::scene::habitat::yaw_to_quaternion;
use robovln_sim::scene::procedural;

fn episode(id: u64) -> Episode {
    Episode {
        episode_id: id,
        trajectory_id: id + 100,
        scene_id: "procedural/procedural-3.glb".into(),
        start_position: Point3::new(1.0 / 3.0, -2.6251379, 0.0),
        start_rotation: yaw_to_quaternion(0.1 * id as f64 - 1.0),
        goal_position: Point3::new(-4.1, 0.1 + 0.2, 0.0),
        goal_radius: 3.0,
        reference_path: vec![
            Point3::new(1.0 / 3.0, -2.6251379, 0.0),
            Point3::new(-4.1, 0.3, 0.0),
        ],
        instruction_text: "Leave the bedroom and stop by the grey sofa.".into(),
        instruction_tokens: vec![5, 6, 7, 0, 0],
        geodesic_distance: std::f64::consts::PI,
    }
}

#[test]
fn split_files_round_trip_to_equal_episodes_and_equal_bytes() {
    let dir = tempfile::tempdir().unwrap();
    let vocabulary = Vocabulary::from_texts(["leave the bedroom and stop by the grey sofa ."]);
    let file = EpisodeFile {
        episodes: (1..=5).map(episode).collect(),
        vocabulary: Some(vocabulary),
    };
    let a = dir.path().join("a/a.json.gz");
    vlnce::write_episodes(&a, &file).unwrap();
    let back = vlnce::read_episodes(&a).unwrap();
    assert_eq!(back, file);
    let b = dir.path().join("b.json.gz");
    vlnce::write_episodes(&b, &back).unwrap();
    assert_eq!(std::fs::read(&a).unwrap(), std::fs::read(&b).unwrap());
    // Habitat's y-up: world (x, y, z) is [x, z, -y] in the file.
    let raw = vlnce::read_json(&a).unwrap();
    assert_eq!(raw["episodes"][0]["start_position"][2], 2.6251379);
}

#[test]
fn ground_truth_round_trips_and_reads_discrete_actions() {
    let dir = tempfile::tempdir().unwrap();
    let truth = vec![(
        7,
        GroundTruth {
            locations: vec![Point3::new(0.1, 0.2, 0.0), Point3::new(0.13, 0.2, 0.0)],
            actions: GroundTruthActions::Velocity(vec![[0.9, -0.25], [0.0, 0.0]]),
            forward_steps: 1,
        },
    )];
    let path = dir.path().join("gt.json.gz");
    vlnce::write_ground_truth(&path, &truth).unwrap();
    assert_eq!(vlnce::read_ground_truth(&path).unwrap(), truth);

    let vlnce_gt = dir.path().join("vlnce_gt.json");
    std::fs::write(
        &vlnce_gt,
        r#"{"12": {"locations": [[1.0, 0.1, 2.0]], "actions": [1, 1, 2, 0], "forward_steps": 2}}"#,
    )
    .unwrap();
    let read = vlnce::read_ground_truth(&vlnce_gt).unwrap();
    assert_eq!(read[0].0, 12);
    assert_eq!(
        read[0].1.actions,
        GroundTruthActions::Discrete(vec![1, 1, 2, 0])
    );
}

/// One episode as the published R2R VLN-CE files write it, with keys this crate does not use.
const VLNCE_EPISODE: &str = r#"{
  "episode_id": 7, "trajectory_id": 4, "scene_id": "mp3d/zsNo4HB9uLZ/zsNo4HB9uLZ.glb",
  "start_position": [-2.5, 0.17, 4.25], "start_rotation": [0, 0.7071067811865476, 0, 0.7071067811865476],
  "info": {"geodesic_distance": 7.84, "difficulty": "easy"},
  "goals": [{"position": [1.5, 0.17, -2.0], "radius": 3.0}],
  "instruction": {"instruction_text": "Walk past the sofa and stop at the door.",
                  "instruction_tokens": [2304, 1613, 2110, 2024, 103, 2146, 2110, 692, 15, 0, 0]},
  "reference_path": [[-2.5, 0.17, 4.25], [0.0, 0.17, 1.0], [1.5, 0.17, -2.0]],
  "extra_field": {"anything": true}
}"#;

fn vlnce_file(episode: &str) -> String {
    format!(
        r#"{{"episodes": [{episode}], "instruction_vocab": {{"word_list": ["<PAD>", "<UNK>", "a"],
            "num_vocab": 3, "UNK_INDEX": 1, "PAD_INDEX": 0}}}}"#
    )
}

#[test]
fn a_file_in_the_published_vlnce_layout_loads() {
    let dir = tempfile::tempdir().unwrap();
    // Plain and gzip-compressed, as VLN-CE ships both.
    let plain = dir.path().join("val_unseen.json");
    std::fs::write(&plain, vlnce_file(VLNCE_EPISODE)).unwrap();
    let gz = dir.path().join("val_unseen.json.gz");
    let mut enc = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::fast());
    enc.write_all(vlnce_file(VLNCE_EPISODE).as_bytes()).unwrap();
    std::fs::write(&gz, enc.finish().unwrap()).unwrap();
    for path in [plain, gz] {
        let file = vlnce::read_episodes(&path).unwrap();
        let e = &file.episodes[0];
        assert_eq!(e.episode_id, 7);
        assert_eq!(e.scene_id, "mp3d/zsNo4HB9uLZ/zsNo4HB9uLZ.glb");
        // y-up [x, y, z] is world (x, -z, y).
        assert_eq!(e.start_position, Point3::new(-2.5, -4.25, 0.17));
        assert_eq!(e.goal_position, Point3::new(1.5, 2.0, 0.17));
        assert_eq!(e.reference_path.len(), 3);
        assert_eq!(e.goal_radius, 3.0);
        // A quarter turn about +y from Habitat's identity (facing world +y) faces world -x.
        assert!((e.start_yaw().abs() - std::f64::consts::PI).abs() < 1e-9);
        assert_eq!(file.vocabulary.unwrap().words, ["<PAD>", "<UNK>", "a"]);
    }
}

fn read_error(episode: &str) -> String {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("bad.json");
    std::fs::write(&path, vlnce_file(episode)).unwrap();
    let err = vlnce::read_episodes(&path).unwrap_err().to_string();
    assert!(err.contains("bad.json"), "names the file: {err}");
    err
}

#[test]
fn a_missing_key_names_the_episode_and_the_key() {
    let err = read_error(&VLNCE_EPISODE.replace(
        r#""goals": [{"position": [1.5, 0.17, -2.0], "radius": 3.0}],"#,
        "",
    ));
    assert!(
        err.contains("episode 7") && err.contains("missing key `goals`"),
        "{err}"
    );
    let nested = read_error(&VLNCE_EPISODE.replace(r#", "radius": 3.0"#, ""));
    assert!(
        nested.contains("episode 7") && nested.contains("`goals[0]`"),
        "{nested}"
    );
    assert!(nested.contains("radius"), "{nested}");
}

#[test]
fn a_wrong_type_names_the_episode_and_the_key() {
    let err = read_error(&VLNCE_EPISODE.replace(
        r#""start_position": [-2.5, 0.17, 4.25]"#,
        r#""start_position": "here""#,
    ));
    assert!(
        err.contains("episode 7") && err.contains("`start_position`"),
        "{err}"
    );
    assert!(err.contains("invalid type"), "{err}");
}

#[test]
fn instructions_vary_and_name_where_to_stop() {
    assert!(
        instruction::pattern_count() >= 30,
        "{}",
        instruction::pattern_count()
    );
    let cfg = Config::default();
    let mut texts = BTreeSet::new();
    let mut drawn = 0;
    for seed in [3, 11] {
        let scene = procedural::generate(seed, &cfg.scene).unwrap();
        let grid = RobotSpec::from_config(&cfg)
            .nav_grid(&scene, cfg.scene.nav_cell_m)
            .unwrap();
        let sampler = Sampler::new(&scene, &grid, EpisodeSpec::from_config(&cfg));
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        while drawn < 100 * (seed as usize / 3).max(1) {
            let Some(c) = sampler.sample(&mut rng) else {
                continue;
            };
            drawn += 1;
            let text = instruction::write(&scene, &c.route, &mut rng);
            let goal_room = &scene.rooms[c.route.goal_room().unwrap()].category;
            let goal_words = match c.route.goal_object {
                Some(o) => scene.objects[o].category.clone(),
                None => goal_room.clone(),
            };
            assert!(
                text.contains(&goal_words),
                "{text:?} names the goal {goal_words:?}"
            );
            let start_room = &scene.rooms[c.route.legs[0].room].category;
            assert!(
                text.contains(start_room.as_str()),
                "{text:?} names the start room {start_room:?}"
            );
            assert!(
                text.ends_with('.') && text.starts_with(char::is_uppercase),
                "{text:?}"
            );
            // The waypoints run from start to goal about every 2 m along the path; a gap
            // across a bend of it is shorter, never longer.
            assert_eq!(c.waypoints.first(), Some(&c.start));
            assert_eq!(c.waypoints.last(), Some(&c.goal));
            let spacing = c.route.length_m / (c.waypoints.len() - 1) as f64;
            assert!((1.0..=3.0).contains(&spacing), "waypoint spacing {spacing}");
            for w in c.waypoints.windows(2) {
                let gap = (w[1] - w[0]).norm();
                assert!(
                    gap > 0.0 && gap <= 1.05 * spacing + 0.05,
                    "waypoint gap {gap} of {spacing}"
                );
            }
            texts.insert(text);
        }
    }
    assert!(
        texts.len() as f64 >= 0.95 * drawn as f64,
        "{} distinct of {drawn}",
        texts.len()
    );
}

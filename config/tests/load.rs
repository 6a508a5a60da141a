//! Layering, bad input and the rules: every error names the origin, the key path and the line.

#![allow(clippy::unwrap_used)] // a test that cannot unwrap has failed

use std::io::Write;
use std::path::Path;

use robovln_config::{Config, ConfigError, Mode, Override, OverrunPolicy};

fn file(text: &str) -> tempfile::NamedTempFile {
    let mut f = tempfile::Builder::new().suffix(".toml").tempfile().unwrap();
    f.write_all(text.as_bytes()).unwrap();
    f
}

fn load_err(text: &str) -> (ConfigError, String) {
    let f = file(text);
    let err = Config::load(Some(f.path()), &[]).unwrap_err();
    let shown = err.to_string();
    let origin = f.path().display().to_string();
    assert!(
        shown.starts_with(&origin),
        "{shown:?} does not name {origin}"
    );
    assert!(!shown.contains('\n'), "{shown:?} is not one line");
    (err, shown)
}

#[test]
fn a_file_overrides_the_defaults_and_keeps_the_rest() {
    let f = file("[timing]\nrate_hz = 60\n\n[timing.budget]\npolicy_warn_us = 7\n");
    let c = Config::load(Some(f.path()), &[]).unwrap();
    assert_eq!(c.timing.rate_hz, 60.0);
    assert_eq!(c.timing.budget.policy_warn_us, 7);
    let d = Config::default();
    assert_eq!(c.timing.spin_us, d.timing.spin_us);
    assert_eq!(c.timing.budget.wake_warn_us, d.timing.budget.wake_warn_us);
    assert_eq!(c.robot, d.robot);
}

#[test]
fn flags_override_the_file() {
    let f = file("[run]\nmode = \"realtime\"\nepisodes = 3\n[ipc]\ndomain = \"lab\"\n");
    let overrides = [
        Override::new("run.mode", "lockstep", "--mode"),
        Override::parse_assignment("ipc.domain=bench/a").unwrap(),
        Override::parse_assignment("timing.cpu_affinity=[0, 1]").unwrap(),
    ];
    let c = Config::load(Some(f.path()), &overrides).unwrap();
    assert_eq!(c.run.mode, Mode::Lockstep);
    assert_eq!(
        c.run.episodes, 3,
        "a key the flags leave alone keeps the file's value"
    );
    assert_eq!(c.ipc.domain, "bench/a");
    assert_eq!(c.timing.cpu_affinity, vec![0, 1]);
}

#[test]
fn later_flags_win() {
    let overrides = [
        Override::parse_assignment("timing.overrun=skip").unwrap(),
        Override::parse_assignment("timing.overrun=\"stop\"").unwrap(),
    ];
    let c = Config::load(None, &overrides).unwrap();
    assert_eq!(c.timing.overrun, OverrunPolicy::Stop);
}

#[test]
fn unknown_key_names_its_path_and_line() {
    let (err, shown) = load_err("[timing]\nrate_hz = 30\nrate_hzz = 31\n");
    assert_eq!(err.key(), Some("timing.rate_hzz"));
    assert!(
        shown.contains(":3: timing.rate_hzz: unknown key"),
        "{shown}"
    );
}

#[test]
fn unknown_section_is_refused() {
    let (err, shown) = load_err("[timming]\nrate_hz = 30\n");
    assert_eq!(err.key(), Some("timming"));
    assert!(shown.contains(":1: timming: unknown key"), "{shown}");
}

#[test]
fn unknown_nested_key_is_refused() {
    let (err, _) = load_err("[timing.budget]\npolicy_warn = 5\n");
    assert_eq!(err.key(), Some("timing.budget.policy_warn"));
}

#[test]
fn wrong_type_names_its_path_and_line() {
    let (err, shown) = load_err("# rate\n\n[timing]\nrate_hz = \"fast\"\n");
    assert_eq!(err.key(), Some("timing.rate_hz"));
    assert!(
        shown.contains(":4: timing.rate_hz: invalid type"),
        "{shown}"
    );
}

#[test]
fn wrong_choice_is_refused() {
    let (err, shown) = load_err("[run]\nmode = \"sometimes\"\n");
    assert_eq!(err.key(), Some("run.mode"));
    assert!(
        shown.contains("lockstep") && shown.contains(":2:"),
        "{shown}"
    );
}

#[test]
fn out_of_range_names_its_path_value_and_line() {
    let (err, shown) = load_err("[run]\nname = \"x\"\n\n[timing]\nrate_hz = -5.0\n");
    assert!(matches!(err, ConfigError::Invalid { .. }));
    assert_eq!(err.key(), Some("timing.rate_hz"));
    assert!(
        shown.contains(":5: timing.rate_hz = -5: must be greater than 0"),
        "{shown}"
    );
}

#[test]
fn missing_file_names_the_file() {
    let path = Path::new("/nonexistent/robovln/none.toml");
    let err = Config::load(Some(path), &[]).unwrap_err();
    assert!(matches!(err, ConfigError::Read { .. }));
    let shown = err.to_string();
    assert!(
        shown.starts_with("/nonexistent/robovln/none.toml: cannot read"),
        "{shown}"
    );
}

#[test]
fn text_that_is_not_toml_names_the_line() {
    let (err, shown) = load_err("[run]\nepisodes = 3\n{\"json\": true}\n");
    assert!(matches!(err, ConfigError::Syntax { .. }), "{err:?}");
    assert!(shown.contains(":3: not valid TOML"), "{shown}");
}

#[test]
fn binary_file_is_not_toml() {
    let mut f = tempfile::NamedTempFile::new().unwrap();
    f.write_all(&[0x89, b'P', b'N', b'G', 0xff, 0xfe, 0x00])
        .unwrap();
    let err = Config::load(Some(f.path()), &[]).unwrap_err();
    assert!(matches!(err, ConfigError::NotText { .. }), "{err:?}");
}

#[test]
fn bad_flags_name_the_flag() {
    let err = Config::load(
        None,
        &[Override::parse_assignment("timing.rate_hz=0").unwrap()],
    )
    .unwrap_err();
    assert_eq!(
        err.to_string(),
        "--set timing.rate_hz=0: timing.rate_hz = 0: must be greater than 0 and at most 10000"
    );
    let err =
        Config::load(None, &[Override::parse_assignment("timing.rat=1").unwrap()]).unwrap_err();
    assert_eq!(err.key(), Some("timing.rat"));
    let err =
        Config::load(None, &[Override::parse_assignment("nope.rate=1").unwrap()]).unwrap_err();
    assert_eq!(err.key(), Some("nope"));
    let err = Config::load(
        None,
        &[Override::parse_assignment("timing.rate_hz=x").unwrap()],
    )
    .unwrap_err();
    assert!(err.to_string().contains("invalid type"), "{err}");
    assert!(Override::parse_assignment("timing.rate_hz").is_err());
    assert!(Override::parse_assignment("timing..rate_hz=1").is_err());
}

#[test]
fn a_rule_broken_across_keys_points_at_the_key_it_names() {
    // 10 Hz makes the default 100 ms staleness limit exactly one period: allowed.
    let f = file("[timing]\nrate_hz = 10\n");
    assert!(Config::load(Some(f.path()), &[]).is_ok());
    // 5 Hz makes it shorter than one period.
    let (err, shown) = load_err("[timing]\nrate_hz = 5\n");
    assert_eq!(err.key(), Some("timing.observation_stale_ms"));
    assert!(
        shown.contains("at least one control period (200.000 ms)"),
        "{shown}"
    );
}

#[test]
fn subgoal_staleness_covers_the_reasoner_period() {
    let (err, shown) = load_err("[agent]\nreasoner_period = 20\n");
    assert_eq!(err.key(), Some("timing.subgoal_stale_ms"));
    assert!(shown.contains("20 control periods"), "{shown}");
    let f = file("[agent]\nreasoner_period = 20\n[timing]\nsubgoal_stale_ms = 700.0\n");
    assert!(Config::load(Some(f.path()), &[]).is_ok());
}

#[test]
fn sensor_size_is_bounded_by_the_message_capacity() {
    let f = file("[sensor]\nwidth = 256\nheight = 256\n");
    assert!(Config::load(Some(f.path()), &[]).is_ok());
    let (err, shown) = load_err("[sensor]\nwidth = 512\n");
    assert_eq!(err.key(), Some("sensor.width"));
    assert!(
        shown.contains(":2:") && shown.contains("[1, 256]"),
        "{shown}"
    );
    let (err, _) = load_err("[sensor]\nheight = 0\n");
    assert_eq!(err.key(), Some("sensor.height"));
}

#[test]
fn domain_must_be_a_service_name_prefix() {
    for good in ["robovln", "lab-3/run_7", "a"] {
        let f = file(&format!("[ipc]\ndomain = \"{good}\"\n"));
        assert!(Config::load(Some(f.path()), &[]).is_ok(), "{good}");
    }
    let long = "x".repeat(65);
    for bad in [
        "",
        "/robovln",
        "robovln/",
        "a//b",
        "has space",
        "dot.ted",
        "ü",
        long.as_str(),
    ] {
        let (err, _) = load_err(&format!("[ipc]\ndomain = \"{bad}\"\n"));
        assert_eq!(err.key(), Some("ipc.domain"), "{bad:?}");
    }
}

#[test]
fn other_cross_field_rules() {
    let cases = [
        ("[robot]\ncamera_height_m = 2.0\n", "robot.camera_height_m"),
        ("[agent]\nheads = 3\n", "agent.heads"),
        (
            "[agent]\nensemble = [\"a\", \"b\", \"c\", \"d\", \"e\", \"f\", \"g\", \"h\", \"i\"]\n",
            "agent.ensemble",
        ),
        ("[sensor]\ndepth_min_m = 11.0\n", "sensor.depth_max_m"),
        ("[scene]\nrooms_min = 6\nrooms_max = 4\n", "scene.rooms_max"),
        ("[scene]\nnav_cell_m = 0.2\n", "scene.nav_cell_m"),
        (
            "[dataset]\nmax_geodesic_m = 1.0\n",
            "dataset.max_geodesic_m",
        ),
        ("[timing]\nspin_us = 40000\n", "timing.spin_us"),
        ("[timing]\nsched_priority = 100\n", "timing.sched_priority"),
        (
            "[timing.budget]\npolicy_warn_us = 500\npolicy_fail_us = 100\n",
            "timing.budget.policy_fail_us",
        ),
        ("[run]\nname = \"../escape\"\n", "run.name"),
        ("[record]\nfile = \"sub/run.mcap\"\n", "record.file"),
        ("[train]\nlearning_rate = 0.0\n", "train.learning_rate"),
        (
            "[train]\nmax_epochs = 4\ndecay_epochs = 5\n",
            "train.decay_epochs",
        ),
        ("[eval]\nmax_steps = 0\n", "eval.max_steps"),
        (
            "[controller]\ncarrot_step = 1.5\n",
            "controller.carrot_step",
        ),
    ];
    for (text, key) in cases {
        let (err, _) = load_err(text);
        assert_eq!(err.key(), Some(key), "{text}");
    }
}

#[test]
fn nan_and_infinity_are_refused() {
    let (err, _) = load_err("[robot]\nradius_m = nan\n");
    assert_eq!(err.key(), Some("robot.radius_m"));
    let (err, _) = load_err("[timing]\nrate_hz = inf\n");
    assert_eq!(err.key(), Some("timing.rate_hz"));
}

#[test]
fn shipped_configs_are_valid() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../configs");
    let paper = Config::load(Some(&root.join("paper.toml")), &[]).unwrap();
    assert_eq!(paper.agent.profile, robovln_config::Profile::Paper);
    assert_eq!(
        (
            paper.agent.d_model,
            paper.agent.ff_dim,
            paper.agent.low_hidden
        ),
        (256, 1024, 512)
    );
    assert_eq!((paper.sensor.width, paper.agent.rgb_input_px), (256, 224));
    let realtime = Config::load(Some(&root.join("realtime.toml")), &[]).unwrap();
    assert_eq!(realtime.run.mode, Mode::Realtime);
    assert!(realtime.timing.strict_alloc);
    let default = Config::load(Some(&root.join("default.toml")), &[]).unwrap();
    assert_eq!(default, Config::default());
}

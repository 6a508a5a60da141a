//! `robovln train`: a few steps on collected demonstrations make the loss fall, export weights
//! the runtime's `rt` low level loads, and a run cut short resumes where it stopped; `robovln
//! run --agent hcm` drives with the exported weights, as do the flat agents and the
//! ablations; bad input exits 2.

#![allow(clippy::unwrap_used)] // a test that cannot unwrap has failed

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use robovln_policy::rt::low_level::LowLevelPolicy;
use robovln_policy::rt::weights::TensorFile;
use robovln_tests::{
    assert_refused, assert_replays_bit_for_bit, assets_dir, collect_demos, copy_files, robovln,
    small_benchmark,
};
use serde_json::Value;

/// Collects one train and one val_seen episode into `out`.
fn collect(out: &Path, extra: &[&str]) {
    let o = collect_demos(out, 1, extra);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
}

/// One train and one val_seen episode, collected once per test binary.
fn demos() -> &'static Path {
    static DIR: OnceLock<(tempfile::TempDir, PathBuf)> = OnceLock::new();
    &DIR.get_or_init(|| {
        let tmp = tempfile::tempdir().unwrap();
        let out = tmp.path().join("demos");
        collect(&out, &[]);
        (tmp, out)
    })
    .1
}

fn train(out: &Path, extra: &[&str]) -> std::process::Output {
    train_on(demos(), out, extra)
}

fn train_on(demos: &Path, out: &Path, extra: &[&str]) -> std::process::Output {
    let data = small_benchmark().display().to_string();
    let demos = demos.display().to_string();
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

/// Each logged epoch's train and val_seen losses.
fn epoch_losses(log: &Value) -> Vec<(f64, f64)> {
    let loss = |e: &Value, k: &str| e[k].as_f64().unwrap();
    log["epochs"]
        .as_array()
        .unwrap()
        .iter()
        .map(|e| (loss(e, "train_loss"), loss(e, "val_seen_loss")))
        .collect()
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
        "high_level.safetensors",
        "loss.png",
    ] {
        assert!(out.join(f).is_file(), "{f}");
    }
    let rt = LowLevelPolicy::load(&out.join("low_level.safetensors")).unwrap();
    assert_eq!(rt.spec().hidden, 256, "the small profile's LSTM");

    // Resumed at a lower learning rate, as a schedule would: both epochs record theirs, and
    // the change is warned of; the raised epoch limit is only noted.
    let lower = ["--set", "train.learning_rate=0.002"];
    let o = train(
        &out,
        &[
            &["--agent", "hcm", "--set", "train.max_epochs=2"][..],
            &lower,
        ]
        .concat(),
    );
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(stderr.contains("resuming after epoch 1"), "{stderr}");
    assert!(
        stderr.contains("epoch 1 trained with train.learning_rate = 0.003")
            && stderr.contains("train with train.learning_rate = 0.002"),
        "{stderr}"
    );
    let raised = stderr.lines().filter(|l| l.contains("train.max_epochs"));
    let raised: Vec<_> = raised.collect();
    assert!(
        raised.len() == 1
            && raised[0].contains("INFO")
            && raised[0].contains("ran to train.max_epochs = 1; it now runs to 2"),
        "{stderr}"
    );
    let second = log_of(&o);
    let epochs = second["epochs"].as_array().unwrap();
    assert_eq!(epochs.len(), 2);
    assert_eq!(
        epochs[0], first["epochs"][0],
        "the first epoch is kept as it was"
    );
    let rate = |e: &Value| e["recipe"]["train.learning_rate"].as_f64().unwrap();
    assert_eq!((rate(&epochs[0]), rate(&epochs[1])), (0.003, 0.002));
    assert_eq!(
        epochs[1]["recipe"]["train.demos_dir"].as_str(),
        demos().to_str(),
        "the recipe names the demonstrations --demos gave"
    );
    // Trained on the same episode again, the model fits it better.
    let loss = |e: &Value| e["train_loss"].as_f64().unwrap();
    assert!(loss(&epochs[1]) < loss(&epochs[0]), "{epochs:?}");
}

#[test]
fn a_run_cut_short_and_resumed_ends_where_one_run_through_does() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = |name: &str| tmp.path().join(name);
    let epochs = |n: &str| ["--agent".to_owned(), "hcm".into(), "--set".into(), n.into()];
    let two = epochs("train.max_epochs=2");
    let two: Vec<&str> = two.iter().map(String::as_str).collect();
    let one = epochs("train.max_epochs=1");
    let one: Vec<&str> = one.iter().map(String::as_str).collect();
    let through = log_of(&train(&dir("through"), &two));
    log_of(&train(&dir("cut"), &one));
    // The same first epoch, its checkpoint stripped to the parameters alone, as checkpoints
    // were written before they kept the rest.
    copy_files(&dir("cut"), &dir("stripped"));
    let checkpoint = |d: &str| dir(d).join("checkpoint.safetensors");
    let mut bare = TensorFile::read(&checkpoint("stripped")).unwrap();
    bare.tensors.retain(|name, _| !name.starts_with("adamw."));
    bare.metadata.clear();
    bare.write(&checkpoint("stripped")).unwrap();

    let o = train(&dir("cut"), &two);
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(
        stderr.contains("resuming after epoch 1") && !stderr.contains("start afresh"),
        "{stderr}"
    );
    let resumed = log_of(&o);
    assert_eq!(epoch_losses(&resumed), epoch_losses(&through));
    let (a, b) = (
        TensorFile::read(&checkpoint("cut")).unwrap(),
        TensorFile::read(&checkpoint("through")).unwrap(),
    );
    assert!(a.tensors.keys().any(|n| n.starts_with("adamw.")));
    assert_eq!(
        a.tensors, b.tensors,
        "the parameters and the moments, bit for bit"
    );
    assert_eq!(a.metadata, b.metadata);

    // Without the optimiser's state the run goes on, warned of, and ends elsewhere.
    let o = train(&dir("stripped"), &two);
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(
        stderr.contains("WARN") && stderr.contains("AdamW's moments start afresh"),
        "{stderr}"
    );
    let restarted = log_of(&o);
    assert_eq!(epoch_losses(&restarted)[0], epoch_losses(&through)[0]);
    assert_ne!(epoch_losses(&restarted)[1], epoch_losses(&through)[1]);
}

#[test]
fn on_two_threads_a_run_resumed_ends_where_one_run_through_does_and_more_threads_than_episodes_exit_2()
 {
    let tmp = tempfile::tempdir().unwrap();
    let dir = |name: &str| tmp.path().join(name);
    // Two lanes, so that each thread's share holds one; dropout on (the default), so that each
    // share's masks must resume where they were.
    let run = |out: &str, epochs: &str| {
        log_of(&train(
            &dir(out),
            &[
                "--agent",
                "hcm",
                "--set",
                "train.threads=2",
                "--set",
                "train.batch_episodes=2",
                "--set",
                epochs,
            ],
        ))
    };
    let through = run("through", "train.max_epochs=2");
    run("cut", "train.max_epochs=1");
    let resumed = run("cut", "train.max_epochs=2");
    assert_eq!(epoch_losses(&resumed), epoch_losses(&through));
    assert_eq!(resumed["epochs"][0]["recipe"]["train.threads"], 2);
    let checkpoint = |d: &str| TensorFile::read(&dir(d).join("checkpoint.safetensors")).unwrap();
    let (a, b) = (checkpoint("cut"), checkpoint("through"));
    assert_eq!(
        a.tensors, b.tensors,
        "the parameters and the moments, bit for bit"
    );
    assert_eq!(a.metadata, b.metadata);

    let o = train(
        &dir("more"),
        &[
            "--agent",
            "hcm",
            "--set",
            "train.threads=3",
            "--set",
            "train.batch_episodes=2",
        ],
    );
    assert_eq!(o.status.code(), Some(2));
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(
        stderr.contains("train.threads") && stderr.contains("train.batch_episodes (2)"),
        "{stderr}"
    );
}

#[test]
fn a_decay_over_the_run_lowers_each_epoch_s_learning_rate_and_none_holds_it() {
    let tmp = tempfile::tempdir().unwrap();
    let rates = |name: &str, decay: &str| -> Vec<f64> {
        let log = log_of(&train(
            &tmp.path().join(name),
            &[
                "--agent",
                "hcm",
                "--set",
                "train.max_epochs=2",
                "--set",
                decay,
            ],
        ));
        let epochs = log["epochs"].as_array().unwrap();
        epochs
            .iter()
            .map(|e| e["final_learning_rate"].as_f64().unwrap())
            .collect()
    };
    // The test recipe's rate is 0.003 (see `train`).
    assert_eq!(rates("held", "train.decay_epochs=0"), [0.003, 0.003]);
    // Falling in a line over both epochs: the first ends at half the rate or above, the
    // second below half and below the first.
    let fallen = rates("fallen", "train.decay_epochs=2");
    assert!(
        fallen[0] >= 0.0015 && fallen[0] <= 0.003 && fallen[1] <= 0.0015 && fallen[1] < fallen[0],
        "{fallen:?}"
    );
    // The manifest counts the epoch's steps, so the fall reaches 0 only after the last one:
    // no step trains at 0.
    assert!(fallen[1] > 0.0, "{fallen:?}");
}

#[test]
fn agents_not_built_and_demos_of_another_dataset_exit_2() {
    let tmp = tempfile::tempdir().unwrap();
    for (agent, why) in [
        ("random", "nothing to learn"),
        ("expert", "nothing to learn"),
    ] {
        let o = train(&tmp.path().join("a"), &["--agent", agent]);
        assert_refused(&o, &["agent.kind", why]);
    }
    // Settings that do not fit the agent: (agent, settings, what the refusal names).
    let misfits: [(&str, &[&str], &[&str]); 16] = [
        // Its own previous sub-goal, for a high level that takes none.
        (
            "hcm",
            &["train.own_previous_subgoal=true"],
            &[
                "train.own_previous_subgoal",
                "agent.feed_previous_subgoal = false",
            ],
        ),
        // Its high level's own sub-goal, for an agent with no low level.
        (
            "pm",
            &["train.low_level_own_subgoal=true"],
            &["train.low_level_own_subgoal", "pm"],
        ),
        // The high level's instruction attention, for a flat agent with its own encoder.
        (
            "cma",
            &["agent.instruction_attention=true"],
            &["agent.instruction_attention", "cma"],
        ),
        // A progress head, for a flat agent.
        (
            "seq2seq",
            &["agent.progress_head=true"],
            &["agent.progress_head", "seq2seq"],
        ),
        // A look-ahead head, for a flat agent.
        (
            "cma",
            &["agent.lookahead_head=true"],
            &["agent.lookahead_head", "cma"],
        ),
        // Odometry, an input of the hierarchical high level, for a flat agent.
        (
            "hcm_flat",
            &["agent.odometry=true"],
            &["agent.odometry", "hcm_flat"],
        ),
        // A top-down memory, attended to beside the frames, for the high level without them.
        (
            "hcm_novision",
            &["agent.top_down_map=true"],
            &["agent.top_down_map", "hcm_novision"],
        ),
        // The floor's colour in a memory that is not kept.
        (
            "hcm",
            &["agent.top_down_floor_colour=true"],
            &["agent.top_down_floor_colour", "agent.top_down_map = true"],
        ),
        // How well the words matched the frames, for a flat agent, which has no such words.
        (
            "pm",
            &["agent.attention_match=true"],
            &["agent.attention_match", "pm"],
        ),
        // A goal query, for the high level without vision, which has no contexts to pool.
        (
            "hcm_novision",
            &["agent.goal_query=true", "agent.instruction_attention=true"],
            &["agent.goal_query", "hcm_novision"],
        ),
        // A goal query with no attention over the instruction to stand beside.
        (
            "hcm",
            &["agent.goal_query=true"],
            &["agent.goal_query", "agent.instruction_attention = true"],
        ),
        // A slower reasoner, for an agent with no high level to hold.
        (
            "seq2seq",
            &["agent.reasoner_period=5"],
            &["agent.reasoner_period = 5", "seq2seq", "every tick"],
        ),
        // A period a window of the truncation would start between answers of.
        (
            "hcm",
            &["agent.reasoner_period=3"],
            &[
                "agent.reasoner_period = 3",
                "train.tbptt_steps = 25",
                "such as 24",
            ],
        ),
        // A prefix that names none of the agent's parameters.
        (
            "hcm",
            &["train.trainable=[\"high.nothing.\"]"],
            &["train.trainable", "high.nothing."],
        ),
        // Its own choices, picked by a rule training does not follow.
        (
            "hcm",
            &[
                "agent.feed_previous_subgoal=true",
                "train.own_previous_subgoal=true",
                "agent.earliest_stop_tick=143",
            ],
            &[
                "train.own_previous_subgoal",
                "agent.earliest_stop_tick = 143",
            ],
        ),
        (
            "hcm",
            &[
                "train.low_level_own_subgoal=true",
                "agent.progress_head=true",
                "agent.stop_phase_progress=0.9",
            ],
            &[
                "train.low_level_own_subgoal",
                "agent.stop_phase_progress = 0.9",
            ],
        ),
    ];
    for (i, (agent, settings, words)) in misfits.into_iter().enumerate() {
        let mut args = vec!["--agent", agent];
        for s in settings {
            args.extend(["--set", s]);
        }
        let o = train(&tmp.path().join(format!("misfit{i}")), &args);
        assert_refused(&o, words);
    }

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
    assert_refused(&o, &["another dataset", "manifest.json"]);
}

/// Weights of a two-step smoke training, made once per test binary.
fn smoke_weights() -> &'static Path {
    static DIR: OnceLock<(tempfile::TempDir, PathBuf)> = OnceLock::new();
    &DIR.get_or_init(|| {
        let tmp = tempfile::tempdir().unwrap();
        let out = tmp.path().join("w");
        log_of(&train(&out, &["--agent", "hcm", "--max-steps", "2"]));
        (tmp, out)
    })
    .1
}

fn run_hcm(out: &Path, weights: &Path, extra: &[&str]) -> std::process::Output {
    run_agent("hcm", out, weights, extra)
}

fn run_agent(agent: &str, out: &Path, weights: &Path, extra: &[&str]) -> std::process::Output {
    let data = format!("dataset.dir={}", small_benchmark().display());
    let weights = format!("agent.weights_dir={}", weights.display());
    let mut args = vec![
        "run",
        "--agent",
        agent,
        "--split",
        "val_seen",
        "--episodes",
        "1",
        "--out",
        out.to_str().unwrap(),
        "--set",
        &data,
        "--set",
        &weights,
        "--json",
    ];
    args.extend_from_slice(extra);
    robovln(&args)
}

#[test]
fn the_trained_agent_drives_without_allocating_in_the_loop() {
    let tmp = tempfile::tempdir().unwrap();
    // Never declaring done, the untrained agent drives the whole step limit.
    let o = run_hcm(
        &tmp.path().join("run"),
        smoke_weights(),
        &[
            "--set",
            "agent.stop_probability=1",
            "--set",
            "agent.stop_phase_ticks=0",
            "--set",
            "eval.max_steps=80",
            "--set",
            "timing.strict_alloc=true",
        ],
    );
    assert!(
        !String::from_utf8_lossy(&o.stderr).contains("agent.reasoner_period"),
        "no warning at the period it was trained at"
    );
    let m = log_of(&o);
    assert_eq!(m["agent"], "hcm");
    assert_eq!(m["ticks"], 80, "{m}");
    assert_eq!(m["allocations_after_warmup"], 0);
    assert_eq!(m["allocations_counted"], true);
    assert_eq!(m["task"]["mean"]["steps"], 80.0);
    // The speed of the run and of the training behind its weights.
    assert!(m["episodes_per_minute"].as_f64().unwrap() > 0.0, "{m}");
    assert_eq!(m["training"]["epochs"], 1, "{m}");
    assert!(m["training"]["steps_per_second"].as_f64().unwrap() > 0.0);
    // Taught on frames drawn by this machine's renderer, and run on them: no warning.
    assert_eq!(m["training"]["demos_renderers"], m["renderers"], "{m}");
    assert!(
        !String::from_utf8_lossy(&o.stderr).contains("taught on frames"),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
}

#[test]
fn weights_taught_on_another_renderers_frames_are_run_with_a_warning() {
    let tmp = tempfile::tempdir().unwrap();
    let weights = tmp.path().join("w");
    std::fs::create_dir(&weights).unwrap();
    for f in [
        "high_level.safetensors",
        "low_level.safetensors",
        "train.json",
    ] {
        std::fs::copy(smoke_weights().join(f), weights.join(f)).unwrap();
    }
    let log = weights.join("train.json");
    let mut t: Value = serde_json::from_str(&std::fs::read_to_string(&log).unwrap()).unwrap();
    assert!(
        !t["demos_renderers"].as_array().unwrap().is_empty(),
        "train.json names what drew the demos: {t}"
    );
    t["demos_renderers"] = serde_json::json!(["wgpu: another adapter"]);
    std::fs::write(&log, t.to_string()).unwrap();
    let out = tmp.path().join("run");
    let o = run_hcm(&out, &weights, &["--set", "eval.max_steps=20"]);
    let m = log_of(&o);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("taught on frames drawn by wgpu: another adapter")
            && err.contains(&format!(
                "this run's were drawn by {}",
                m["renderers"][0].as_str().unwrap()
            )),
        "{err}"
    );
    let report = std::fs::read_to_string(out.join("report.md")).unwrap();
    assert!(
        report.contains("**Warning:** the weights were taught"),
        "{report}"
    );
}

#[test]
fn missing_weights_and_another_profile_exit_2_naming_the_file() {
    let tmp = tempfile::tempdir().unwrap();
    let o = run_hcm(&tmp.path().join("a"), &tmp.path().join("none"), &[]);
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("high_level.safetensors") && err.contains("robovln train"),
        "{err}"
    );

    let o = run_hcm(
        &tmp.path().join("b"),
        smoke_weights(),
        &["--set", "agent.profile=paper"],
    );
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("safetensors") && err.contains("profile"),
        "{err}"
    );
}

/// Settings under which an agent, however little trained, drives exactly 40 ticks, with the
/// loop's allocations counted.
const DRIVE_40_TICKS: [&str; 8] = [
    "--set",
    "agent.stop_probability=1",
    "--set",
    "agent.stop_phase_ticks=0",
    "--set",
    "eval.max_steps=40",
    "--set",
    "timing.strict_alloc=true",
];

#[test]
fn a_reasoner_slower_than_training_is_warned_of_and_still_drives_without_allocating() {
    let tmp = tempfile::tempdir().unwrap();
    let slower = [&DRIVE_40_TICKS[..], &["--set", "agent.reasoner_period=3"]].concat();
    let o = run_hcm(&tmp.path().join("run"), smoke_weights(), &slower);
    let err = String::from_utf8_lossy(&o.stderr).to_string();
    assert!(
        err.contains("agent.reasoner_period = 3")
            && err.contains("trained answering one tick in 1,")
            && err.contains("one frame in 3"),
        "{err}"
    );
    let m = log_of(&o);
    assert_eq!(m["ticks"], 40, "{m}");
    assert_eq!(m["allocations_after_warmup"], 0, "{m}");
}

/// The setting that has the high level in `dir` vote with the run's own.
fn ensemble_of(dir: &Path) -> String {
    format!("agent.ensemble=[{:?}]", dir.display().to_string())
}

#[test]
fn an_ensemble_drives_as_its_high_levels_vote_and_misfit_members_exit_2() {
    let tmp = tempfile::tempdir().unwrap();
    let alone = log_of(&run_hcm(
        &tmp.path().join("alone"),
        smoke_weights(),
        &DRIVE_40_TICKS,
    ));
    // Its own copy voting with it changes no decision, and the loop still does not allocate.
    let same = ensemble_of(smoke_weights());
    let voted = log_of(&run_hcm(
        &tmp.path().join("voted"),
        smoke_weights(),
        &[&DRIVE_40_TICKS[..], &["--set", &same]].concat(),
    ));
    assert_eq!(voted["ticks"], 40, "{voted}");
    assert_eq!(voted["allocations_after_warmup"], 0, "{voted}");
    assert_eq!(voted["task"], alone["task"]);
    let missing = tmp.path().join("none");
    let o = run_hcm(
        &tmp.path().join("missing"),
        smoke_weights(),
        &["--set", &ensemble_of(&missing)],
    );
    assert_refused(
        &o,
        &[
            &missing.join("high_level.safetensors").display().to_string(),
            "(agent.ensemble)",
        ],
    );
    let o = run_agent(
        "expert",
        &tmp.path().join("expert"),
        smoke_weights(),
        &["--set", &same],
    );
    assert_refused(&o, &["agent.ensemble", "the expert agent"]);
}

#[test]
fn with_a_top_down_memory_the_match_and_a_goal_query_it_drives_without_allocating_and_another_camera_exits_2()
 {
    let tmp = tempfile::tempdir().unwrap();
    let w = tmp.path().join("w");
    // The match, the floor's colour, the look-ahead head and the goal query ride along:
    // each of the three contexts then carries the match, each memory cell the colour, and
    // the goal query pools the three a second time.
    let memory = [
        "--set",
        "agent.top_down_map=true",
        "--set",
        "agent.attention_match=true",
        "--set",
        "agent.top_down_floor_colour=true",
        "--set",
        "agent.lookahead_head=true",
        "--set",
        "agent.instruction_attention=true",
        "--set",
        "agent.goal_query=true",
    ];
    let log = log_of(&train(
        &w,
        &[&["--agent", "hcm", "--max-steps", "2"][..], &memory].concat(),
    ));
    assert_eq!(log["stopped"], "max_steps", "{log}");
    let high = TensorFile::read(&w.join("high_level.safetensors")).unwrap();
    assert!(high.tensors.contains_key("high.map_code"));
    let recorded = |k: &str| high.metadata.get(k).cloned();
    assert_eq!(recorded("top_down_hfov_deg").as_deref(), Some("90"));
    assert_eq!(
        recorded("top_down_camera_height_m").as_deref(),
        Some("1.25")
    );
    assert_eq!(recorded("attention_match").as_deref(), Some("1"));
    assert_eq!(recorded("top_down_floor_colour").as_deref(), Some("1"));
    assert_eq!(high.tensors["high.map_cells.weight"].shape[1], 9);
    assert_eq!(recorded("lookahead_head").as_deref(), Some("1"));
    assert_eq!(high.tensors["high.lookahead.weight"].shape[0], 4);
    assert_eq!(recorded("goal_query").as_deref(), Some("1"));
    assert!(high.tensors.contains_key("high.goal_query"));
    let m = log_of(&run_hcm(&tmp.path().join("run"), &w, &DRIVE_40_TICKS));
    assert_eq!(m["ticks"], 40, "{m}");
    assert_eq!(m["allocations_after_warmup"], 0, "{m}");
    // The weights record the camera the memory was built with; another is refused.
    let wider = [&DRIVE_40_TICKS[..], &["--set", "sensor.hfov_deg=100"]].concat();
    let o = run_hcm(&tmp.path().join("wider"), &w, &wider);
    assert_refused(
        &o,
        &[
            "high_level.safetensors",
            "top-down memory",
            "sensor.hfov_deg",
        ],
    );
}

#[test]
fn trained_at_a_reasoner_period_it_drives_and_fine_tunes_there_by_default_and_is_warned_of_elsewhere()
 {
    let tmp = tempfile::tempdir().unwrap();
    let w = tmp.path().join("w");
    let slower = ["--set", "agent.reasoner_period=5"];
    let log = log_of(&train(
        &w,
        &[&["--agent", "hcm", "--max-steps", "2"][..], &slower].concat(),
    ));
    assert_eq!(
        log["epochs"][0]["recipe"]["agent.reasoner_period"], 5,
        "{log}"
    );
    let warned = |o: &std::process::Output| {
        String::from_utf8_lossy(&o.stderr).contains("agent.reasoner_period")
    };
    // Left at its default, the period follows the weights, and the run's config names it.
    let run = tmp.path().join("default");
    let by_default = run_hcm(&run, &w, &DRIVE_40_TICKS);
    assert!(
        !warned(&by_default),
        "{}",
        String::from_utf8_lossy(&by_default.stderr)
    );
    let m = log_of(&by_default);
    assert_eq!(m["ticks"], 40, "{m}");
    assert_eq!(m["allocations_after_warmup"], 0, "{m}");
    let config = std::fs::read_to_string(run.join("config.toml")).unwrap();
    assert!(config.contains("reasoner_period = 5"), "{config}");
    // Fine-tuning from them keeps their period too.
    let tuned = log_of(&train(
        &tmp.path().join("tuned"),
        &[
            "--agent",
            "hcm",
            "--max-steps",
            "2",
            "--init",
            w.to_str().unwrap(),
        ],
    ));
    assert_eq!(
        tuned["epochs"][0]["recipe"]["agent.reasoner_period"], 5,
        "{tuned}"
    );
    let at_1 = run_hcm(
        &tmp.path().join("at1"),
        &w,
        &[&DRIVE_40_TICKS[..], &["--set", "agent.reasoner_period=1"]].concat(),
    );
    let err = String::from_utf8_lossy(&at_1.stderr).to_string();
    assert!(
        err.contains("agent.reasoner_period = 1")
            && err.contains("trained answering one tick in 5,"),
        "{err}"
    );
    // High levels of two periods cannot vote together.
    let ensemble = ensemble_of(&w);
    let o = run_hcm(
        &tmp.path().join("ensemble"),
        smoke_weights(),
        &["--set", &ensemble],
    );
    assert_refused(
        &o,
        &[
            "(agent.ensemble)",
            "trained answering one tick in 5, and agent.weights_dir's high level one in 1",
        ],
    );
}

#[test]
fn the_flat_agents_and_the_ablations_train_and_drive_without_allocating() {
    let tmp = tempfile::tempdir().unwrap();
    for agent in [
        "seq2seq",
        "pm",
        "cma",
        "hcm_flat",
        "hcm_novision",
        "hcm_early_fusion",
    ] {
        let w = tmp.path().join(agent);
        let mirror = "train.mirror_probability=0.5";
        let log = log_of(&train(
            &w,
            &["--agent", agent, "--max-steps", "2", "--set", mirror],
        ));
        assert_eq!(log["agent"], agent);
        // A flat agent is one network in the reasoner; the ablations keep the rt low level.
        assert_eq!(
            w.join("low_level.safetensors").is_file(),
            agent.starts_with("hcm_") && agent != "hcm_flat",
            "{agent}"
        );
        let o = run_agent(
            agent,
            &tmp.path().join(format!("run-{agent}")),
            &w,
            &DRIVE_40_TICKS,
        );
        let m = log_of(&o);
        assert_eq!(m["agent"], agent);
        assert_eq!(m["ticks"], 40, "{agent}: {m}");
        assert_eq!(m["allocations_after_warmup"], 0, "{agent}");
        // Its record replays bit for bit: it keeps a flat agent's raw commands and an
        // ablation's visual features.
        assert_replays_bit_for_bit(&tmp.path().join(format!("run-{agent}/run.mcap")), 40);
    }
    // A run directory of one agent is no place to train another.
    let o = train(
        &tmp.path().join("seq2seq"),
        &["--agent", "cma", "--max-steps", "2"],
    );
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("train.json") && err.contains("seq2seq agent"),
        "{err}"
    );
    // Weights of one agent are refused for another, naming both.
    let o = run_hcm(&tmp.path().join("wrong"), &tmp.path().join("cma"), &[]);
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("high_level.safetensors") && err.contains("\"cma\" agent"),
        "{err}"
    );
}

#[test]
fn the_hcm_trains_and_drives_over_frozen_mobilenet_and_minilm_and_bad_encoder_settings_exit_2() {
    let tmp = tempfile::tempdir().unwrap();
    let assets = format!("run.assets_dir={}", assets_dir().display());
    let rgb = ["--set", "agent.rgb_encoder=mobilenet_v2", "--set", &assets];
    let text = ["--set", "agent.text_encoder=minilm"];
    let w = tmp.path().join("w");
    // Every episode mirrored: MobileNetV2 takes flipped frames, MiniLM the swapped words.
    let mut args = vec![
        "--agent",
        "hcm",
        "--max-steps",
        "2",
        "--set",
        "train.mirror_probability=1",
    ];
    args.extend_from_slice(&rgb);
    args.extend_from_slice(&text);
    log_of(&train(&w, &args));
    // The high level names its encoders and the side MobileNetV2 took frames at. It holds
    // the learned projections of MobileNetV2's 1280 channels and of MiniLM's 384, and none
    // of either network's own weights, nor the CNN's or the word embeddings they replace.
    let high = TensorFile::read(&w.join("high_level.safetensors")).unwrap();
    assert_eq!(high.metadata["rgb_encoder"], "mobilenet_v2");
    assert_eq!(high.metadata["rgb_input_px"], "64");
    assert_eq!(high.metadata["text_encoder"], "minilm");
    for (name, shape) in [
        ("rgb_encoder.global.weight", [128, 1280]),
        ("high.rgb_cells.weight", [128, 1280]),
        ("high.text_projection.weight", [128, 384]),
    ] {
        high.get_shaped(name, &shape).unwrap();
    }
    for absent in [
        "features.",
        "rgb_encoder.conv",
        "high.words",
        "encoder.layer",
        "embeddings.",
    ] {
        assert!(
            !high.tensors.keys().any(|k| k.starts_with(absent)),
            "{absent}"
        );
    }

    let mut drive = DRIVE_40_TICKS.to_vec();
    drive.extend_from_slice(&rgb);
    drive.extend_from_slice(&text);
    let m = log_of(&run_hcm(&tmp.path().join("run"), &w, &drive));
    assert_eq!(m["ticks"], 40, "{m}");
    assert_eq!(m["allocations_after_warmup"], 0);

    let refused = |o: std::process::Output, words: &[&str]| assert_refused(&o, words);
    // Weights over one encoder are refused under a config naming the other, both ways.
    refused(
        run_hcm(&tmp.path().join("a"), &w, &[]),
        &[
            "high_level.safetensors",
            "rgb_encoder mobilenet_v2; agent.rgb_encoder is cnn",
        ],
    );
    refused(
        run_hcm(&tmp.path().join("b"), &w, &rgb),
        &["text_encoder minilm; agent.text_encoder is learned"],
    );
    refused(
        run_hcm(&tmp.path().join("c"), smoke_weights(), &rgb),
        &["rgb_encoder cnn; agent.rgb_encoder is mobilenet_v2"],
    );
    // A missing asset names the command that fetches it.
    let none = format!("run.assets_dir={}", tmp.path().join("none").display());
    for (encoder, file) in [
        ("agent.rgb_encoder=mobilenet_v2", "mobilenet_v2.safetensors"),
        ("agent.text_encoder=minilm", "config.json"),
    ] {
        refused(
            train(
                &tmp.path().join("d"),
                &[
                    "--agent",
                    "hcm",
                    "--max-steps",
                    "2",
                    "--set",
                    encoder,
                    "--set",
                    &none,
                ],
            ),
            &[file, "robovln assets fetch"],
        );
    }
    // A flat agent takes neither; a grid of another size is not built: refused, not quietly
    // replaced.
    for encoder in [
        "agent.rgb_encoder=mobilenet_v2",
        "agent.text_encoder=minilm",
    ] {
        refused(
            train(
                &tmp.path().join("e"),
                &["--agent", "seq2seq", "--set", encoder, "--set", &assets],
            ),
            &["only the HCM agents", "seq2seq"],
        );
    }
    refused(
        train(
            &tmp.path().join("g"),
            &["--agent", "hcm", "--set", "agent.visual_grid=8"],
        ),
        &["agent.visual_grid = 8", "4×4"],
    );
}

#[test]
fn mobilenet_feature_maps_cached_at_collection_train_as_the_frames_they_were_computed_from() {
    let tmp = tempfile::tempdir().unwrap();
    let assets = format!("run.assets_dir={}", assets_dir().display());
    let rgb = ["--set", "agent.rgb_encoder=mobilenet_v2", "--set", &assets];
    let cached = tmp.path().join("cached");
    collect(&cached, &rgb);
    let m = robovln_runtime::demos::open(&cached, small_benchmark()).unwrap();
    let c = m.rgb_features.clone().unwrap();
    assert_eq!(
        (
            c.encoder.as_str(),
            c.input_px,
            c.channels,
            c.height,
            c.width
        ),
        ("mobilenet_v2", 64, 1280, 2, 2)
    );
    let chunk = robovln_runtime::demos::read_chunk(&cached, &m.splits[0].chunks[0]).unwrap();
    let maps = chunk.rgb_map.as_ref().unwrap();
    assert_eq!(maps.len(), chunk.steps());
    // The same frames as demos collected without the cache.
    let plain = robovln_runtime::demos::open(demos(), small_benchmark()).unwrap();
    assert!(plain.rgb_features.is_none());
    let plain_chunk = robovln_runtime::demos::read_chunk(demos(), &plain.splits[0].chunks[0]);
    assert_eq!(plain_chunk.unwrap().rgb, chunk.rgb);

    // Two optimiser steps on the cached maps and two on MobileNetV2 run over the frames end
    // level, up to the maps' half precision.
    let args = [
        "--agent",
        "hcm",
        "--max-steps",
        "2",
        "--set",
        "train.val_chunks=1",
    ];
    let with = |demos: &Path, out: &str| {
        let mut a = args.to_vec();
        a.extend_from_slice(&rgb);
        train_on(demos, &tmp.path().join(out), &a)
    };
    let from_cache = with(&cached, "a");
    assert!(
        String::from_utf8_lossy(&from_cache.stderr).contains("feature maps cached in"),
        "{}",
        String::from_utf8_lossy(&from_cache.stderr)
    );
    let from_cache = log_of(&from_cache)["epochs"][0].clone();
    let from_frames = log_of(&with(demos(), "b"))["epochs"][0].clone();
    for key in ["train_loss", "val_seen_loss"] {
        let (a, b) = (
            from_cache[key].as_f64().unwrap(),
            from_frames[key].as_f64().unwrap(),
        );
        assert!(
            (a - b).abs() <= 1e-3 * b.abs(),
            "{key}: {a} cached, {b} computed"
        );
    }

    // Maps cannot be mirrored as frames can.
    let mut mirrored = args.to_vec();
    mirrored.extend_from_slice(&rgb);
    mirrored.extend_from_slice(&["--set", "train.mirror_probability=0.5"]);
    assert_refused(
        &train_on(&cached, &tmp.path().join("m"), &mirrored),
        &["train.mirror_probability", "cannot be mirrored"],
    );

    // The small CNN reads frames, not maps; a chunk that lacks the maps its manifest promises
    // is refused.
    log_of(&train_on(&cached, &tmp.path().join("c"), &args));
    let broken = tmp.path().join("broken");
    copy_files(demos(), &broken);
    let mut promised = plain.clone();
    promised.rgb_features = Some(c);
    robovln_runtime::demos::write_manifest(&broken, &promised).unwrap();
    assert_refused(
        &with(&broken, "d"),
        &["train-0000.safetensors.zst", "caches no RGB feature maps"],
    );
}

#[test]
fn a_run_with_init_starts_from_those_weights_and_refuses_another_agents() {
    let tmp = tempfile::tempdir().unwrap();
    let init = smoke_weights().display().to_string();
    // So small a rate that one step leaves every parameter as it was.
    let still = ["--set", "train.learning_rate=1e-30", "--max-steps", "1"];
    let read = |dir: &Path, f: &str| TensorFile::read(&dir.join(f)).unwrap().tensors;

    let started = tmp.path().join("started");
    let mut args = vec!["--agent", "hcm", "--init", &init];
    args.extend_from_slice(&still);
    let log = log_of(&train(&started, &args));
    assert_eq!(
        log["init"],
        init.as_str(),
        "train.json names where it began"
    );
    let seeded = tmp.path().join("seeded");
    let mut args = vec!["--agent", "hcm"];
    args.extend_from_slice(&still);
    log_of(&train(&seeded, &args));
    for f in ["high_level.safetensors", "low_level.safetensors"] {
        let from = read(smoke_weights(), f);
        assert_eq!(read(&started, f), from, "{f}: the weights it started from");
        assert_ne!(read(&seeded, f), from, "{f}: a seeded start is elsewhere");
    }

    let o = train(
        &tmp.path().join("flat"),
        &["--agent", "seq2seq", "--init", &init],
    );
    assert_refused(&o, &["high_level.safetensors", "\"hcm\" agent", "seq2seq"]);
    let missing = tmp.path().join("nowhere");
    let o = train(
        &tmp.path().join("none"),
        &["--agent", "hcm", "--init", missing.to_str().unwrap()],
    );
    assert_refused(&o, &["--init", "nowhere", "high_level.safetensors"]);
}

//! `robovln collect --along RECORD`: adds the train episodes a learned agent drove, as its
//! record holds them, to a demos directory (dataset aggregation, DAgger).
//!
//! Taught only along the expert's path, the high level never sees the states its own mistakes
//! lead to, and on its own trajectories it keeps the wrong side once it has drifted. Along the
//! agent's trajectory the oracle still labels every pose with its sub-goal, so those steps
//! teach the high level to recover. The commands recorded are the agent's own, not targets,
//! so by default the chunks mark them `expert = 0` and training leaves the (v, ω) and stop
//! terms out on them. With [`AlongPlan::expert_commands`] the low level is taught there too:
//! each pose short of the stop phase gets the command the feedback controller gives toward a
//! carrot on the shortest path from that pose (the goal's geodesic field, followed down for
//! the carrot's reach), from the speed the robot had, so the low level learns to come back
//! from the furniture its own commands drove it against. Frames are rendered again from the
//! recorded poses, so a record needs no images.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

use rayon::prelude::*;
use serde_json::Value;

use nalgebra::Point2;
use robovln_config::Config;
use robovln_policy::rt::controller::{self, ControllerSpec};
use robovln_sim::episode::Episode;
use robovln_sim::nav::{GeodesicField, NavGrid};
use robovln_sim::oracle::HighLevelAction;
use robovln_sim::sensor::Camera;

use super::collect::{Frames, Scenes};
use super::{
    Aggregated, Chunk, EPISODES_PER_CHUNK, FrameEncoder, Manifest, write_chunk, write_manifest,
};
use crate::clock::{Clock, MonotonicClock};
use crate::dataset::check::load_split;
use crate::dataset::{DatasetError, Split};
use crate::replay::{read_channels, recorded_config};

/// The chunk-name prefix of the agent-driven train episodes.
pub const PREFIX: &str = "train-learner";

/// What to add.
#[derive(Debug, Clone)]
pub struct AlongPlan {
    /// The dataset directory.
    pub data: PathBuf,
    /// The demos directory to add to (it must exist, collected from `data`).
    pub demos: PathBuf,
    /// Records of runs over the train split, in order.
    pub records: Vec<PathBuf>,
    /// Whether a record may have labelled the stop phase within a wider radius than the
    /// demos directory's (`collect --along --wider-stop`).
    pub wider_stop: bool,
    /// Whether the agent's poses outside the stop phase are labelled with the expert's
    /// command from there, for the low level (`collect --along --expert-commands`).
    pub expert_commands: bool,
}

/// One recorded tick of an episode.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Tick {
    pose: [f64; 3],
    oracle: u8,
    command: [f32; 2],
    stop: bool,
}

/// One episode as the agent drove it.
#[derive(Debug, Clone)]
struct Driven {
    id: u64,
    ticks: Vec<Tick>,
}

/// Adds the episodes of every record of `plan` to its demos directory, and rewrites the
/// manifest last. Where the directory caches feature maps, `encoder` must compute the same
/// ones, and the new chunks cache them too.
pub fn collect_along(
    cfg: &Config,
    plan: &AlongPlan,
    encoder: Option<&dyn FrameEncoder>,
) -> Result<Manifest, DatasetError> {
    let mut manifest = super::open(&plan.demos, &plan.data)?;
    let manifest_file = plan.demos.join("manifest.json");
    let camera = Camera::from_config(cfg);
    if (camera.width, camera.height) != (manifest.width, manifest.height) {
        return Err(DatasetError::BadInput(format!(
            "{}: frames of {}×{}, but sensor.width × sensor.height is {}×{}",
            manifest_file.display(),
            manifest.width,
            manifest.height,
            camera.width,
            camera.height
        )));
    }
    let encoder = match &manifest.rgb_features {
        None => {
            if encoder.is_some() {
                tracing::info!(
                    "{} caches no feature maps, so neither will the chunks added",
                    manifest_file.display()
                );
            }
            None
        }
        Some(c) => match encoder {
            Some(e) if e.cached() == *c => Some(e),
            _ => {
                return Err(DatasetError::BadInput(format!(
                    "{}: its chunks cache {} feature maps of {}² frames; add to it with \
                     agent.rgb_encoder = {} and agent.rgb_input_px = {}",
                    manifest_file.display(),
                    c.encoder,
                    c.input_px,
                    c.encoder,
                    c.input_px
                )));
            }
        },
    };
    let Some(train_at) = manifest.splits.iter().position(|s| s.split == "train") else {
        return Err(DatasetError::BadInput(format!(
            "{}: no train split to add to",
            manifest_file.display()
        )));
    };
    let train = load_split(&plan.data, Split::Train)?;
    let episodes: BTreeMap<u64, &Episode> = train
        .episodes
        .episodes
        .iter()
        .map(|e| (e.episode_id, e))
        .collect();
    let mut index: usize = manifest.aggregated.iter().map(|a| a.chunks.len()).sum();
    let threads = crate::run::threads(cfg);
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .map_err(|e| DatasetError::Runtime(format!("cannot start {threads} threads: {e}")))?;
    let clock = MonotonicClock;
    let controller = ControllerSpec::from_config(cfg);
    for record in &plan.records {
        let began = clock.now_ns();
        let bad = |what: String| DatasetError::BadInput(format!("{}: {what}", record.display()));
        let recorded = recorded_config(record).map_err(|e| bad(e.to_string()))?;
        if recorded.run.split != Split::Train.name() {
            return Err(bad(format!(
                "drove the {} split; only train episodes may be added (val_seen chooses the \
                 epoch to keep, and the rest are for evaluation)",
                recorded.run.split
            )));
        }
        let radius = recorded.dataset.oracle_stop_radius_m;
        let wider = plan.wider_stop && radius > manifest.oracle_stop_radius_m;
        if radius != manifest.oracle_stop_radius_m && !wider {
            let hint = if radius > manifest.oracle_stop_radius_m {
                "; add it with --wider-stop to teach those stops on purpose"
            } else {
                ""
            };
            return Err(bad(format!(
                "its oracle labelled the stop phase within dataset.oracle_stop_radius_m = {} m \
                 of the goal, but {} was labelled within {} m{hint}",
                radius,
                manifest_file.display(),
                manifest.oracle_stop_radius_m
            )));
        }
        let channels = read_channels(record).map_err(|e| bad(e.to_string()))?;
        let driven = driven_episodes(&channels).map_err(bad)?;
        check_same_episodes(&channels, &episodes).map_err(bad)?;
        let steps: usize = driven.iter().map(|d| d.ticks.len()).sum();
        let bar = crate::progress::bar(driven.len() as u64, "episodes", "rendering");
        let groups: Vec<&[Driven]> = driven.chunks(EPISODES_PER_CHUNK).collect();
        type Written = (String, u64, BTreeSet<String>);
        let written: Vec<Result<Written, DatasetError>> = pool.install(|| {
            groups
                .par_iter()
                .enumerate()
                .map(|(k, group)| {
                    let teach = plan.expert_commands.then_some(&controller);
                    let (mut chunk, drawn_by) =
                        render(cfg, &plan.data, &camera, &episodes, group, teach)?;
                    chunk.cache_maps(encoder, &format!("chunk {}", index + k))?;
                    bar.inc(group.len() as u64);
                    let steps = chunk.steps() as u64;
                    write_chunk(&plan.demos, PREFIX, index + k, &chunk)
                        .map(|n| (n, steps, drawn_by))
                })
                .collect()
        });
        bar.finish_and_clear();
        let mut chunks = Vec::new();
        let mut chunk_steps = Vec::new();
        let mut drawn = Vec::new();
        for w in written {
            let (name, steps, drawn_by) = w?;
            chunks.push(name);
            chunk_steps.push(steps);
            drawn.extend(drawn_by);
        }
        manifest.renderers =
            super::renderers_of_both(std::mem::take(&mut manifest.renderers), drawn);
        index += chunks.len();
        let split = &mut manifest.splits[train_at];
        // A manifest from before chunks were counted stays uncounted: a part would mislead.
        if split.chunk_steps.len() == split.chunks.len() {
            split.chunk_steps.extend(chunk_steps);
        }
        split.episodes += driven.len() as u64;
        split.steps += steps as u64;
        split.chunks.extend(chunks.iter().cloned());
        manifest.aggregated.push(Aggregated {
            record: record.clone(),
            agent: recorded.agent.kind.name().to_owned(),
            weights: recorded.agent.weights_dir.clone(),
            episodes: driven.len() as u64,
            steps: steps as u64,
            chunks,
            seconds: (clock.now_ns() - began) as f64 / 1e9,
            oracle_stop_radius_m: wider.then_some(radius),
            expert_commands: plan.expert_commands,
        });
    }
    write_manifest(&plan.demos, &manifest)?;
    Ok(manifest)
}

/// Renders `group`'s episodes along their recorded poses into one chunk, and says what drew
/// its frames; with `teach`, labels the poses outside the stop phase with its expert's
/// commands ([`expert_commands`]).
fn render(
    cfg: &Config,
    data: &Path,
    camera: &Camera,
    episodes: &BTreeMap<u64, &Episode>,
    group: &[Driven],
    teach: Option<&ControllerSpec>,
) -> Result<(Chunk, BTreeSet<String>), DatasetError> {
    let mut chunk = Chunk::new(camera.width as usize, camera.height as usize);
    let mut scenes = Scenes::new(cfg, data);
    let mut frames = Frames::new(camera);
    for d in group {
        let Some(e) = episodes.get(&d.id) else {
            return Err(DatasetError::BadInput(format!(
                "episode {} is not in the train split",
                d.id
            )));
        };
        let world = scenes.get(&e.scene_id)?;
        let taught = match teach {
            Some(spec) => expert_commands(spec, &world.grid, &e.goal_xy(), &d.ticks),
            None => vec![None; d.ticks.len()],
        };
        for (t, expert) in d.ticks.iter().zip(taught) {
            let [x, y, yaw] = t.pose;
            frames.push(&mut chunk, world, x, y, yaw)?;
            chunk.subgoal.push(t.oracle);
            chunk.pose.push([x as f32, y as f32, yaw as f32]);
            match expert {
                Some(command) => {
                    chunk.action.push(command);
                    chunk.stop.push(0);
                    chunk.expert.push(1);
                }
                None => {
                    chunk.action.push(t.command);
                    chunk.stop.push(u8::from(t.stop));
                    chunk.expert.push(0);
                }
            }
        }
        chunk.episode_id.push(d.id);
        chunk.offset.push(chunk.steps() as u64);
    }
    Ok((chunk, scenes.renderers))
}

/// The feedback controller's command at each of an episode's recorded ticks, toward a carrot
/// its reach down the goal's geodesic field from the tick's pose, from the speed of the
/// command before; `None` in the stop phase (the oracle's label 3), where the goal cannot be
/// reached, or off the navigable area.
fn expert_commands(
    spec: &ControllerSpec,
    grid: &NavGrid,
    goal: &Point2<f64>,
    ticks: &[Tick],
) -> Vec<Option<[f32; 2]>> {
    let Some(field) = GeodesicField::toward(grid, goal) else {
        return vec![None; ticks.len()];
    };
    let mut speed = 0.0;
    ticks
        .iter()
        .map(|t| {
            let [x, y, yaw] = t.pose;
            let here = Point2::new(x, y);
            let command = (t.oracle != HighLevelAction::Stop as u8)
                .then(|| field.carrot(grid, &here, spec.reach_m))
                .flatten()
                .map(|carrot| {
                    let heading = controller::heading_error(carrot - here, yaw);
                    let (angular, v) = controller::steer(spec, speed, heading);
                    [v as f32, angular as f32]
                });
            speed = f64::from(t.command[0]);
            command
        })
        .collect()
}

/// The episodes of a record's `/observation` and `/cmd` channels, in the order they ran, each
/// with the ticks that have both an observation and the command that answered it.
fn driven_episodes(channels: &BTreeMap<String, Vec<Value>>) -> Result<Vec<Driven>, String> {
    let empty = Vec::new();
    let field = |m: &Value, topic: &str, key: &str| -> Result<Value, String> {
        m.get(key)
            .cloned()
            .ok_or_else(|| format!("a message on {topic} has no {key:?}"))
    };
    let number = |m: &Value, topic: &str, key: &str| -> Result<f64, String> {
        field(m, topic, key)?
            .as_f64()
            .ok_or_else(|| format!("{topic}: {key:?} is not a number"))
    };
    let mut commands: BTreeMap<(u64, u64), ([f32; 2], bool)> = BTreeMap::new();
    for m in channels.get("/cmd").unwrap_or(&empty) {
        let key = (
            number(m, "/cmd", "episode_id")? as u64,
            number(m, "/cmd", "tick")? as u64,
        );
        let command = [
            number(m, "/cmd", "v")? as f32,
            number(m, "/cmd", "omega")? as f32,
        ];
        let stop = field(m, "/cmd", "stop")?.as_bool().unwrap_or(false);
        commands.insert(key, (command, stop));
    }
    let mut order: Vec<u64> = Vec::new();
    let mut ticks: BTreeMap<u64, BTreeMap<u64, Tick>> = BTreeMap::new();
    for m in channels.get("/observation").unwrap_or(&empty) {
        let id = number(m, "/observation", "episode_id")? as u64;
        let tick = number(m, "/observation", "tick")? as u64;
        let pose = field(m, "/observation", "pose")?;
        let pose: Vec<f64> = pose
            .as_array()
            .map(|p| p.iter().filter_map(Value::as_f64).collect())
            .unwrap_or_default();
        let [x, y, yaw] = pose[..] else {
            return Err("/observation: \"pose\" is not [x, y, yaw]".into());
        };
        let oracle = number(m, "/observation", "oracle")?;
        let Some(&(command, stop)) = commands.get(&(id, tick)) else {
            continue;
        };
        if !ticks.contains_key(&id) {
            order.push(id);
        }
        ticks.entry(id).or_default().insert(
            tick,
            Tick {
                pose: [x, y, yaw],
                oracle: oracle.clamp(0.0, 3.0) as u8,
                command,
                stop,
            },
        );
    }
    if order.is_empty() {
        return Err(
            "no episode with both /observation and /cmd messages (was it recorded with \
             record.enabled = true?)"
                .into(),
        );
    }
    Ok(order
        .into_iter()
        .map(|id| Driven {
            id,
            ticks: ticks
                .remove(&id)
                .unwrap_or_default()
                .into_values()
                .collect(),
        })
        .collect())
}

/// Every episode a record started must be the dataset's train episode of that id, with the same
/// instruction: a record of another dataset would teach wrong labels.
fn check_same_episodes(
    channels: &BTreeMap<String, Vec<Value>>,
    episodes: &BTreeMap<u64, &Episode>,
) -> Result<(), String> {
    for m in channels.get("/episode").into_iter().flatten() {
        if m.get("event").and_then(Value::as_str) != Some("start") {
            continue;
        }
        let id = m
            .get("episode_id")
            .and_then(Value::as_u64)
            .unwrap_or(u64::MAX);
        let said = m.get("instruction").and_then(Value::as_str).unwrap_or("");
        match episodes.get(&id) {
            None => return Err(format!("episode {id} is not in the dataset's train split")),
            Some(e) if e.instruction_text != said => {
                return Err(format!(
                    "episode {id}'s instruction differs from the dataset's: recorded on \
                     another dataset"
                ));
            }
            Some(_) => {}
        }
    }
    Ok(())
}

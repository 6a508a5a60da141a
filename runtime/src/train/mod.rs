//! `robovln train`: imitation learning on collected demonstrations, with progress bars, a
//! checkpoint every epoch (and resumption from the last one), early stopping on the val_seen
//! loss, a loss curve, and the best weights exported for the runtime.
//!
//! Built so far: the HCM low level with its visual encoders, trained by teacher forcing on the
//! oracle's sub-goals. The high level and the flat baselines come next.

mod curve;

use std::path::{Path, PathBuf};

use rand::SeedableRng;
use rand::seq::SliceRandom;
use rand_chacha::ChaCha8Rng;
use robovln_config::{AgentKind, Config};
use robovln_policy::model::low_level::LowLevelDims;
use robovln_policy::model::train_low::{Batch, Carried, LowLevelTrainer, TrainSettings};
use serde::{Deserialize, Serialize};

use crate::clock::{Clock, MonotonicClock};
use crate::dataset::DatasetError;
use crate::demos::{self, Chunk, Manifest};

/// The frame size the small encoders take [pixels].
const FRAME_PX: u32 = 64;

/// What to train.
#[derive(Debug, Clone)]
pub struct TrainPlan {
    /// The dataset the demos were collected from.
    pub data: PathBuf,
    /// The demos directory.
    pub demos: PathBuf,
    /// Where checkpoints, the log, the curve and the weights go.
    pub out: PathBuf,
    /// Stop after this many optimiser steps in all (a smoke run); `None` trains to the end.
    pub max_steps: Option<u64>,
}

/// One epoch, as `train.json` records it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EpochLog {
    pub epoch: u32,
    /// Mean loss per window.
    pub train_loss: f64,
    pub val_seen_loss: f64,
    /// Demonstration steps trained on, and their rate.
    pub steps: u64,
    pub steps_per_second: f64,
}

/// `train.json`: the run so far, enough to resume it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrainLog {
    pub agent: String,
    pub stage: String,
    pub dataset_sha256: String,
    pub seed: u64,
    pub epochs: Vec<EpochLog>,
    pub best_epoch: Option<u32>,
    pub best_val_seen_loss: Option<f64>,
    /// Why training ended: `patience`, `max_epochs` or `max_steps`; empty while it runs.
    pub stopped: String,
}

fn fail(what: impl std::fmt::Display) -> DatasetError {
    DatasetError::Runtime(what.to_string())
}

/// Trains as `plan` says, resuming from `plan.out` when a run there was cut short.
pub fn train(cfg: &Config, plan: &TrainPlan) -> Result<TrainLog, DatasetError> {
    if cfg.agent.kind != AgentKind::Hcm {
        return Err(DatasetError::BadInput(format!(
            "agent.kind = {:?}: only the HCM agent trains today (its low level and encoders); \
             the flat baselines and ablations come next",
            cfg.agent.kind
        )));
    }
    if cfg.train.batch_episodes != 1 {
        return Err(DatasetError::BadInput(format!(
            "train.batch_episodes = {}: only 1 episode per step is built",
            cfg.train.batch_episodes
        )));
    }
    let manifest = demos::open(&plan.demos, &plan.data)?;
    if manifest.width != FRAME_PX || manifest.height != FRAME_PX {
        return Err(DatasetError::BadInput(format!(
            "{}: frames of {}×{}; the small encoders take {FRAME_PX}×{FRAME_PX} (sensor.width, \
             sensor.height)",
            plan.demos.join("manifest.json").display(),
            manifest.width,
            manifest.height
        )));
    }
    let split = |name: &str| manifest.splits.iter().find(|s| s.split == name);
    let (Some(train_split), Some(val_split)) = (split("train"), split("val_seen")) else {
        return Err(DatasetError::BadInput(format!(
            "{}: needs both train and val_seen demonstrations",
            plan.demos.join("manifest.json").display()
        )));
    };
    std::fs::create_dir_all(&plan.out)
        .map_err(|e| fail(format!("{}: cannot create: {e}", plan.out.display())))?;

    let a = &cfg.agent;
    let dims = LowLevelDims {
        rgb: a.rgb_feature_dim as usize,
        depth: a.depth_feature_dim as usize,
        embedding: a.subgoal_embedding_dim as usize,
        hidden: a.low_hidden as usize,
        layers: a.low_layers as usize,
        v_max: cfg.robot.max_linear_mps as f32,
        w_max: cfg.robot.max_angular_radps as f32,
    };
    let t = &cfg.train;
    let settings = TrainSettings {
        learning_rate: t.learning_rate,
        weight_decay: t.weight_decay,
        stop_loss_weight: t.stop_loss_weight,
    };
    let mut trainer = LowLevelTrainer::new(dims, t.seed, settings).map_err(fail)?;
    let log_file = plan.out.join("train.json");
    let checkpoint = plan.out.join("checkpoint.safetensors");
    let mut log = match resume(&log_file, &manifest, t.seed)? {
        Some(log) if checkpoint.exists() => {
            trainer
                .load(&checkpoint)
                .map_err(|e| DatasetError::BadInput(format!("{}: {e}", checkpoint.display())))?;
            tracing::info!(
                "resuming after epoch {} from {}",
                log.epochs.len(),
                checkpoint.display()
            );
            log
        }
        _ => TrainLog {
            agent: "hcm".into(),
            stage: "low level and encoders".into(),
            dataset_sha256: manifest.dataset_sha256.clone(),
            seed: t.seed,
            epochs: Vec::new(),
            best_epoch: None,
            best_val_seen_loss: None,
            stopped: String::new(),
        },
    };
    let window = t.tbptt_steps as usize;
    let clock = MonotonicClock;
    let mut optimiser_steps = 0u64;
    while log.stopped.is_empty() {
        let epoch = log.epochs.len() as u32 + 1;
        if epoch > t.max_epochs {
            log.stopped = "max_epochs".into();
            break;
        }
        let began = clock.now_ns();
        let bar = crate::progress::bar(train_split.steps, "steps", &format!("epoch {epoch}"));
        let mut order = train_split.chunks.clone();
        let mut rng = ChaCha8Rng::seed_from_u64(t.seed ^ u64::from(epoch).wrapping_mul(0x9e37));
        order.shuffle(&mut rng);
        let (mut sum, mut windows, mut steps) = (0.0f64, 0u64, 0u64);
        'epoch: for name in &order {
            let chunk = demos::read_chunk(&plan.demos, name)?;
            let mut episodes: Vec<usize> = (0..chunk.episode_id.len()).collect();
            episodes.shuffle(&mut rng);
            for e in episodes {
                let mut carried: Carried = None;
                for batch in windows_of(&chunk, e, window) {
                    sum += f64::from(trainer.step(&batch, &mut carried).map_err(fail)?);
                    windows += 1;
                    steps += batch.steps as u64;
                    optimiser_steps += 1;
                    bar.inc(batch.steps as u64);
                    if plan.max_steps.is_some_and(|m| optimiser_steps >= m) {
                        log.stopped = "max_steps".into();
                        break 'epoch;
                    }
                }
            }
        }
        bar.finish_and_clear();
        let seconds = (clock.now_ns() - began) as f64 / 1e9;
        let val = validate(&trainer, &plan.demos, &val_split.chunks, window)?;
        let entry = EpochLog {
            epoch,
            train_loss: sum / windows.max(1) as f64,
            val_seen_loss: val,
            steps,
            steps_per_second: steps as f64 / seconds.max(1e-9),
        };
        tracing::info!(
            "epoch {epoch}: train loss {:.4}, val_seen loss {val:.4}, {:.0} steps/s",
            entry.train_loss,
            entry.steps_per_second
        );
        log.epochs.push(entry);
        save_atomically(&checkpoint, |p| trainer.save(p).map_err(fail))?;
        if log.best_val_seen_loss.is_none_or(|b| val < b) {
            log.best_val_seen_loss = Some(val);
            log.best_epoch = Some(epoch);
            export(&trainer, &plan.out, &cfg.agent)?;
        } else if log.best_epoch.is_some_and(|b| epoch - b >= t.patience) {
            log.stopped = "patience".into();
        }
        write_log(&log_file, &log)?;
        curve::draw(&log, &plan.out.join("loss.png")).map_err(fail)?;
    }
    write_log(&log_file, &log)?;
    Ok(log)
}

/// The log of an earlier run in `out` to carry on from, when it was made from these demos with
/// this seed.
fn resume(file: &Path, manifest: &Manifest, seed: u64) -> Result<Option<TrainLog>, DatasetError> {
    let Ok(text) = std::fs::read_to_string(file) else {
        return Ok(None);
    };
    let log: TrainLog = serde_json::from_str(&text)
        .map_err(|e| DatasetError::BadInput(format!("{}: {e}", file.display())))?;
    if log.dataset_sha256 != manifest.dataset_sha256 || log.seed != seed {
        return Err(DatasetError::BadInput(format!(
            "{}: a run on other demonstrations or another seed; give another --out",
            file.display()
        )));
    }
    Ok(match log.stopped.as_str() {
        // A smoke run's weights are no start for a real one.
        "max_steps" => None,
        // Cut short, or out of epochs that the config may now allow more of.
        "" | "max_epochs" => Some(TrainLog {
            stopped: String::new(),
            ..log
        }),
        // Finished: early stopping ended it.
        _ => Some(log),
    })
}

/// Episode `e` of `chunk` in windows of at most `window` steps.
fn windows_of(chunk: &Chunk, e: usize, window: usize) -> Vec<Batch> {
    let (from, to) = (chunk.offset[e] as usize, chunk.offset[e + 1] as usize);
    let (w, h) = (chunk.width, chunk.height);
    let px = w * h;
    (from..to)
        .step_by(window.max(1))
        .map(|a| {
            let b = (a + window).min(to);
            Batch {
                sequences: 1,
                steps: b - a,
                height: h,
                width: w,
                rgb: chunk.rgb[a * px * 3..b * px * 3].to_vec(),
                depth_mm: chunk.depth_mm[a * px..b * px].to_vec(),
                subgoal: chunk.subgoal[a..b].iter().map(|&g| u32::from(g)).collect(),
                action: chunk.action[a..b].to_vec(),
                stop: chunk.stop[a..b].iter().map(|&s| f32::from(s)).collect(),
            }
        })
        .collect()
}

/// Mean loss per window over the val_seen demonstrations.
fn validate(
    trainer: &LowLevelTrainer,
    dir: &Path,
    chunks: &[String],
    window: usize,
) -> Result<f64, DatasetError> {
    let (mut sum, mut n) = (0.0f64, 0u64);
    for name in chunks {
        let chunk = demos::read_chunk(dir, name)?;
        for e in 0..chunk.episode_id.len() {
            let mut carried: Carried = None;
            for batch in windows_of(&chunk, e, window) {
                sum += f64::from(trainer.evaluate(&batch, &mut carried).map_err(fail)?);
                n += 1;
            }
        }
    }
    Ok(sum / n.max(1) as f64)
}

/// The best weights so far: the low level in `rt`'s layout, and the encoders beside it.
fn export(
    trainer: &LowLevelTrainer,
    out: &Path,
    agent: &robovln_config::AgentConfig,
) -> Result<(), DatasetError> {
    let profile = format!("{:?}", agent.profile).to_lowercase();
    let low = trainer.export_low_level(&profile).map_err(fail)?;
    save_atomically(&out.join("low_level.safetensors"), |p| {
        low.write(p).map_err(fail)
    })?;
    let encoders = trainer.export_encoders().map_err(fail)?;
    save_atomically(&out.join("encoders.safetensors"), |p| {
        encoders.write(p).map_err(fail)
    })
}

/// Writes `path` through a temporary file beside it, so a crash never leaves half a file.
fn save_atomically(
    path: &Path,
    write: impl FnOnce(&Path) -> Result<(), DatasetError>,
) -> Result<(), DatasetError> {
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy())
        .unwrap_or_default();
    let tmp = path.with_file_name(format!(".{name}.partial"));
    write(&tmp)?;
    std::fs::rename(&tmp, path).map_err(|e| fail(format!("{}: cannot write: {e}", path.display())))
}

fn write_log(file: &Path, log: &TrainLog) -> Result<(), DatasetError> {
    let text = serde_json::to_string_pretty(log).map_err(fail)?;
    save_atomically(file, |p| {
        std::fs::write(p, text + "\n").map_err(|e| fail(format!("{}: {e}", p.display())))
    })
}

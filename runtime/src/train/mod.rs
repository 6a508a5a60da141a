//! `robovln train`: imitation learning on collected demonstrations, with progress bars, a
//! checkpoint every epoch (and resumption from the last one), early stopping on the val_seen
//! loss, a loss curve, and the best weights exported for the runtime.
//!
//! The HCM agent trains its encoders, high level and low level together by teacher forcing;
//! `hcm_novision` is the same without vision in the high level, `hcm_early_fusion` with one
//! block over the fused RGB-D grid. The flat agents (Seq2Seq, Progress Monitor, Cross-Modal
//! Attention, and `hcm_flat`) train as one network each.

mod curve;
pub mod frame_maps;
mod lanes;
mod mirror;
mod recipe;
mod schedule;

use std::path::{Path, PathBuf};
use std::sync::Arc;

use rand::seq::SliceRandom;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use robovln_config::{AgentKind, Config, RgbEncoder, TextEncoder};
use robovln_policy::model::encoders::{Frozen, FrozenRgb, GRID_SIDE};
use robovln_policy::model::flat::{FlatDims, FlatKind};
use robovln_policy::model::hcm::{Carried, HcmDims};
use robovln_policy::model::high_level::HighLevelDims;
use robovln_policy::model::low_level::LowLevelDims;
use robovln_policy::model::pretrained::minilm::{self, MiniLm};
use robovln_policy::model::pretrained::mobilenet::{self, MobileNetV2};
use robovln_policy::model::top_down::MapSpec;
use robovln_policy::model::trainer::{AgentDims, Losses, TrainSettings, Trainer};
use robovln_policy::rt::depth_scan::ScanSpec;
use robovln_policy::rt::weights::TensorFile;
use serde::{Deserialize, Serialize};

use crate::clock::{Clock, MonotonicClock};
use crate::dataset::DatasetError;
use crate::dataset::Split;
use crate::demos::{self, Manifest};
use crate::roles::{HIGH_LEVEL_FILE, LOW_LEVEL_FILE};
use lanes::{LaneSpec, Lanes, Tokens, split_tokens};
use mirror::Mirror;

/// Mixed into the seed of the stream that picks the mirrored episodes.
const MIRROR_SEED: u64 = 0x6d69_7272_6f72;

/// The frame size the small encoders take [pixels].
const FRAME_PX: u32 = robovln_policy::model::encoders::FRAME_PX as u32;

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
    /// A weights directory (an earlier run's `--out`, or `assets/small`) whose parameters a
    /// new run starts from, instead of the seeded initialisation.
    pub init: Option<PathBuf>,
}

/// One epoch, as `train.json` records it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EpochLog {
    pub epoch: u32,
    /// Mean loss per demonstration step, and its sub-goal, action and stop parts.
    pub train_loss: f64,
    pub val_seen_loss: f64,
    #[serde(default)]
    pub val_seen_parts: LossParts,
    /// Demonstration steps trained on, and their rate.
    pub steps: u64,
    pub steps_per_second: f64,
    /// The learning rate of its last optimiser step (`train.decay_epochs`); none in logs
    /// older than it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub final_learning_rate: Option<f64>,
    /// The settings it was trained under (dotted keys); empty in logs older than it.
    #[serde(default, skip_serializing_if = "recipe::Recipe::is_empty")]
    pub recipe: recipe::Recipe,
}

/// The parts of a loss, averaged over steps.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct LossParts {
    pub subgoal: f64,
    pub action: f64,
    pub stop: f64,
    /// The Progress Monitor's progress term; 0 for the other agents.
    #[serde(default)]
    pub progress: f64,
    /// The look-ahead term; 0 without a look-ahead head.
    #[serde(default)]
    pub lookahead: f64,
}

/// Sums of losses weighted by the steps they cover.
#[derive(Debug, Clone, Copy, Default)]
struct LossSum {
    total: f64,
    parts: LossParts,
    steps: f64,
}

impl LossSum {
    fn add(&mut self, l: &Losses, steps: f64) {
        self.total += f64::from(l.total) * steps;
        self.parts.subgoal += f64::from(l.subgoal) * steps;
        self.parts.action += f64::from(l.action) * steps;
        self.parts.stop += f64::from(l.stop) * steps;
        self.parts.progress += f64::from(l.progress) * steps;
        self.parts.lookahead += f64::from(l.lookahead) * steps;
        self.steps += steps;
    }

    fn mean(&self) -> (f64, LossParts) {
        let n = self.steps.max(1.0);
        let p = self.parts;
        (
            self.total / n,
            LossParts {
                subgoal: p.subgoal / n,
                action: p.action / n,
                stop: p.stop / n,
                progress: p.progress / n,
                lookahead: p.lookahead / n,
            },
        )
    }
}

/// `train.json`: the run so far, enough to resume it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrainLog {
    pub agent: String,
    pub stage: String,
    pub dataset_sha256: String,
    /// What drew the demonstrations' frames, as their manifest names it; empty for demos
    /// that predate the record. A run drawn by another renderer drives these weights on
    /// frames they were not taught on, and its report says so.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub demos_renderers: Vec<String>,
    pub seed: u64,
    pub epochs: Vec<EpochLog>,
    pub best_epoch: Option<u32>,
    pub best_val_seen_loss: Option<f64>,
    /// Why training ended: `patience`, `max_epochs` or `max_steps`; empty while it runs.
    pub stopped: String,
    /// The weights directory the run started from (`--init`); none for a seeded start.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub init: Option<PathBuf>,
    /// The name prefixes of the only parameters that learned (`train.trainable`); none, all.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub trainable: Vec<String>,
}

fn fail(what: impl std::fmt::Display) -> DatasetError {
    DatasetError::Runtime(what.to_string())
}

/// Training at `agent.reasoner_period` = n steps the high level on every n-th tick, so each
/// truncated-BPTT window must start on one, and only the hierarchical agents have a high
/// level whose answer the low level holds.
fn check_reasoner_period(cfg: &Config, dims: &AgentDims) -> Result<(), DatasetError> {
    let (n, window) = (cfg.agent.reasoner_period, cfg.train.tbptt_steps);
    if n <= 1 {
        return Ok(());
    }
    if !matches!(dims, AgentDims::Hcm(_)) {
        return Err(DatasetError::BadInput(format!(
            "agent.reasoner_period = {n}: {} trains answering every tick; training at a slower \
             reasoner is built for the hierarchical agents",
            cfg.agent.kind.name()
        )));
    }
    if !window.is_multiple_of(n) {
        let below = window - window % n;
        return Err(DatasetError::BadInput(format!(
            "agent.reasoner_period = {n} does not divide train.tbptt_steps = {window}, so a \
             window would start between the high level's answers; set train.tbptt_steps to a \
             multiple of {n}, such as {}",
            if below > 0 { below } else { n }
        )));
    }
    Ok(())
}

/// Trains as `plan` says, resuming from `plan.out` when a run there was cut short.
pub fn train(cfg: &Config, plan: &TrainPlan) -> Result<TrainLog, DatasetError> {
    // `agent.reasoner_period` = 0 trains at `--init`'s period, or at 1 from a seeded start.
    let mut cfg = cfg.clone();
    match &plan.init {
        Some(dir) => crate::roles::period::follow_weights_in(&mut cfg, dir)
            .map_err(|e| DatasetError::BadInput(format!("--init {}: {e}", dir.display())))?,
        None => cfg.agent.reasoner_period = cfg.agent.reasoner_period.max(1),
    }
    let cfg = &cfg;
    // An agent that does not train is refused before any demonstration is read (the
    // vocabulary's size does not matter here), as is a period it cannot train at.
    check_reasoner_period(cfg, &agent_dims(cfg, 2)?)?;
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
    if manifest.oracle_stop_radius_m != cfg.dataset.oracle_stop_radius_m {
        tracing::warn!(
            "{}: the stop phase is labelled within {} m of the goal, but \
             dataset.oracle_stop_radius_m is {} m; evaluate these weights at {} m, or their \
             sub-goal agreement counts against other labels",
            plan.demos.join("manifest.json").display(),
            manifest.oracle_stop_radius_m,
            cfg.dataset.oracle_stop_radius_m,
            manifest.oracle_stop_radius_m
        );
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

    let frozen = frozen_encoders(cfg)?;
    let max_tokens = cfg.agent.max_instruction_tokens as usize;
    let wordpiece = frozen.text.as_deref();
    let (train_tokens, vocabulary) =
        split_tokens(&plan.data, Split::Train, max_tokens, wordpiece, false)?;
    let (val_tokens, _) = split_tokens(&plan.data, Split::ValSeen, max_tokens, wordpiece, false)?;
    let mirror_tokens = if cfg.train.mirror_probability > 0.0 {
        split_tokens(&plan.data, Split::Train, max_tokens, wordpiece, true)?.0
    } else {
        Tokens::new()
    };
    let dims = agent_dims(cfg, vocabulary)?;
    let t = &cfg.train;
    let settings = TrainSettings {
        learning_rate: t.learning_rate,
        weight_decay: t.weight_decay,
        stop_loss_weight: t.stop_loss_weight,
        stop_positive_weight: t.stop_positive_weight,
        subgoal_weights: t.subgoal_weights,
        progress_loss_weight: t.progress_loss_weight,
        lookahead_loss_weight: t.lookahead_loss_weight,
        dropout: cfg.agent.dropout as f32,
        own_previous_subgoal: t
            .own_previous_subgoal
            .then_some(cfg.agent.stop_phase_probability as f32),
        low_level_own_subgoal: t
            .low_level_own_subgoal
            .then_some(cfg.agent.stop_phase_probability as f32),
        reasoner_period: cfg.agent.reasoner_period as usize,
    };
    if t.own_previous_subgoal
        && !(matches!(dims, AgentDims::Hcm(_)) && cfg.agent.feed_previous_subgoal)
    {
        return Err(DatasetError::BadInput(format!(
            "train.own_previous_subgoal feeds a hierarchical agent's high level its own previous \
             sub-goal; {} takes none (agent.feed_previous_subgoal = {})",
            cfg.agent.kind.name(),
            cfg.agent.feed_previous_subgoal
        )));
    }
    if t.low_level_own_subgoal && !matches!(dims, AgentDims::Hcm(_)) {
        return Err(DatasetError::BadInput(format!(
            "train.low_level_own_subgoal feeds a hierarchical agent's low level its high \
             level's own sub-goal; {} has no low level",
            cfg.agent.kind.name()
        )));
    }
    // Training picks its own sub-goals by the stop-phase probability alone; under either
    // of these rules the reasoner would pick others, and the run would learn from choices
    // driving never makes.
    let own = [
        ("train.own_previous_subgoal", t.own_previous_subgoal),
        ("train.low_level_own_subgoal", t.low_level_own_subgoal),
    ];
    let rules = [
        (
            "agent.earliest_stop_tick",
            cfg.agent.earliest_stop_tick > 0,
            cfg.agent.earliest_stop_tick.to_string(),
        ),
        (
            "agent.stop_phase_progress",
            cfg.agent.progress_head && cfg.agent.stop_phase_progress < 1.0,
            cfg.agent.stop_phase_progress.to_string(),
        ),
        (
            "agent.stop_phase_floor",
            cfg.agent.stop_phase_floor < 1.0,
            cfg.agent.stop_phase_floor.to_string(),
        ),
    ];
    if let (Some((own, _)), Some((rule, _, value))) = (
        own.iter().find(|(_, on)| *on),
        rules.iter().find(|(_, on, _)| *on),
    ) {
        return Err(DatasetError::BadInput(format!(
            "{own} = true picks the high level's own sub-goals by agent.stop_phase_probability \
             alone, and {rule} = {value} would make the reasoner pick others; train with {rule} \
             at its default and set it for evaluation only"
        )));
    }
    let mut trainer = Trainer::with_frozen(dims, t.seed, settings, &frozen).map_err(fail)?;
    trainer.set_threads(t.threads as usize).map_err(fail)?;
    let log_file = plan.out.join("train.json");
    let checkpoint = plan.out.join("checkpoint.safetensors");
    let earlier = match resume(&log_file, &manifest, t.seed, cfg.agent.kind.name())? {
        Some(log) if checkpoint.exists() => Some(log),
        _ => None,
    };
    if let (Some(log), Some(_)) = (&earlier, &plan.init)
        && log.init != plan.init
    {
        return Err(DatasetError::BadInput(format!(
            "{}: a run that did not start from --init {}; --init starts a new run, so give \
             another --out",
            log_file.display(),
            plan.init.as_deref().unwrap_or(Path::new("")).display()
        )));
    }
    if let Some(log) = &earlier
        && log.trainable != t.trainable
    {
        return Err(DatasetError::BadInput(format!(
            "{}: a run in which {:?} learned; train.trainable is {:?}, so give another --out",
            log_file.display(),
            log.trainable,
            t.trainable
        )));
    }
    // Before a checkpoint is loaded, so that the moments it keeps go to the parameters
    // that learn.
    if !t.trainable.is_empty() {
        let learning = trainer.train_only(&t.trainable).map_err(|e| {
            DatasetError::BadInput(format!("train.trainable = {:?}: {e}", t.trainable))
        })?;
        tracing::info!(
            "only {} of the parameters learn: {}",
            learning.len(),
            learning.join(", ")
        );
    }
    let mut log = match earlier {
        Some(mut log) => {
            // Demos grown by `collect --along` since may name a renderer the earlier epochs
            // did not see; the weights have now seen both.
            log.demos_renderers = crate::demos::renderers_of_both(
                std::mem::take(&mut log.demos_renderers),
                manifest.renderers.iter().cloned(),
            );
            let exact = trainer
                .load(&checkpoint)
                .map_err(|e| DatasetError::BadInput(format!("{}: {e}", checkpoint.display())))?;
            tracing::info!(
                "resuming after epoch {} from {}",
                log.epochs.len(),
                checkpoint.display()
            );
            if !exact {
                tracing::warn!(
                    "{}: written before checkpoints kept the optimiser's state: AdamW's moments \
                     start afresh and dropout draws anew, so the rest of the run will differ from \
                     an uninterrupted one's",
                    checkpoint.display()
                );
            }
            warn_of_changes(&log, cfg, &log_file);
            log
        }
        None => {
            if let Some(dir) = &plan.init {
                start_from(&mut trainer, dir, cfg)?;
                tracing::info!("starting from the weights in {}", dir.display());
            }
            new_log(cfg, &dims, &manifest, plan.init.clone())
        }
    };
    let window = t.tbptt_steps as usize;
    let rgb_maps = reads_cached_maps(cfg, &manifest, &plan.demos);
    let top_down = match &dims {
        AgentDims::Hcm(h) => h.high.top_down,
        AgentDims::Flat(_) => None,
    };
    let clock = MonotonicClock;
    let mut optimiser_steps = 0u64;
    while log.stopped.is_empty() {
        let epoch = log.epochs.len() as u32 + 1;
        if epoch > t.max_epochs {
            log.stopped = "max_epochs".into();
            break;
        }
        let began = clock.now_ns();
        let order = epoch_chunks(&train_split.chunks, t.epoch_chunks as usize, t.seed, epoch);
        let epoch_steps = train_split.steps_of(&order);
        let bar = crate::progress::bar(epoch_steps as u64, "steps", &format!("epoch {epoch}"));
        let mut rng = ChaCha8Rng::seed_from_u64(t.seed ^ u64::from(epoch).wrapping_mul(0x9e37));
        let mut shuffle = |v: &mut Vec<usize>| v.shuffle(&mut rng);
        let spec = LaneSpec {
            lanes: t.batch_episodes as usize,
            window,
            rgb_maps,
            top_down,
            period: cfg.agent.reasoner_period as usize,
        };
        // Its own stream, so that a run without mirroring draws the episode order it drew
        // before mirroring existed.
        let mut mirror_rng =
            ChaCha8Rng::seed_from_u64(t.seed ^ u64::from(epoch).wrapping_mul(0x9e37) ^ MIRROR_SEED);
        let mut pick = || mirror_rng.random_bool(t.mirror_probability);
        let mut stream = Lanes::new(&plan.demos, &order, spec, &train_tokens, &mut shuffle);
        if t.mirror_probability > 0.0 {
            stream = stream.mirrored(Mirror {
                tokens: &mirror_tokens,
                pick: &mut pick,
            })?;
        }
        let mut sum = LossSum::default();
        let mut carried = Carried::default();
        let mut rate = t.learning_rate;
        while let Some(batch) = stream.next_batch()? {
            let done = sum.steps / epoch_steps.max(1.0);
            rate =
                schedule::learning_rate(t.learning_rate, t.max_epochs, t.decay_epochs, epoch, done);
            trainer.set_learning_rate(rate);
            let steps = batch.valid.iter().sum::<f32>();
            sum.add(
                &trainer.step(&batch, &mut carried).map_err(fail)?,
                f64::from(steps),
            );
            optimiser_steps += 1;
            bar.inc(steps as u64);
            if plan.max_steps.is_some_and(|m| optimiser_steps >= m) {
                log.stopped = "max_steps".into();
                break;
            }
        }
        bar.finish_and_clear();
        let seconds = (clock.now_ns() - began) as f64 / 1e9;
        let (val, val_parts) = validate(
            &mut trainer,
            &plan.demos,
            val_split,
            t.val_chunks as usize,
            spec,
            &val_tokens,
        )?;
        let steps = sum.steps as u64;
        let entry = EpochLog {
            epoch,
            train_loss: sum.mean().0,
            val_seen_loss: val,
            val_seen_parts: val_parts,
            steps,
            steps_per_second: steps as f64 / seconds.max(1e-9),
            final_learning_rate: Some(rate),
            recipe: recipe::of(cfg),
        };
        tracing::info!(
            "epoch {epoch}: train loss {:.4}, val_seen loss {val:.4} (sub-goal {:.4}, action \
             {:.4}, stop {:.4}, progress {:.4}, look-ahead {:.4}), {:.0} steps/s, learning \
             rate {rate:.3e} at its end",
            entry.train_loss,
            val_parts.subgoal,
            val_parts.action,
            val_parts.stop,
            val_parts.progress,
            val_parts.lookahead,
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

/// Warns of each setting a resume changes from the last epoch's, so that a lower learning
/// rate meant as a schedule is on record and one given by mistake is seen.
fn warn_of_changes(log: &TrainLog, cfg: &Config, file: &Path) {
    let Some(last) = log.epochs.last() else {
        return;
    };
    let now = recipe::of(cfg);
    for (key, before, after) in recipe::changes(&last.recipe, &now) {
        tracing::warn!(
            "{}: epoch {} trained with {key} = {before}; the epochs from here train with \
             {key} = {after}",
            file.display(),
            last.epoch
        );
    }
    // Raising the target is what a resume is for, so it is no warning; but a reader of the
    // log should see where the run now stops.
    let key = "train.max_epochs";
    if let (Some(before), Some(after)) = (last.recipe.get(key), now.get(key))
        && before != after
    {
        tracing::info!(
            "{}: resumed after epoch {}, which ran to {key} = {before}; it now runs to {after}",
            file.display(),
            last.epoch
        );
    }
}

/// The log of a run that starts now, from `init` when given.
fn new_log(cfg: &Config, dims: &AgentDims, manifest: &Manifest, init: Option<PathBuf>) -> TrainLog {
    TrainLog {
        agent: cfg.agent.kind.name().into(),
        stage: match dims {
            AgentDims::Hcm(_) => "encoders, high level and low level",
            AgentDims::Flat(_) => "the whole flat agent",
        }
        .into(),
        dataset_sha256: manifest.dataset_sha256.clone(),
        demos_renderers: manifest.renderers.clone(),
        seed: cfg.train.seed,
        epochs: Vec::new(),
        best_epoch: None,
        best_val_seen_loss: None,
        stopped: String::new(),
        init,
        trainable: cfg.train.trainable.clone(),
    }
}

/// Sets the trainer's parameters to those of the weights in `dir`, which must be this agent's,
/// of this profile, and of its sizes.
fn start_from(trainer: &mut Trainer, dir: &Path, cfg: &Config) -> Result<(), DatasetError> {
    let mut files = Vec::new();
    for name in [HIGH_LEVEL_FILE, LOW_LEVEL_FILE] {
        let path = dir.join(name);
        // A flat agent has no low level.
        if name == LOW_LEVEL_FILE && !path.exists() {
            continue;
        }
        let file = TensorFile::read(&path)
            .map_err(|e| DatasetError::BadInput(format!("--init {}: {e}", dir.display())))?;
        files.push(file);
    }
    if let Some(why) = crate::roles::weights_mismatch(&files[0], cfg) {
        return Err(DatasetError::BadInput(format!(
            "{}: {why}",
            dir.join(HIGH_LEVEL_FILE).display()
        )));
    }
    let refs: Vec<&TensorFile> = files.iter().collect();
    let seeded = trainer
        .start_from(&refs)
        .map_err(|e| DatasetError::BadInput(format!("--init {}: {e}", dir.display())))?;
    if !seeded.is_empty() {
        tracing::info!(
            "{} has no {}; they start from the seeded draw",
            dir.display(),
            seeded.join(", ")
        );
    }
    Ok(())
}

/// The log of an earlier run in `out` to carry on from, when it was made from these demos with
/// this seed, for this agent.
fn resume(
    file: &Path,
    manifest: &Manifest,
    seed: u64,
    agent: &str,
) -> Result<Option<TrainLog>, DatasetError> {
    let Ok(text) = std::fs::read_to_string(file) else {
        return Ok(None);
    };
    let log: TrainLog = serde_json::from_str(&text)
        .map_err(|e| DatasetError::BadInput(format!("{}: {e}", file.display())))?;
    if log.agent != agent {
        return Err(DatasetError::BadInput(format!(
            "{}: a run of the {} agent, not {agent}; give another --out",
            file.display(),
            log.agent
        )));
    }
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

/// The agent `cfg` names and its sizes over a vocabulary of `vocabulary` words; an agent
/// that does not train is bad input.
fn agent_dims(cfg: &Config, vocabulary: usize) -> Result<AgentDims, DatasetError> {
    check_encoders(cfg)?;
    check_agent_options(cfg)?;
    agent_dims_checked(cfg, hcm_dims(cfg, vocabulary))
}

/// Refuses options of the agent `cfg` names that it has not, or that need another.
fn check_agent_options(cfg: &Config) -> Result<(), DatasetError> {
    let kind = cfg.agent.kind;
    if cfg.agent.progress_head && kind.is_flat() {
        return Err(DatasetError::BadInput(format!(
            "agent.progress_head = true: a head on a hierarchical high level, which {} has not \
             (pm has its own)",
            kind.name()
        )));
    }
    if cfg.agent.lookahead_head && kind.is_flat() {
        return Err(DatasetError::BadInput(format!(
            "agent.lookahead_head = true: a head on a hierarchical high level, which {} has not",
            kind.name()
        )));
    }
    if cfg.agent.instruction_attention && kind.is_flat() && kind != AgentKind::HcmFlat {
        return Err(DatasetError::BadInput(format!(
            "agent.instruction_attention = true: the HCM high level's attention over the \
             instruction, which {} has not (it has its own instruction encoder)",
            kind.name()
        )));
    }
    if cfg.agent.top_down_map && (kind.is_flat() || kind == AgentKind::HcmNovision) {
        return Err(DatasetError::BadInput(format!(
            "agent.top_down_map = true: a memory the HCM high level attends to beside the \
             frames, which {} has not",
            kind.name()
        )));
    }
    if cfg.agent.top_down_floor_colour && !cfg.agent.top_down_map {
        return Err(DatasetError::BadInput(
            "agent.top_down_floor_colour = true: the floor's colour in the top-down memory, \
             which needs agent.top_down_map = true"
                .into(),
        ));
    }
    if cfg.agent.attention_match && (kind.is_flat() || kind == AgentKind::HcmNovision) {
        return Err(DatasetError::BadInput(format!(
            "agent.attention_match = true: how well the HCM high level's words matched the \
             frames they attended to, which {} has not",
            kind.name()
        )));
    }
    if cfg.agent.depth_scan_bins > 0 && (kind.is_flat() || kind == AgentKind::HcmNovision) {
        return Err(DatasetError::BadInput(format!(
            "agent.depth_scan_bins = {}: a range scan for the HCM's low level, which {} has not",
            cfg.agent.depth_scan_bins,
            kind.name()
        )));
    }
    if cfg.agent.goal_query && (kind.is_flat() || kind == AgentKind::HcmNovision) {
        return Err(DatasetError::BadInput(format!(
            "agent.goal_query = true: a query of the HCM high level's own over the words' \
             contexts, which {} has not",
            kind.name()
        )));
    }
    if cfg.agent.goal_query && !cfg.agent.instruction_attention {
        return Err(DatasetError::BadInput(
            "agent.goal_query = true: a second pooling beside the LSTM state's attention over \
             the instruction, which needs agent.instruction_attention = true"
                .into(),
        ));
    }
    if cfg.agent.odometry && kind.is_flat() {
        return Err(DatasetError::BadInput(format!(
            "agent.odometry = true: an input of a hierarchical high level, which {} has not",
            kind.name()
        )));
    }
    Ok(())
}

/// The agent `dims` of `cfg` in full, once its options have passed [`check_agent_options`].
fn agent_dims_checked(cfg: &Config, hcm: HcmDims) -> Result<AgentDims, DatasetError> {
    let kind = cfg.agent.kind;
    let flat = |kind| {
        AgentDims::Flat(FlatDims {
            kind,
            high: hcm.high,
            v_max: hcm.low.v_max,
            w_max: hcm.low.w_max,
            feeds_previous_command: cfg.agent.feed_previous_command,
        })
    };
    Ok(match kind {
        AgentKind::Hcm => AgentDims::Hcm(hcm),
        AgentKind::HcmNovision => AgentDims::Hcm(HcmDims {
            high: HighLevelDims {
                vision: false,
                ..hcm.high
            },
            ..hcm
        }),
        AgentKind::HcmEarlyFusion => AgentDims::Hcm(HcmDims {
            high: HighLevelDims {
                early_fusion: true,
                ..hcm.high
            },
            ..hcm
        }),
        AgentKind::Seq2seq => flat(FlatKind::Seq2Seq),
        AgentKind::Pm => flat(FlatKind::ProgressMonitor),
        AgentKind::Cma => flat(FlatKind::CrossModal),
        AgentKind::HcmFlat => flat(FlatKind::HcmFlat),
        AgentKind::Expert | AgentKind::Random => {
            return Err(DatasetError::BadInput(format!(
                "agent.kind = {}: has nothing to learn",
                kind.name()
            )));
        }
    })
}

/// Refuses encoder settings no agent honours, so that a run never quietly uses others in
/// their place: the pretrained encoders for a flat agent (only the HCM agents take them), and
/// a depth input or a grid other than the small encoders' fixed 64² and 4×4.
pub fn check_encoders(cfg: &Config) -> Result<(), DatasetError> {
    let a = &cfg.agent;
    let refuse = |why: String| Err(DatasetError::BadInput(why));
    if a.kind.is_flat() {
        if a.rgb_encoder == RgbEncoder::MobilenetV2 {
            return refuse(format!(
                "agent.rgb_encoder = mobilenet_v2: only the HCM agents take it, not {}",
                a.kind.name()
            ));
        }
        if a.text_encoder == TextEncoder::Minilm {
            return refuse(format!(
                "agent.text_encoder = minilm: only the HCM agents take it, not {}",
                a.kind.name()
            ));
        }
    }
    if a.depth_input_px != FRAME_PX {
        return refuse(format!(
            "agent.depth_input_px = {}: the depth encoder takes {FRAME_PX}² frames",
            a.depth_input_px
        ));
    }
    if a.visual_grid as usize != GRID_SIDE {
        return refuse(format!(
            "agent.visual_grid = {}: the encoders pool to {GRID_SIDE}×{GRID_SIDE}",
            a.visual_grid
        ));
    }
    Ok(())
}

/// Frozen MobileNetV2 when `agent.rgb_encoder` asks for it, as [`frozen_encoders`].
pub fn frozen_rgb(cfg: &Config) -> Result<Option<FrozenRgb>, DatasetError> {
    let a = &cfg.agent;
    match a.rgb_encoder {
        RgbEncoder::Cnn => Ok(None),
        RgbEncoder::MobilenetV2 => {
            let dir = cfg.run.assets_dir.join(mobilenet::DIR);
            let net = MobileNetV2::load(&dir).map_err(|e| {
                DatasetError::BadInput(format!("agent.rgb_encoder = mobilenet_v2: {e}"))
            })?;
            Ok(Some(FrozenRgb {
                net: Arc::new(net),
                input_px: a.rgb_input_px as usize,
            }))
        }
    }
}

/// Whether training reads the RGB feature maps the demos cache instead of running frozen
/// MobileNetV2 on every frame: when the config asks for it at the input size they were
/// cached at.
fn reads_cached_maps(cfg: &Config, manifest: &Manifest, demos: &Path) -> bool {
    let Some(cached) = &manifest.rgb_features else {
        return false;
    };
    let a = &cfg.agent;
    if a.rgb_encoder != RgbEncoder::MobilenetV2 {
        return false;
    }
    let wanted = frame_maps::describe(a.rgb_input_px);
    if *cached != wanted {
        tracing::info!(
            "{} caches {} maps of {}² frames, not of {}²: running MobileNetV2 on every frame",
            demos.display(),
            cached.encoder,
            cached.input_px,
            a.rgb_input_px
        );
        return false;
    }
    tracing::info!(
        "reading MobileNetV2's feature maps cached in {}",
        demos.display()
    );
    true
}

/// The frozen encoders `agent.rgb_encoder` and `agent.text_encoder` ask for, from the assets
/// directory (MobileNetV2 at `agent.rgb_input_px`); a missing asset is bad input that names
/// `robovln assets fetch`.
pub fn frozen_encoders(cfg: &Config) -> Result<Frozen, DatasetError> {
    let a = &cfg.agent;
    let assets = &cfg.run.assets_dir;
    let rgb = frozen_rgb(cfg)?;
    let text = match a.text_encoder {
        TextEncoder::Learned => None,
        TextEncoder::Minilm => {
            let m = MiniLm::load(&assets.join(minilm::DIR))
                .map_err(|e| DatasetError::BadInput(format!("agent.text_encoder = minilm: {e}")))?;
            Some(Arc::new(m))
        }
    };
    Ok(Frozen { rgb, text })
}

/// The sizes of the HCM agent `cfg` describes, over a vocabulary of `vocabulary` words.
fn hcm_dims(cfg: &Config, vocabulary: usize) -> HcmDims {
    let a = &cfg.agent;
    HcmDims {
        high: HighLevelDims {
            vocabulary,
            d_model: a.d_model as usize,
            heads: a.heads as usize,
            ff: a.ff_dim as usize,
            hidden: a.high_hidden as usize,
            rgb: a.rgb_feature_dim as usize,
            depth: a.depth_feature_dim as usize,
            embedding: a.subgoal_embedding_dim as usize,
            vision: true,
            early_fusion: false,
            feeds_previous: a.feed_previous_subgoal,
            pretrained_rgb: a.rgb_encoder == RgbEncoder::MobilenetV2,
            pretrained_text: a.text_encoder == TextEncoder::Minilm,
            progress_head: a.progress_head,
            lookahead_head: a.lookahead_head,
            instruction_attention: a.instruction_attention,
            odometry: a.odometry,
            top_down: a.top_down_map.then_some(MapSpec {
                hfov_deg: cfg.sensor.hfov_deg,
                height_m: cfg.robot.camera_height_m,
                floor_colour: a.top_down_floor_colour,
            }),
            attention_match: a.attention_match,
            goal_query: a.goal_query,
            depth_scan: (a.depth_scan_bins > 0).then_some(ScanSpec {
                bins: a.depth_scan_bins as usize,
                hfov_deg: cfg.sensor.hfov_deg,
                camera_height_m: cfg.robot.camera_height_m,
                top_m: cfg.robot.height_m,
            }),
        },
        low: LowLevelDims {
            rgb: a.rgb_feature_dim as usize,
            depth: a.depth_feature_dim as usize,
            depth_scan_bins: a.depth_scan_bins as usize,
            embedding: a.subgoal_embedding_dim as usize,
            hidden: a.low_hidden as usize,
            layers: a.low_layers as usize,
            v_max: cfg.robot.max_linear_mps as f32,
            w_max: cfg.robot.max_angular_radps as f32,
        },
    }
}

/// The chunks epoch `epoch` (from 1) trains on: `per_epoch` of them (all when 0) from an
/// endless run of passes over `chunks`, each pass shuffled by its own seed, so any epoch's
/// share is known without replaying the ones before it (as resuming needs).
fn epoch_chunks(chunks: &[String], per_epoch: usize, seed: u64, epoch: u32) -> Vec<String> {
    let total = chunks.len();
    if total == 0 {
        return Vec::new();
    }
    let per_epoch = if per_epoch == 0 { total } else { per_epoch };
    let pass = |p: usize| -> Vec<String> {
        let mut order = chunks.to_vec();
        let mut rng = ChaCha8Rng::seed_from_u64(seed ^ (p as u64 + 1).wrapping_mul(0x9e37_79b9));
        order.shuffle(&mut rng);
        order
    };
    let first = (epoch as usize - 1) * per_epoch;
    let mut out = Vec::with_capacity(per_epoch);
    let mut current: Option<(usize, Vec<String>)> = None;
    for k in first..first + per_epoch {
        let p = k / total;
        if current.as_ref().is_none_or(|(q, _)| *q != p) {
            current = Some((p, pass(p)));
        }
        if let Some((_, order)) = &current {
            out.push(order[k % total].clone());
        }
    }
    out
}

/// Mean loss per step over the val_seen demonstrations, in file order.
fn validate(
    trainer: &mut Trainer,
    dir: &Path,
    split: &demos::SplitDemos,
    chunks: usize,
    spec: LaneSpec,
    tokens: &Tokens,
) -> Result<(f64, LossParts), DatasetError> {
    let mut keep = |_: &mut Vec<usize>| {};
    let n = match chunks {
        0 => split.chunks.len(),
        n => n.min(split.chunks.len()),
    };
    let mut stream = Lanes::new(dir, &split.chunks[..n], spec, tokens, &mut keep);
    let bar = crate::progress::bar(
        split.steps_of(&split.chunks[..n]) as u64,
        "steps",
        "val_seen",
    );
    let mut sum = LossSum::default();
    let mut carried = Carried::default();
    while let Some(batch) = stream.next_batch()? {
        let steps = batch.valid.iter().sum::<f32>();
        sum.add(
            &trainer.evaluate(&batch, &mut carried).map_err(fail)?,
            f64::from(steps),
        );
        bar.inc(steps as u64);
    }
    bar.finish_and_clear();
    Ok(sum.mean())
}

/// The best weights so far: the high level with its encoders for the reasoner, and the low
/// level in `rt`'s layout for the controller.
fn export(
    trainer: &Trainer,
    out: &Path,
    agent: &robovln_config::AgentConfig,
) -> Result<(), DatasetError> {
    let profile = agent.profile.name();
    if let Some(low) = trainer.export_low_level(profile).map_err(fail)? {
        save_atomically(&out.join(LOW_LEVEL_FILE), |p| low.write(p).map_err(fail))?;
    }
    let high = trainer
        .export_high_level(agent.kind.name(), profile)
        .map_err(fail)?;
    save_atomically(&out.join(HIGH_LEVEL_FILE), |p| high.write(p).map_err(fail))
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

#[cfg(test)]
mod tests {
    use super::epoch_chunks;

    #[test]
    fn short_epochs_cover_each_chunk_once_a_pass_and_repeat_for_a_seed() {
        let chunks: Vec<String> = (0..10).map(|k| format!("train-{k:04}")).collect();
        let pass: Vec<String> = (1..=5)
            .flat_map(|e| epoch_chunks(&chunks, 4, 7, e))
            .collect();
        assert_eq!(pass.len(), 20);
        for p in [&pass[..10], &pass[10..]] {
            let mut seen = p.to_vec();
            seen.sort();
            assert_eq!(seen, chunks, "each pass has every chunk once");
        }
        assert_ne!(pass[..10], pass[10..], "each pass has its own order");
        assert_eq!(epoch_chunks(&chunks, 4, 7, 3), pass[8..12]);
        assert_eq!(
            epoch_chunks(&chunks, 0, 7, 1).len(),
            10,
            "0 is a whole pass"
        );
    }
}

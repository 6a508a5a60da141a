//! Training a learned agent by teacher forcing on expert demonstrations: the HCM agent
//! (encoders, high level, low level together) or a flat one. Cross-entropy on the oracle's
//! sub-goals (for agents that choose them), MSE on the normalised (v, ω) plus weighted binary
//! cross-entropy on stop, MSE on the share of the episode done (the Progress Monitor), AdamW.
//! Windows of several episodes ("lanes") train side by side, each lane's LSTM states carried
//! from its previous window with the gradients cut (truncated backpropagation through time).
//! Every parameter and every dropout mask is drawn from one seeded generator, so a run is
//! repeatable on one thread; a checkpoint keeps that generator's place and the optimiser's
//! moments, so a run resumed from one is the same run. The low level exports to `rt`'s
//! safetensors layout; the high level and encoders to the reasoner's file.

use std::collections::BTreeMap;

use candle_core::backprop::GradStore;
use candle_core::{D, DType, Device, Tensor, Var};
use candle_nn::{ParamsAdamW, VarBuilder, VarMap};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::adamw::{AdamW, set_stored};
use super::attention::Dropout;
use super::encoders::{Frozen, RgbEncoder};
use super::flat::{Flat, FlatDims, write_flat_metadata};
use super::hcm::{
    Carried, Hcm, HcmDims, REASONER_PERIOD_KEY, RGB_INPUT_PX_KEY, WindowInputs, WindowOutputs,
    is_answered, is_reasoner_parameter, rgb_tensor, write_high_metadata,
};
use super::high_level::PROGRESS_HEAD;
use super::lookahead::LOOKAHEAD;
use super::odometry::ODOMETRY;
use super::shares::shares;
use super::top_down::MAP_CELLS;
use crate::feature_maps::FeatureMaps;
use crate::rt::depth_scan::{self, ScanSpec};
use crate::rt::weights::TensorFile;

/// A window of `B` lanes of `T` steps of `H × W` frames. Lanes whose episode ends early are
/// padded, and `valid` marks the real steps.
#[derive(Debug, Clone)]
pub struct Batch {
    pub lanes: usize,
    pub steps: usize,
    pub height: usize,
    pub width: usize,
    /// `[B·T·H·W·3]` bytes.
    pub rgb: Vec<u8>,
    /// `[B·T·H·W]` millimetres.
    pub depth_mm: Vec<u16>,
    /// Frozen MobileNetV2's feature maps of `rgb`, cached at collection (padding zero); `None`
    /// has the RGB encoder compute what it needs from `rgb`.
    pub rgb_maps: Option<FeatureMaps>,
    /// `[B·L]` instruction tokens, 0-padded, and `L`.
    pub tokens: Vec<u32>,
    pub token_len: usize,
    /// `[B·T]` the oracle's sub-goal and the one before it (4 before the first step).
    pub subgoal: Vec<u32>,
    pub previous_subgoal: Vec<u32>,
    /// `[B·T]` the expert (v, ω) and the one before it (zero before the first step)
    /// [m/s, rad/s].
    pub action: Vec<[f32; 2]>,
    pub previous_action: Vec<[f32; 2]>,
    /// `[B·T]` the robot's motion since its episode's start ([`super::odometry`]).
    pub odometry: Vec<[f32; ODOMETRY]>,
    /// `[B·T·MAP_CELLS·C]` the top-down memory around the robot, `C` its
    /// [`super::top_down::MapSpec::channels`],
    /// ([`super::top_down`]) at each step the high level answers (zeros between), for a high
    /// level that reads one; empty otherwise.
    pub map: Vec<f32>,
    /// `[B·T]` 1 on the declared stop.
    pub stop: Vec<f32>,
    /// `[B·T]` the share of its episode done at the step, 0 at the first and 1 at the last.
    pub progress: Vec<f32>,
    /// `[B·T]` where the expert is a little later ([`super::lookahead`]), a target for a
    /// high level with a look-ahead head.
    pub lookahead: Vec<[f32; LOOKAHEAD]>,
    /// `[B·T]` 1 on a real step, 0 on padding.
    pub valid: Vec<f32>,
    /// `[B·T]` 1 on a real step the expert drove, whose (v, ω), stop, progress and look-ahead
    /// are targets; 0 where a learned agent drove (only its sub-goal is a target) and on padding.
    pub expert: Vec<f32>,
    /// `[B]` the lane starts an episode here: its carried state is zeroed.
    pub starts: Vec<bool>,
}

/// How the trainer learns.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrainSettings {
    /// AdamW learning rate and decoupled weight decay.
    pub learning_rate: f64,
    pub weight_decay: f64,
    /// Weight of the stop term beside the (v, ω) regression.
    pub stop_loss_weight: f64,
    /// Weight of the stopping steps inside the stop term.
    pub stop_positive_weight: f64,
    /// Weight of each sub-goal's steps in the sub-goal cross-entropy (a weighted mean).
    pub subgoal_weights: [f64; 4],
    /// Weight of the Progress Monitor's progress term.
    pub progress_loss_weight: f64,
    /// Weight of the look-ahead term (a high level with a look-ahead head).
    pub lookahead_loss_weight: f64,
    /// Dropout in the high level's cross-modal blocks.
    pub dropout: f32,
    /// An HCM high level that takes its previous sub-goal is fed its own previous choice,
    /// picked with this stop-phase threshold, not the oracle's (scheduled sampling, all the
    /// way): taught with the oracle's, it learns to copy it.
    pub own_previous_subgoal: Option<f32>,
    /// An HCM low level is fed its high level's own choice, picked with this stop-phase
    /// threshold, not the oracle's sub-goal: what the controller feeds it when the agent
    /// drives.
    pub low_level_own_subgoal: Option<f32>,
    /// An HCM high level answers one step in this many, as the reasoner does at
    /// `agent.reasoner_period`; only its answers are taught, and the low level holds them.
    /// Windows must start on an answered step. Flat agents train at 1 only.
    pub reasoner_period: usize,
}

/// The parts of a window's loss.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Losses {
    pub subgoal: f32,
    pub action: f32,
    pub stop: f32,
    pub progress: f32,
    pub lookahead: f32,
    pub total: f32,
}

impl Losses {
    /// Each part added to `other`'s: a window's from its shares'.
    fn plus(self, other: &Losses) -> Losses {
        Losses {
            subgoal: self.subgoal + other.subgoal,
            action: self.action + other.action,
            stop: self.stop + other.stop,
            progress: self.progress + other.progress,
            lookahead: self.lookahead + other.lookahead,
            total: self.total + other.total,
        }
    }
}

/// Steps that count toward a term of the loss.
struct Mask {
    /// 1 on a step that counts, 0 elsewhere.
    weights: Tensor,
    /// How many count (at least 1, so a term nothing counts toward is 0).
    count: f64,
}

/// How many steps of a whole window count toward a term (at least 1): the denominator of the
/// term's mean, the window's even for a share of its lanes ([`super::shares`]).
fn count(mask: &[f32]) -> f64 {
    f64::from(mask.iter().sum::<f32>().max(1.0))
}

/// A window's denominators ([`count`]) of the sub-goal term and of the expert's terms.
#[derive(Debug, Clone, Copy)]
struct Counts {
    subgoal: f64,
    expert: f64,
}

impl Mask {
    fn new(
        mask: &[f32],
        count: f64,
        shape: (usize, usize, usize),
        device: &Device,
    ) -> candle_core::Result<Self> {
        Ok(Self {
            weights: Tensor::from_slice(mask, shape, device)?,
            count,
        })
    }

    /// The mean of `x` over the steps that count.
    fn mean(&self, x: &Tensor) -> candle_core::Result<Tensor> {
        x.broadcast_mul(&self.weights)?.sum_all()? / self.count
    }
}

/// Which agent a trainer trains, and its sizes.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum AgentDims {
    Hcm(HcmDims),
    Flat(FlatDims),
}

impl From<HcmDims> for AgentDims {
    fn from(d: HcmDims) -> Self {
        Self::Hcm(d)
    }
}

impl From<FlatDims> for AgentDims {
    fn from(d: FlatDims) -> Self {
        Self::Flat(d)
    }
}

#[derive(Debug)]
enum Model {
    Hcm(Box<Hcm>),
    Flat(Box<Flat>),
}

impl Model {
    fn forward_window(
        &self,
        x: &WindowInputs<'_>,
        carried: &Carried,
        dropout: &mut Dropout<'_>,
    ) -> candle_core::Result<(WindowOutputs, Carried)> {
        match self {
            Self::Hcm(m) => m.forward_window(x, carried, dropout),
            Self::Flat(m) => m.forward_window(x, carried, dropout),
        }
    }

    fn limits(&self) -> [f32; 2] {
        match self {
            Self::Hcm(m) => m.low.limits(),
            Self::Flat(m) => m.limits(),
        }
    }
}

/// The metadata key, in a checkpoint, of how many words the dropout generator has drawn.
const DROPOUT_DRAWS_KEY: &str = "dropout_draws";

/// The agent and its optimiser.
pub struct Trainer {
    dims: AgentDims,
    varmap: VarMap,
    model: Model,
    optimiser: AdamW,
    settings: TrainSettings,
    rng: ChaCha8Rng,
    device: Device,
    /// A pool of one thread per share of a window's lanes ([`Trainer::set_threads`]); empty
    /// where the calling thread computes the whole window.
    pools: Vec<rayon::ThreadPool>,
}

impl std::fmt::Debug for Trainer {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Trainer").field("dims", &self.dims).finish()
    }
}

impl Trainer {
    /// Fresh parameters drawn from `seed`, and AdamW as `settings` say.
    pub fn new(
        dims: impl Into<AgentDims>,
        seed: u64,
        settings: TrainSettings,
    ) -> candle_core::Result<Self> {
        Self::with_frozen(dims, seed, settings, &Frozen::default())
    }

    /// As [`Trainer::new`], an HCM agent whose high level reads pretrained encoders taking
    /// them from `frozen`; they are not trained.
    pub fn with_frozen(
        dims: impl Into<AgentDims>,
        seed: u64,
        settings: TrainSettings,
        frozen: &Frozen,
    ) -> candle_core::Result<Self> {
        let dims = dims.into();
        let device = Device::Cpu;
        let varmap = VarMap::new();
        let vb = VarBuilder::from_varmap(&varmap, DType::F32, &device);
        let model = match dims {
            AgentDims::Hcm(d) => Model::Hcm(Box::new(Hcm::new(d, frozen, vb, &device)?)),
            AgentDims::Flat(_) if settings.reasoner_period > 1 => {
                return Err(candle_core::Error::Msg(format!(
                    "a flat agent trains answering every tick, not one in {}",
                    settings.reasoner_period
                )));
            }
            AgentDims::Flat(d) => Model::Flat(Box::new(Flat::new(d, vb)?)),
        };
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        seeded_init(&varmap, &mut rng)?;
        let optimiser = optimiser_for(sorted(&varmap), &settings)?;
        Ok(Self {
            dims,
            varmap,
            model,
            optimiser,
            settings,
            rng,
            device,
            pools: Vec::new(),
        })
    }

    /// Computes each window on `threads` threads from here on, each the loss and gradient of
    /// a share of its lanes ([`super::shares`]); a window of fewer lanes takes fewer. A run is
    /// repeatable for a seed and a thread count. On one thread (the default) the caller's
    /// thread computes the whole window, as it did before shares existed, to the bit.
    pub fn set_threads(&mut self, threads: usize) -> candle_core::Result<()> {
        self.pools = if threads <= 1 {
            Vec::new()
        } else {
            (0..threads)
                .map(|k| {
                    // One thread each, so that an operation candle spreads over its pool stays
                    // on its share's thread instead of queueing behind the other shares'.
                    rayon::ThreadPoolBuilder::new()
                        .num_threads(1)
                        .thread_name(move |_| format!("train-share-{k}"))
                        .build()
                        .map_err(|e| candle_core::Error::Msg(format!("a training thread: {e}")))
                })
                .collect::<candle_core::Result<_>>()?
        };
        Ok(())
    }

    /// The HCM agent being trained; `None` for a flat one.
    pub fn hcm(&self) -> Option<&Hcm> {
        match &self.model {
            Model::Hcm(m) => Some(m),
            Model::Flat(_) => None,
        }
    }

    /// The flat agent being trained; `None` for the HCM agent.
    pub fn flat(&self) -> Option<&Flat> {
        match &self.model {
            Model::Flat(m) => Some(m),
            Model::Hcm(_) => None,
        }
    }

    /// The agent's outputs on `batch` from a zero state, without dropout.
    pub fn predict(&mut self, batch: &Batch) -> candle_core::Result<WindowOutputs> {
        let pass = Pass {
            dims: &self.dims,
            model: &self.model,
            settings: &self.settings,
            device: &self.device,
        };
        pass.forward(batch, &mut Carried::default(), &mut Dropout::off())
    }

    /// The losses of `batch` following `carried`, which becomes the state after it, and when
    /// `learn` (with dropout) their gradients: one store, or one per share of the lanes.
    fn run(
        &mut self,
        batch: &Batch,
        carried: &mut Carried,
        learn: bool,
    ) -> candle_core::Result<(Losses, Vec<GradStore>)> {
        let pass = Pass {
            dims: &self.dims,
            model: &self.model,
            settings: &self.settings,
            device: &self.device,
        };
        let counts = pass.counts(batch);
        let ranges = shares(batch.lanes, self.pools.len());
        if ranges.len() == 1 {
            let mut dropout = Dropout {
                rate: self.settings.dropout,
                rng: learn.then_some(&mut self.rng),
            };
            let (loss, losses) = pass.loss(batch, carried, &mut dropout, counts)?;
            let grads = if learn {
                vec![loss.backward()?]
            } else {
                Vec::new()
            };
            return Ok((losses, grads));
        }
        // Each share draws its dropout masks from a generator seeded from the run's, in share
        // order, so that the run's generator alone says where a run has got to.
        let mut jobs = Vec::with_capacity(ranges.len());
        for r in &ranges {
            let rng = learn.then(|| ChaCha8Rng::seed_from_u64(self.rng.random::<u64>()));
            jobs.push((batch.lanes_range(r), carried.lanes_range(r)?, rng));
        }
        let pass = &pass;
        let results = std::thread::scope(|s| {
            let running: Vec<_> = jobs
                .into_iter()
                .zip(&self.pools)
                .map(|((batch, carried, rng), pool)| {
                    s.spawn(move || {
                        pool.install(|| pass.share(&batch, carried, rng, counts, learn))
                    })
                })
                .collect();
            running
                .into_iter()
                .map(|h| {
                    h.join().unwrap_or_else(|_| {
                        Err(candle_core::Error::Msg("a training thread panicked".into()))
                    })
                })
                .collect::<candle_core::Result<Vec<_>>>()
        })?;
        let mut losses = Losses::default();
        let mut grads = Vec::with_capacity(results.len());
        let mut states = Vec::with_capacity(results.len());
        for (l, g, c) in results {
            losses = losses.plus(&l);
            grads.extend(g);
            states.push(c);
        }
        *carried = Carried::joined(&states)?;
        Ok((losses, grads))
    }

    /// One optimiser step on `batch` following `carried`; returns its losses before the step.
    pub fn step(&mut self, batch: &Batch, carried: &mut Carried) -> candle_core::Result<Losses> {
        let (losses, grads) = self.run(batch, carried, true)?;
        self.optimiser.step_summed(&grads)?;
        Ok(losses)
    }

    /// The optimiser's learning rate from the next step on, for a schedule over the run;
    /// `settings.learning_rate` until this is called.
    pub fn set_learning_rate(&mut self, rate: f64) {
        self.optimiser.set_learning_rate(rate);
    }

    /// The losses of `batch` without learning from it (and without dropout).
    pub fn evaluate(
        &mut self,
        batch: &Batch,
        carried: &mut Carried,
    ) -> candle_core::Result<Losses> {
        Ok(self.run(batch, carried, false)?.0)
    }

    /// Every parameter as a safetensors checkpoint, with the optimiser's moments and where
    /// the dropout draws have got to, so that [`Trainer::load`] goes on exactly from here.
    pub fn save(&self, path: &std::path::Path) -> candle_core::Result<()> {
        let mut file = self.export(|_| true)?;
        self.optimiser.write_state(&mut file)?;
        file.metadata.insert(
            DROPOUT_DRAWS_KEY.to_owned(),
            self.rng.get_word_pos().to_string(),
        );
        file.write(path)
            .map_err(|e| candle_core::Error::Msg(e.to_string()))
    }

    /// Takes the parameters of a checkpoint [`Trainer::save`] wrote, and the optimiser's
    /// moments and the dropout draws' place, so that the run goes on as if never stopped.
    /// `false` where the checkpoint has only parameters (written before the rest was kept):
    /// the moments then start afresh and the draws where a new run's would.
    pub fn load(&mut self, path: &std::path::Path) -> candle_core::Result<bool> {
        let msg = |e: crate::rt::weights::WeightsError| candle_core::Error::Msg(e.to_string());
        let file = TensorFile::read(path).map_err(msg)?;
        let mut found = Vec::new();
        for (name, var) in sorted(&self.varmap) {
            found.push((
                var.clone(),
                file.get_shaped(&name, var.dims()).map_err(msg)?,
            ));
        }
        let draws = match file.metadata.get(DROPOUT_DRAWS_KEY) {
            Some(d) => Some(d.parse::<u128>().map_err(|e| {
                candle_core::Error::Msg(format!("{DROPOUT_DRAWS_KEY} = {d:?} is not a count: {e}"))
            })?),
            None => None,
        };
        let exact = self.optimiser.read_state(&file)?;
        if exact != draws.is_some() {
            return Err(candle_core::Error::Msg(format!(
                "has {} of the optimiser's state and the dropout draws' place; a checkpoint \
                 has both or neither",
                if exact { "the first" } else { "the second" }
            )));
        }
        for (var, t) in found {
            set_stored(&var, t)?;
        }
        if let Some(d) = draws {
            self.rng.set_word_pos(d);
        }
        Ok(exact)
    }

    /// Takes every parameter from `files`, weights [`Trainer::export_high_level`] and
    /// [`Trainer::export_low_level`] wrote, so that a new run starts from trained weights.
    /// A head added on top of such weights (the high level's progress head) keeps its seeded
    /// draw; the names of those parameters are returned. Fails, naming the parameter, when
    /// any other is missing from all of them or one has another shape.
    pub fn start_from(&mut self, files: &[&TensorFile]) -> candle_core::Result<Vec<String>> {
        let added = format!("high.{PROGRESS_HEAD}.");
        let mut seeded = Vec::new();
        for (name, var) in sorted(&self.varmap) {
            let Some(t) = files.iter().find_map(|f| f.tensors.get(&name)) else {
                if name.starts_with(&added) {
                    seeded.push(name);
                    continue;
                }
                return Err(candle_core::Error::Msg(format!(
                    "has no parameter {name}, which this agent has"
                )));
            };
            if t.shape.as_slice() != var.dims() {
                return Err(candle_core::Error::Msg(format!(
                    "parameter {name} is {:?}; this agent's is {:?}",
                    t.shape,
                    var.dims()
                )));
            }
            set_stored(&var, t)?;
        }
        Ok(seeded)
    }

    /// Only the parameters whose names start with one of `prefixes` learn from here on (all,
    /// when none is given), for instance a head fitted on top of frozen trained weights; the
    /// optimiser's moments start afresh. Gives the names that learn, and fails naming a
    /// prefix that no parameter has.
    pub fn train_only(&mut self, prefixes: &[String]) -> candle_core::Result<Vec<String>> {
        let all = sorted(&self.varmap);
        if let Some(p) = prefixes
            .iter()
            .find(|p| !all.iter().any(|(name, _)| name.starts_with(p.as_str())))
        {
            return Err(candle_core::Error::Msg(format!(
                "no parameter of this agent is named {p}…"
            )));
        }
        let learning: Vec<(String, Var)> = all
            .into_iter()
            .filter(|(name, _)| {
                prefixes.is_empty() || prefixes.iter().any(|p| name.starts_with(p.as_str()))
            })
            .collect();
        let names = learning.iter().map(|(name, _)| name.clone()).collect();
        self.optimiser = optimiser_for(learning, &self.settings)?;
        Ok(names)
    }

    /// What the reasoner loads: the HCM agent's encoders and high level, named `agent`, or
    /// the whole of a flat agent.
    pub fn export_high_level(&self, agent: &str, profile: &str) -> candle_core::Result<TensorFile> {
        let mut file = match &self.dims {
            AgentDims::Hcm(d) => {
                let mut file = self.export(is_reasoner_parameter)?;
                write_high_metadata(&mut file, &d.high);
                if let Model::Hcm(m) = &self.model
                    && let RgbEncoder::Frozen { net, .. } = &m.encoder.rgb
                {
                    file.metadata
                        .insert(RGB_INPUT_PX_KEY.into(), net.input_px.to_string());
                }
                file.metadata.insert("agent".into(), agent.to_owned());
                file.metadata.insert(
                    REASONER_PERIOD_KEY.into(),
                    self.settings.reasoner_period.max(1).to_string(),
                );
                file
            }
            AgentDims::Flat(d) => {
                let mut file = self.export(|_| true)?;
                write_flat_metadata(&mut file, d);
                file
            }
        };
        file.metadata.insert("profile".into(), profile.to_owned());
        Ok(file)
    }

    /// The HCM low level in `rt`'s layout, with its metadata; `None` for a flat agent.
    pub fn export_low_level(&self, profile: &str) -> candle_core::Result<Option<TensorFile>> {
        let AgentDims::Hcm(dims) = &self.dims else {
            return Ok(None);
        };
        let mut file = self.export(|name| !is_reasoner_parameter(name))?;
        let d = &dims.low;
        for (k, v) in [
            ("profile", profile.to_owned()),
            ("v_max", d.v_max.to_string()),
            ("w_max", d.w_max.to_string()),
            ("rgb_features", d.rgb.to_string()),
            ("depth_features", d.depth.to_string()),
        ] {
            file.metadata.insert(k.to_owned(), v);
        }
        if d.depth_scan_bins > 0 {
            file.metadata.insert(
                crate::rt::low_level::DEPTH_SCAN_BINS_KEY.to_owned(),
                d.depth_scan_bins.to_string(),
            );
        }
        Ok(Some(file))
    }

    fn export(&self, keep: impl Fn(&str) -> bool) -> candle_core::Result<TensorFile> {
        let mut file = TensorFile::default();
        for (name, var) in sorted(&self.varmap) {
            if keep(&name) {
                let t = var.as_tensor();
                file.insert(&name, t.dims(), t.flatten_all()?.to_vec1::<f32>()?);
            }
        }
        Ok(file)
    }
}

/// `[B·T, S]` the range scan of each of `batch`'s depth frames, as the reasoner measures it.
fn depth_scans(spec: &ScanSpec, batch: &Batch, d: &Device) -> candle_core::Result<Tensor> {
    let px = batch.height * batch.width;
    let frames = batch.lanes * batch.steps;
    let mut scans = vec![0.0f32; frames * spec.bins];
    for (k, out) in scans.chunks_exact_mut(spec.bins).enumerate() {
        let depth = &batch.depth_mm[k * px..(k + 1) * px];
        let metres = |i: usize| f32::from(depth[i]) / 1000.0;
        depth_scan::scan(spec, metres, batch.height, batch.width, out);
    }
    Tensor::from_vec(scans, (frames, spec.bins), d)
}

/// What a window's pass reads of a trainer: the agent and how it learns, not the optimiser
/// or the dropout generator, so that shares of a window's lanes can run it side by side.
struct Pass<'a> {
    dims: &'a AgentDims,
    model: &'a Model,
    settings: &'a TrainSettings,
    device: &'a Device,
}

impl Pass<'_> {
    /// The outputs on `batch` following `carried`, which becomes the state after it.
    fn forward(
        &self,
        batch: &Batch,
        carried: &mut Carried,
        dropout: &mut Dropout<'_>,
    ) -> candle_core::Result<WindowOutputs> {
        let (b, t, h, w) = (batch.lanes, batch.steps, batch.height, batch.width);
        let n = b * t;
        let d = self.device;
        let rgb = rgb_tensor(&batch.rgb, n, h, w, d)?;
        let depth: Vec<f32> = batch
            .depth_mm
            .iter()
            .map(|&mm| f32::from(mm) / 1000.0 / super::hcm::DEPTH_SCALE_M)
            .collect();
        let depth = Tensor::from_vec(depth, (n, 1, h, w), d)?;
        let [v_max, w_max] = self.model.limits();
        let norm = |a: &[[f32; 2]]| -> Vec<f32> {
            a.iter()
                .flat_map(|a| [a[0] / v_max, a[1] / w_max])
                .collect()
        };
        let tokens = Tensor::from_slice(&batch.tokens, (b, batch.token_len), d)?;
        let subgoal = Tensor::from_slice(&batch.subgoal, (b, t), d)?;
        let previous_subgoal = Tensor::from_slice(&batch.previous_subgoal, (b, t), d)?;
        let previous_action = Tensor::from_vec(norm(&batch.previous_action), (b, t, 2), d)?;
        let odometry = Tensor::from_vec(
            batch.odometry.iter().flatten().copied().collect(),
            (b, t, ODOMETRY),
            d,
        )?;
        // Shaped by the model's own memory, so a batch built for another one fails here.
        let map = match self.dims {
            AgentDims::Hcm(h) if !batch.map.is_empty() => h
                .high
                .top_down
                .map(|spec| Tensor::from_slice(&batch.map, (n, MAP_CELLS, spec.channels()), d))
                .transpose()?,
            _ => None,
        };
        let scan = match self.dims {
            AgentDims::Hcm(h) => h
                .high
                .depth_scan
                .map(|spec| depth_scans(&spec, batch, d))
                .transpose()?,
            _ => None,
        };
        let keep: Vec<f32> = batch.starts.iter().map(|&s| f32::from(!s)).collect();
        let keep = Tensor::from_vec(keep, (b, 1), d)?;
        let start = carried.for_next(&keep)?;
        let rgb_map = batch.rgb_maps.as_ref().map(|m| m.tensor(d)).transpose()?;
        if let Some(m) = &rgb_map
            && m.dim(0)? != n
        {
            return Err(candle_core::Error::Msg(format!(
                "{} cached feature maps for a window of {n} steps",
                m.dim(0)?
            )));
        }
        let inputs = WindowInputs {
            rgb: &rgb,
            depth: &depth,
            rgb_map: rgb_map.as_ref(),
            depth_scan: scan.as_ref(),
            tokens: &tokens,
            subgoal: &subgoal,
            previous_subgoal: &previous_subgoal,
            previous_action: &previous_action,
            odometry: Some(&odometry),
            map: map.as_ref(),
            own_previous: self.settings.own_previous_subgoal,
            low_level_own: self.settings.low_level_own_subgoal,
            period: self.settings.reasoner_period,
        };
        let (out, last) = self.model.forward_window(&inputs, &start, dropout)?;
        *carried = last;
        Ok(out)
    }

    /// The weight of each step of `batch` in the sub-goal term: only the steps the high level
    /// answers are its own (the rest hold them), each weighted by its sub-goal's weight.
    fn subgoal_mask(&self, batch: &Batch) -> Vec<f32> {
        let (t, period) = (batch.steps, self.settings.reasoner_period);
        batch
            .subgoal
            .iter()
            .zip(&batch.valid)
            .enumerate()
            .map(|(i, (&g, &v))| {
                // A label past the four fails the loss's gather.
                let w = self.settings.subgoal_weights.get(g as usize).copied();
                let answered = is_answered(i % t, period);
                f32::from(answered) * v * w.unwrap_or(1.0) as f32
            })
            .collect()
    }

    /// The denominators of `batch`'s loss terms.
    fn counts(&self, batch: &Batch) -> Counts {
        Counts {
            subgoal: count(&self.subgoal_mask(batch)),
            expert: count(&batch.expert),
        }
    }

    /// The loss of `batch` following `carried`, which becomes the state after it, each term
    /// averaged over `counts` of steps.
    fn loss(
        &self,
        batch: &Batch,
        carried: &mut Carried,
        dropout: &mut Dropout<'_>,
        counts: Counts,
    ) -> candle_core::Result<(Tensor, Losses)> {
        let out = self.forward(batch, carried, dropout)?;
        let (b, t, d) = (batch.lanes, batch.steps, self.device);
        let [v_max, w_max] = self.model.limits();
        let norm = |a: &[[f32; 2]]| -> Vec<f32> {
            a.iter()
                .flat_map(|a| [a[0] / v_max, a[1] / w_max])
                .collect()
        };
        let subgoal = Tensor::from_slice(&batch.subgoal, (b, t), d)?;
        // The low level's terms count only where the expert drove.
        let expert = Mask::new(&batch.expert, counts.expert, (b, t, 1), d)?;
        let zero = Tensor::zeros((), DType::F32, d)?;
        // Cross-entropy on the oracle's sub-goal, each step weighted by its sub-goal's weight.
        let subgoal_loss = match &out.logits {
            Some(logits) => {
                let log_p = candle_nn::ops::log_softmax(logits, D::Minus1)?;
                let picked = log_p.gather(&subgoal.unsqueeze(2)?, 2)?;
                let weights = self.subgoal_mask(batch);
                Mask::new(&weights, counts.subgoal, (b, t, 1), d)?.mean(&picked.neg()?)?
            }
            None => zero.clone(),
        };
        // MSE on the normalised (v, ω), averaged over both.
        let target = Tensor::from_vec(norm(&batch.action), (b, t, 2), d)?;
        let action_loss = (expert.mean(&(&out.action - &target)?.sqr()?)? / 2.0)?;
        // BCE with logits, the positives weighted by w: with softplus in its stable form
        // sp(z) = max(z, 0) + log(1 + e^−|z|), it is (1 − y + w·y)·sp(z) − w·y·z.
        let w = self.settings.stop_positive_weight;
        let y = Tensor::from_slice(&batch.stop, (b, t, 1), d)?;
        let z = &out.stop;
        let softplus = (z.relu()? + (z.abs()?.neg()?.exp()? + 1.0)?.log()?)?;
        let bce = ((softplus * y.affine(w - 1.0, 1.0)?)? - (z * y.affine(w, 0.0)?)?)?;
        let stop_loss = expert.mean(&bce)?;
        let progress_loss = match &out.progress {
            Some(p) => {
                let target = Tensor::from_slice(&batch.progress, (b, t, 1), d)?;
                expert.mean(&(p - target)?.sqr()?)?
            }
            None => zero.clone(),
        };
        // MSE on where the expert will be, averaged over the values.
        let lookahead_loss = match &out.lookahead {
            Some(l) => {
                if batch.lookahead.len() != b * t {
                    return Err(candle_core::Error::Msg(
                        "a high level with a look-ahead head was given no look-ahead targets"
                            .into(),
                    ));
                }
                let flat: Vec<f32> = batch.lookahead.iter().flatten().copied().collect();
                let target = Tensor::from_vec(flat, (b, t, LOOKAHEAD), d)?;
                (expert.mean(&(l - target)?.sqr()?)? / LOOKAHEAD as f64)?
            }
            None => zero,
        };
        let total = ((((&subgoal_loss + &action_loss)?
            + stop_loss.affine(self.settings.stop_loss_weight, 0.0)?)?
            + progress_loss.affine(self.settings.progress_loss_weight, 0.0)?)?
            + lookahead_loss.affine(self.settings.lookahead_loss_weight, 0.0)?)?;
        let losses = Losses {
            subgoal: subgoal_loss.to_scalar::<f32>()?,
            action: action_loss.to_scalar::<f32>()?,
            stop: stop_loss.to_scalar::<f32>()?,
            progress: progress_loss.to_scalar::<f32>()?,
            lookahead: lookahead_loss.to_scalar::<f32>()?,
            total: total.to_scalar::<f32>()?,
        };
        Ok((total, losses))
    }

    /// One share's part of a window: its losses (over the whole window's `counts`), their
    /// gradient when `learn`, and its lanes' state after it.
    fn share(
        &self,
        batch: &Batch,
        mut carried: Carried,
        mut rng: Option<ChaCha8Rng>,
        counts: Counts,
        learn: bool,
    ) -> candle_core::Result<(Losses, Option<GradStore>, Carried)> {
        let mut dropout = Dropout {
            rate: self.settings.dropout,
            rng: rng.as_mut(),
        };
        let (loss, losses) = self.loss(batch, &mut carried, &mut dropout, counts)?;
        let grads = if learn { Some(loss.backward()?) } else { None };
        Ok((losses, grads, carried))
    }
}

/// AdamW over `vars` at the settings' learning rate and weight decay.
fn optimiser_for(vars: Vec<(String, Var)>, settings: &TrainSettings) -> candle_core::Result<AdamW> {
    AdamW::new(
        vars,
        ParamsAdamW {
            lr: settings.learning_rate,
            weight_decay: settings.weight_decay,
            ..ParamsAdamW::default()
        },
    )
}

fn sorted(varmap: &VarMap) -> Vec<(String, Var)> {
    let data = varmap.data().lock().map(|m| m.clone()).unwrap_or_default();
    let map: BTreeMap<String, Var> = data.into_iter().collect();
    map.into_iter().collect()
}

/// Draws every parameter, in name order, uniformly within ±1/√fan-in (PyTorch's default for
/// linear and LSTM layers); LayerNorm weights start at one and their biases at zero.
fn seeded_init(varmap: &VarMap, rng: &mut ChaCha8Rng) -> candle_core::Result<()> {
    for (name, var) in sorted(varmap) {
        let dims = var.dims().to_vec();
        let values: Vec<f32> = if name.contains(".norm_") {
            let one = f32::from(name.ends_with(".weight"));
            vec![one; var.elem_count()]
        } else {
            let fan_in: usize = match dims.len() {
                0 | 1 => dims.first().copied().unwrap_or(1),
                _ => dims[1..].iter().product(),
            };
            let bound = 1.0 / (fan_in.max(1) as f32).sqrt();
            (0..var.elem_count())
                .map(|_| rng.random_range(-bound..bound))
                .collect()
        };
        var.set(&Tensor::from_vec(values, dims.as_slice(), var.device())?)?;
    }
    Ok(())
}

#[cfg(test)]
pub(crate) mod tests {
    #![allow(clippy::unwrap_used)]

    use super::*;
    use crate::model::high_level::{Frames, HighLevelDims};
    use crate::model::low_level::{CandleLowLevel, CandleState, LowLevelDims};
    use crate::rt::low_level::LowLevelPolicy;

    pub(crate) const DIMS: HcmDims = HcmDims {
        high: HighLevelDims {
            vocabulary: 10,
            d_model: 8,
            heads: 2,
            ff: 16,
            hidden: 12,
            rgb: 16,
            depth: 8,
            embedding: 4,
            vision: true,
            early_fusion: false,
            feeds_previous: true,
            pretrained_rgb: false,
            pretrained_text: false,
            progress_head: false,
            lookahead_head: false,
            instruction_attention: false,
            odometry: false,
            top_down: None,
            attention_match: false,
            goal_query: false,
            depth_scan: None,
        },
        low: LowLevelDims {
            rgb: 16,
            depth: 8,
            depth_scan_bins: 0,
            embedding: 4,
            hidden: 12,
            layers: 1,
            v_max: 0.5,
            w_max: 1.0,
        },
    };

    pub(crate) const SETTINGS: TrainSettings = TrainSettings {
        learning_rate: 3e-3,
        weight_decay: 0.01,
        stop_loss_weight: 1.0,
        stop_positive_weight: 1.0,
        subgoal_weights: [1.0; 4],
        progress_loss_weight: 0.5,
        lookahead_loss_weight: 1.0,
        dropout: 0.1,
        own_previous_subgoal: None,
        low_level_own_subgoal: None,
        reasoner_period: 1,
    };

    /// `data` cut to its first lane, which is not padded.
    pub(crate) fn first_lane(data: Batch) -> Batch {
        data.lanes_range(&(0..1))
    }

    /// Step `k` of lane 0 of `data` as the reasoner takes it: RGB bytes and depth in metres.
    pub(crate) fn frame(data: &Batch, k: usize) -> (&[u8], Vec<f32>) {
        let px = data.height * data.width;
        let depth = data.depth_mm[k * px..(k + 1) * px]
            .iter()
            .map(|&mm| f32::from(mm) / 1000.0)
            .collect();
        (&data.rgb[k * px * 3..(k + 1) * px * 3], depth)
    }

    /// The pose at step `k` of every lane of [`batch`]: a curve, so odometry varies.
    pub(crate) fn pose(k: usize) -> [f64; 3] {
        let k = k as f64;
        [1.0 + 0.05 * k, -2.0 + 0.02 * k * k, 0.3 + 0.1 * k]
    }

    /// `reasoner`'s decisions over lane 0 of `data`, as one episode from its start.
    pub(crate) fn drive(
        reasoner: &mut crate::model::hcm::HcmReasoner,
        data: &Batch,
    ) -> Vec<crate::model::hcm::Decision> {
        reasoner.start_episode(&data.tokens).unwrap();
        (0..data.steps)
            .map(|k| {
                let (rgb, depth) = frame(data, k);
                reasoner
                    .observe(k as u64, pose(k), rgb, &depth, 64, 64)
                    .unwrap()
            })
            .collect()
    }

    /// What [`trains_and_drives_as_trained`] gives: the exported file, the reasoner read from
    /// it, the lane it drove, and the window's probabilities `[T·4]` on that lane.
    pub(crate) struct Driven {
        pub file: TensorFile,
        pub reasoner: crate::model::hcm::HcmReasoner,
        pub lane: Batch,
        pub trained: Vec<f32>,
    }

    /// Trains an agent of `dims`, whose high level feeds back nothing a teacher-forced window
    /// would not see, 30 steps on [`batch`]; checks that its sub-goal loss falls and that its
    /// exported reasoner, driven over the first lane step by step, gives the window's
    /// probabilities within 1e-5.
    pub(crate) fn trains_and_drives_as_trained(dims: HcmDims) -> Driven {
        trains_and_drives_on(dims, batch(3))
    }

    /// As [`trains_and_drives_as_trained`], on `data`.
    pub(crate) fn trains_and_drives_on(dims: HcmDims, data: Batch) -> Driven {
        let mut trainer = Trainer::new(dims, 7, SETTINGS).unwrap();
        let losses: Vec<_> = (0..30)
            .map(|_| {
                trainer
                    .step(&data, &mut Carried::default())
                    .unwrap()
                    .subgoal
            })
            .collect();
        assert!(losses[29] < 0.95 * losses[0], "{losses:?}");
        let mut lane = first_lane(data);
        lane.starts = vec![true];
        let logits = trainer.predict(&lane).unwrap().logits.unwrap();
        let trained = candle_nn::ops::softmax_last_dim(&logits)
            .unwrap()
            .flatten_all()
            .unwrap()
            .to_vec1::<f32>()
            .unwrap();
        let file = trainer.export_high_level("hcm", "test").unwrap();
        let mut reasoner =
            crate::model::hcm::HcmReasoner::from_file(&file, &Frozen::default()).unwrap();
        for (k, decision) in drive(&mut reasoner, &lane).iter().enumerate() {
            for (i, p) in decision.probabilities.iter().enumerate() {
                assert!((trained[4 * k + i] - p).abs() < 1e-5, "step {k}");
            }
        }
        Driven {
            file,
            reasoner,
            lane,
            trained,
        }
    }

    /// The high level of an untrained agent of `dims`, as exported: what weights trained
    /// without a feature look like, beside a run trained with it.
    pub(crate) fn untrained_high_level(dims: HcmDims) -> TensorFile {
        Trainer::new(dims, 7, SETTINGS)
            .unwrap()
            .export_high_level("hcm", "test")
            .unwrap()
    }

    /// The LSTM's input width of a high level's file.
    pub(crate) fn high_lstm_inputs(file: &TensorFile) -> usize {
        file.tensors["high.lstm.weight_ih_l0"].shape[1]
    }

    /// Frames that tell the sub-goal: brighter for turning, so a policy can learn it. Lane 1
    /// ends two steps early and is padded.
    pub(crate) fn batch(seed: u64) -> Batch {
        let (b, t, h, w) = (2, 6, 64, 64);
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let subgoal: Vec<u32> = (0..b * t).map(|_| rng.random_range(0..4)).collect();
        let mut rgb = Vec::with_capacity(b * t * h * w * 3);
        for &g in &subgoal {
            rgb.extend((0..h * w * 3).map(|_| (g as u8) * 60 + rng.random_range(0..20u8)));
        }
        let action: Vec<[f32; 2]> = subgoal
            .iter()
            .map(|&g| match g {
                0 => [0.4, 0.0],
                1 => [0.1, 0.8],
                2 => [0.1, -0.8],
                _ => [0.0, 0.0],
            })
            .collect();
        let shift = |k: usize| !k.is_multiple_of(t);
        let previous_subgoal = (0..b * t)
            .map(|k| if shift(k) { subgoal[k - 1] } else { 4 })
            .collect();
        let previous_action = (0..b * t)
            .map(|k| if shift(k) { action[k - 1] } else { [0.0; 2] })
            .collect();
        let valid: Vec<f32> = (0..b * t)
            .map(|k| f32::from(k < t || k % t < t - 2))
            .collect();
        Batch {
            lanes: b,
            steps: t,
            height: h,
            width: w,
            rgb,
            depth_mm: (0..b * t * h * w)
                .map(|_| rng.random_range(0..5000))
                .collect(),
            rgb_maps: None,
            tokens: vec![2, 3, 4, 0, 5, 6, 7, 8],
            token_len: 4,
            subgoal,
            previous_subgoal,
            action,
            previous_action,
            odometry: (0..b * t)
                .map(|i| crate::model::odometry::odometry(pose(0), pose(i % t), (i % t) as u64))
                .collect(),
            map: Vec::new(),
            stop: (0..b * t).map(|i| f32::from(i % t == t - 1)).collect(),
            progress: (0..b * t)
                .map(|i| (i % t) as f32 / (t - 1) as f32)
                .collect(),
            lookahead: (0..b * t)
                .map(|i| crate::model::lookahead::lookahead_along(i % t, t - 1, pose))
                .collect(),
            expert: valid.clone(),
            valid,
            starts: vec![true, true],
        }
    }

    #[test]
    fn the_loss_falls_and_one_seed_gives_one_run() {
        let data = batch(1);
        let run = || {
            let mut trainer = Trainer::new(DIMS, 7, SETTINGS).unwrap();
            (0..15)
                .map(|_| trainer.step(&data, &mut Carried::default()).unwrap())
                .collect::<Vec<_>>()
        };
        let losses = run();
        assert!(losses[14].total < 0.8 * losses[0].total, "{losses:?}");
        assert!(losses[14].subgoal < losses[0].subgoal, "{losses:?}");
        assert_eq!(losses, run(), "the same seed trains the same way");
    }

    /// Three steps on `data` from seed 7 on `threads` threads, the last two carrying the
    /// lanes' state on from the window before: the losses of each and after the last.
    fn three_steps(settings: TrainSettings, threads: usize, data: &Batch) -> Vec<Losses> {
        let mut trainer = Trainer::new(DIMS, 7, settings).unwrap();
        trainer.set_threads(threads).unwrap();
        let mut carried = Carried::default();
        let mut on = data.clone();
        let mut losses = Vec::new();
        for _ in 0..3 {
            losses.push(trainer.step(&on, &mut carried).unwrap());
            on.starts = vec![false; on.lanes];
        }
        losses.push(trainer.evaluate(&on, &mut carried).unwrap());
        losses
    }

    #[test]
    fn on_two_threads_a_window_trains_as_on_one_and_repeatably() {
        let data = batch(1);
        // Without dropout the shares draw nothing, so only the sums' rounding can part them.
        let plain = TrainSettings {
            dropout: 0.0,
            ..SETTINGS
        };
        let (one, two) = (three_steps(plain, 1, &data), three_steps(plain, 2, &data));
        for (a, b) in one.iter().zip(&two) {
            for (x, y) in [
                (a.total, b.total),
                (a.subgoal, b.subgoal),
                (a.action, b.action),
                (a.stop, b.stop),
                (a.progress, b.progress),
            ] {
                assert!((x - y).abs() <= 1e-5 * x.abs().max(1.0), "{one:?}\n{two:?}");
            }
        }
        assert_ne!(one[0].total, one[3].total, "the steps learned something");
        // With dropout each share draws its own masks, the same ones each run.
        assert_eq!(
            three_steps(SETTINGS, 2, &data),
            three_steps(SETTINGS, 2, &data)
        );
        assert_eq!(
            three_steps(SETTINGS, 1, &data),
            three_steps(SETTINGS, 1, &data)
        );
    }

    #[test]
    fn a_step_at_a_learning_rate_of_zero_learns_nothing() {
        let data = batch(1);
        let mut trainer = Trainer::new(DIMS, 7, SETTINGS).unwrap();
        let before = trainer.evaluate(&data, &mut Carried::default()).unwrap();
        trainer.set_learning_rate(0.0);
        trainer.step(&data, &mut Carried::default()).unwrap();
        assert_eq!(
            trainer.evaluate(&data, &mut Carried::default()).unwrap(),
            before
        );
        trainer.set_learning_rate(SETTINGS.learning_rate);
        trainer.step(&data, &mut Carried::default()).unwrap();
        let after = trainer.evaluate(&data, &mut Carried::default()).unwrap();
        assert!(after.total < before.total, "{before:?} then {after:?}");
    }

    #[test]
    fn padded_steps_do_not_count() {
        let mut trainer = Trainer::new(DIMS, 2, SETTINGS).unwrap();
        let a = batch(3);
        let mut b = a.clone();
        // Change what the padded steps of lane 1 ask for: the loss must not move.
        let t = b.steps;
        for k in [2 * t - 2, 2 * t - 1] {
            b.action[k] = [0.5, -1.0];
            b.subgoal[k] = 3 - b.subgoal[k];
            b.stop[k] = 1.0 - b.stop[k];
        }
        let la = trainer.evaluate(&a, &mut Carried::default()).unwrap();
        let lb = trainer.evaluate(&b, &mut Carried::default()).unwrap();
        assert_eq!(la, lb);
    }

    #[test]
    fn where_a_learned_agent_drove_only_the_sub_goal_is_taught() {
        let mut trainer = Trainer::new(DIMS, 2, SETTINGS).unwrap();
        let mut a = batch(3);
        // Lane 0's first three steps were the agent's.
        for k in 0..3 {
            a.expert[k] = 0.0;
        }
        let mut b = a.clone();
        for k in 0..3 {
            b.action[k] = [0.9, 0.9];
            b.stop[k] = 1.0 - b.stop[k];
            b.progress[k] = 1.0 - b.progress[k];
        }
        let la = trainer.evaluate(&a, &mut Carried::default()).unwrap();
        assert_eq!(
            la,
            trainer.evaluate(&b, &mut Carried::default()).unwrap(),
            "the agent's own commands are no targets"
        );
        // Its sub-goal labels still are.
        b.subgoal[1] = 3 - b.subgoal[1];
        let lb = trainer.evaluate(&b, &mut Carried::default()).unwrap();
        assert_ne!(la.subgoal, lb.subgoal);
    }

    #[test]
    fn without_feeding_the_previous_sub_goal_the_high_level_cannot_copy_it() {
        let subgoal_loss = |feeds_previous: bool, shift: u32| {
            let dims = HcmDims {
                high: HighLevelDims {
                    feeds_previous,
                    ..DIMS.high
                },
                ..DIMS
            };
            let mut trainer = Trainer::new(dims, 6, SETTINGS).unwrap();
            let mut b = batch(7);
            for p in &mut b.previous_subgoal {
                *p = (*p + shift) % 5;
            }
            trainer
                .evaluate(&b, &mut Carried::default())
                .unwrap()
                .subgoal
        };
        assert_ne!(subgoal_loss(true, 0), subgoal_loss(true, 2));
        assert_eq!(subgoal_loss(false, 0), subgoal_loss(false, 2));
    }

    #[test]
    fn the_positive_weight_scales_only_the_stopping_steps() {
        let with = |w: f64, stop: f32| {
            let settings = TrainSettings {
                stop_positive_weight: w,
                ..SETTINGS
            };
            let mut trainer = Trainer::new(DIMS, 4, settings).unwrap();
            let mut b = batch(5);
            b.stop.iter_mut().for_each(|s| *s = stop);
            trainer.evaluate(&b, &mut Carried::default()).unwrap().stop
        };
        // No step stops: the weight changes nothing.
        assert_eq!(with(1.0, 0.0), with(7.0, 0.0));
        // Every step stops: the whole term scales by it.
        let (one, seven) = (with(1.0, 1.0), with(7.0, 1.0));
        assert!(one > 0.0);
        assert!(
            (seven - 7.0 * one).abs() < 1e-5 * seven,
            "{one} × 7 ≠ {seven}"
        );
    }

    #[test]
    fn fed_its_high_level_s_own_choices_the_low_level_reads_no_oracle_sub_goal() {
        use crate::model::hcm::choose;
        let threshold = 0.6;
        let settings = TrainSettings {
            low_level_own_subgoal: Some(threshold),
            ..SETTINGS
        };
        let mut trainer = Trainer::new(DIMS, 4, settings).unwrap();
        let data = batch(5);
        for _ in 0..10 {
            trainer.step(&data, &mut Carried::default()).unwrap();
        }
        let values = |t: &Tensor| t.flatten_all().unwrap().to_vec1::<f32>().unwrap();
        let out = trainer.predict(&data).unwrap();
        let (action, stop) = (values(&out.action), values(&out.stop));
        let mut other = data.clone();
        other.subgoal.iter_mut().for_each(|g| *g = (*g + 1) % 4);
        let moved = trainer.predict(&other).unwrap();
        assert_eq!(
            values(&moved.action),
            action,
            "the oracle's sub-goal is not read"
        );
        assert_eq!(values(&moved.stop), stop);

        // What it reads is what the reasoner would choose.
        let p = values(&candle_nn::ops::softmax_last_dim(&out.logits.unwrap()).unwrap());
        let mut chosen = data.clone();
        chosen.subgoal = p
            .chunks(4)
            .map(|p| choose(&[p[0], p[1], p[2], p[3]], threshold) as u32)
            .collect();
        assert_ne!(chosen.subgoal, data.subgoal, "else this proves nothing");
        trainer.settings.low_level_own_subgoal = None;
        let fed = trainer.predict(&chosen).unwrap();
        assert_eq!(values(&fed.action), action);
        assert_eq!(values(&fed.stop), stop);
        assert_ne!(values(&trainer.predict(&data).unwrap().action), action);
    }

    #[test]
    fn the_sub_goal_weights_weigh_each_sub_goal_s_steps() {
        let subgoal_loss = |weights: [f64; 4], data: &Batch| {
            let settings = TrainSettings {
                subgoal_weights: weights,
                ..SETTINGS
            };
            let mut trainer = Trainer::new(DIMS, 4, settings).unwrap();
            trainer
                .evaluate(data, &mut Carried::default())
                .unwrap()
                .subgoal
        };
        let data = batch(5);
        let plain = subgoal_loss([1.0; 4], &data);
        // A weighted mean: equal weights of any size are the plain cross-entropy.
        assert!((subgoal_loss([3.0; 4], &data) - plain).abs() < 1e-6);
        // One sub-goal weighed far above the rest: the mean over its steps alone.
        let g = data.subgoal[0];
        let mut weights = [1e-6; 4];
        weights[g as usize] = 1.0;
        let mut only_g = data.clone();
        for (v, &s) in only_g.valid.iter_mut().zip(&data.subgoal) {
            if s != g {
                *v = 0.0;
            }
        }
        let weighted = subgoal_loss(weights, &data);
        let alone = subgoal_loss([1.0; 4], &only_g);
        assert!((weighted - alone).abs() < 1e-4, "{weighted} vs {alone}");
        assert!(
            (weighted - plain).abs() > 1e-3,
            "the weights must matter here"
        );
    }

    #[test]
    fn the_exported_low_level_runs_in_rt_as_it_trained() {
        let mut trainer = Trainer::new(DIMS, 3, SETTINGS).unwrap();
        let data = batch(2);
        trainer.step(&data, &mut Carried::default()).unwrap();
        let file = trainer.export_low_level("test").unwrap().unwrap();
        let rt = LowLevelPolicy::from_tensors(&file).unwrap();
        let candle = CandleLowLevel::from_tensors(&file, &Device::Cpu).unwrap();
        let low = &DIMS.low;

        // A sequence through the training path, then step by step through rt and candle.
        let t = 5;
        let mut rng = ChaCha8Rng::seed_from_u64(9);
        let feats: Vec<f32> = (0..t * (low.rgb + low.depth))
            .map(|_| rng.random_range(0.0..1.0))
            .collect();
        let goals: Vec<u32> = (0..t).map(|k| (k % 4) as u32).collect();
        let prev: Vec<[f32; 2]> = (0..t).map(|k| [0.1 * k as f32, -0.2]).collect();
        let norm: Vec<f32> = prev.iter().flat_map(|p| [p[0] / 0.5, p[1] / 1.0]).collect();
        let (action, stop, _) = trainer
            .hcm()
            .unwrap()
            .low
            .forward_sequence(
                &Tensor::from_slice(&feats, (1, t, low.rgb + low.depth), &Device::Cpu).unwrap(),
                &Tensor::from_slice(&goals, (1, t), &Device::Cpu).unwrap(),
                &Tensor::from_slice(&norm, (1, t, 2), &Device::Cpu).unwrap(),
                None,
            )
            .unwrap();
        let action = action.flatten_all().unwrap().to_vec1::<f32>().unwrap();
        let stop = candle_nn::ops::sigmoid(&stop)
            .unwrap()
            .flatten_all()
            .unwrap()
            .to_vec1::<f32>()
            .unwrap();
        let (mut rs, mut cs): (_, CandleState) = (rt.zero_state(), candle.zero_state().unwrap());
        let f = low.rgb + low.depth;
        for k in 0..t {
            let x = &feats[k * f..(k + 1) * f];
            let (rgb, depth) = x.split_at(low.rgb);
            let g = goals[k] as usize;
            let r = rt.step(&mut rs, rgb, depth, g, prev[k]).unwrap();
            let c = candle.step(&mut cs, rgb, depth, g, prev[k]).unwrap();
            let trained = [action[2 * k] * 0.5, action[2 * k + 1], stop[k]];
            for (i, (a, b)) in [r.linear, r.angular, r.stop_prob].iter().zip(c).enumerate() {
                assert!(
                    (a - b).abs() <= 1e-5,
                    "step {k} output {i}: rt {a}, candle {b}"
                );
                assert!(
                    (a - trained[i]).abs() <= 1e-5,
                    "step {k} output {i}: rt {a}, trained {}",
                    trained[i]
                );
            }
        }
    }

    #[test]
    fn the_reasoner_decides_as_the_high_level_trained() {
        let fused = HighLevelDims {
            early_fusion: true,
            ..DIMS.high
        };
        let blind = HighLevelDims {
            vision: false,
            ..DIMS.high
        };
        let own_eyes = HighLevelDims {
            feeds_previous: false,
            ..DIMS.high
        };
        for high in [DIMS.high, fused, blind, own_eyes] {
            reasoner_decides_as_trained(HcmDims { high, ..DIMS }, &Frozen::default());
        }
    }

    #[test]
    fn the_reasoner_decides_as_the_high_level_trained_over_the_frozen_encoders() {
        // The trainer sees a padded batch of ids, the reasoner one instruction at a time, and
        // frozen MiniLM must give the same token features in both. Needs the assets, which
        // `scripts/test` fetches first (`robovln assets fetch`).
        use crate::model::encoders::FrozenRgb;
        use crate::model::pretrained::{minilm, mobilenet};
        let assets = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../.robovln/assets");
        let fetched = |e: &dyn std::fmt::Display| {
            format!("{e} (run `robovln assets fetch` from the workspace first)")
        };
        let frozen = Frozen {
            rgb: Some(FrozenRgb {
                net: std::sync::Arc::new(
                    mobilenet::MobileNetV2::load(&assets.join(mobilenet::DIR))
                        .unwrap_or_else(|e| panic!("{}", fetched(&e))),
                ),
                input_px: 64,
            }),
            text: Some(std::sync::Arc::new(
                minilm::MiniLm::load(&assets.join(minilm::DIR))
                    .unwrap_or_else(|e| panic!("{}", fetched(&e))),
            )),
        };
        let high = HighLevelDims {
            pretrained_rgb: true,
            pretrained_text: true,
            feeds_previous: false,
            ..DIMS.high
        };
        reasoner_decides_as_trained(HcmDims { high, ..DIMS }, &frozen);
    }

    fn reasoner_decides_as_trained(dims: HcmDims, frozen: &Frozen) {
        use crate::model::hcm::HcmReasoner;
        let mut trainer = Trainer::with_frozen(dims, 4, SETTINGS, frozen).unwrap();
        let data = batch(5);
        trainer.step(&data, &mut Carried::default()).unwrap();
        let mut data = first_lane(data);
        let t = data.steps;
        // The reasoner feeds back its own choice; teach it the one it will make.
        let file = trainer.export_high_level("hcm", "test").unwrap();
        let mut reasoner = HcmReasoner::from_file(&file, frozen).unwrap();
        assert_eq!(reasoner.dims(), dims.high);
        // An empty instruction, or one of padding only, is no error.
        for tokens in [&[][..], &[0, 0][..]] {
            reasoner.start_episode(tokens).unwrap();
            reasoner
                .observe(
                    0,
                    pose(0),
                    &data.rgb[..64 * 64 * 3],
                    &[1.0; 64 * 64],
                    64,
                    64,
                )
                .unwrap();
        }
        reasoner.start_episode(&[2, 3, 4, 0]).unwrap();
        let mut chosen = Vec::new();
        for k in 0..t {
            let (rgb, depth) = frame(&data, k);
            let decision = reasoner
                .observe(k as u64, pose(k), rgb, &depth, 64, 64)
                .unwrap();
            assert_eq!(decision.features.len(), DIMS.low.rgb + DIMS.low.depth);
            chosen.push(decision);
        }
        for k in 0..t {
            data.previous_subgoal[k] = if k == 0 {
                4
            } else {
                chosen[k - 1].subgoal as u32
            };
        }
        let d = Device::Cpu;
        let m = trainer.hcm().unwrap();
        let rgb = rgb_tensor(&data.rgb, t, 64, 64, &d).unwrap();
        let depth: Vec<f32> = data
            .depth_mm
            .iter()
            .map(|&mm| f32::from(mm) / 1000.0 / crate::model::hcm::DEPTH_SCALE_M)
            .collect();
        let depth = Tensor::from_vec(depth, (t, 1, 64, 64), &d).unwrap();
        let (r, dd) = m.encode(&rgb, &depth, None).unwrap();
        let text = m
            .high
            .instruction(&Tensor::from_slice(&data.tokens, (1, 4), &d).unwrap())
            .unwrap();
        let prev = Tensor::from_slice(&data.previous_subgoal, (1, t), &d).unwrap();
        let (logits, _) = m
            .high
            .forward_sequence(
                &text,
                &Frames {
                    rgb: &r,
                    depth: &dd,
                    odometry: None,
                    map: None,
                },
                &prev,
                None,
                &mut Dropout::off(),
            )
            .unwrap();
        let p = candle_nn::ops::softmax_last_dim(&logits)
            .unwrap()
            .flatten_all()
            .unwrap()
            .to_vec1::<f32>()
            .unwrap();
        let globals = Tensor::cat(&[&r.global, &dd.global], 1)
            .unwrap()
            .to_vec2::<f32>()
            .unwrap();
        for (k, decision) in chosen.iter().enumerate() {
            for i in 0..4 {
                assert!(
                    (p[4 * k + i] - decision.probabilities[i]).abs() < 1e-5,
                    "step {k}: {:?} vs {:?}",
                    &p[4 * k..4 * k + 4],
                    decision.probabilities
                );
            }
            for (a, b) in globals[k].iter().zip(&decision.features) {
                assert!((a - b).abs() < 1e-5);
            }
        }
    }

    #[test]
    fn fed_its_own_previous_choice_the_high_level_trains_on_what_the_reasoner_feeds_it() {
        use crate::model::hcm::HcmReasoner;
        let dims = HcmDims {
            high: HighLevelDims {
                feeds_previous: true,
                ..DIMS.high
            },
            ..DIMS
        };
        let threshold = 0.6;
        let settings = TrainSettings {
            own_previous_subgoal: Some(threshold),
            ..SETTINGS
        };
        let mut trainer = Trainer::new(dims, 4, settings).unwrap();
        let data = batch(5);
        // Enough steps to tell the sub-goals apart by the frames' brightness.
        for _ in 0..30 {
            trainer.step(&data, &mut Carried::default()).unwrap();
        }
        let mut data = first_lane(data);
        data.starts = vec![true];
        let probabilities = |trainer: &mut Trainer, data: &Batch| {
            let logits = trainer.predict(data).unwrap().logits.unwrap();
            candle_nn::ops::softmax_last_dim(&logits)
                .unwrap()
                .flatten_all()
                .unwrap()
                .to_vec1::<f32>()
                .unwrap()
        };
        let trained = probabilities(&mut trainer, &data);
        // The oracle's previous sub-goals are not read at all.
        let mut other = data.clone();
        other
            .previous_subgoal
            .iter_mut()
            .for_each(|p| *p = (*p + 1) % 4);
        assert_eq!(probabilities(&mut trainer, &other), trained);

        let file = trainer.export_high_level("hcm", "test").unwrap();
        let mut reasoner = HcmReasoner::from_file(&file, &Frozen::default()).unwrap();
        reasoner.set_stop_phase_probability(threshold);
        let mut choices = Vec::new();
        for (k, decision) in drive(&mut reasoner, &data).iter().enumerate() {
            for (i, p) in decision.probabilities.iter().enumerate() {
                assert!((trained[4 * k + i] - p).abs() < 1e-5, "step {k}");
            }
            choices.push(decision.subgoal);
        }
        // The test means something only if the choices fed back vary.
        assert!(choices.windows(2).any(|w| w[0] != w[1]), "{choices:?}");
    }

    #[test]
    fn two_windows_with_the_carried_state_are_one_sequence() {
        let mut trainer = Trainer::new(DIMS, 5, SETTINGS).unwrap();
        let mut whole = batch(6);
        whole.valid = vec![1.0; whole.valid.len()];
        whole.expert = whole.valid.clone();
        let halves = |from: usize, to: usize, starts: bool| {
            let (t, px) = (whole.steps, whole.height * whole.width);
            let mut b = whole.clone();
            b.steps = to - from;
            let pick = |lane: usize, k: usize| lane * t + k;
            let rows: Vec<usize> = (0..2)
                .flat_map(|l| (from..to).map(move |k| pick(l, k)))
                .collect();
            b.rgb = rows
                .iter()
                .flat_map(|&r| whole.rgb[r * px * 3..(r + 1) * px * 3].to_vec())
                .collect();
            b.depth_mm = rows
                .iter()
                .flat_map(|&r| whole.depth_mm[r * px..(r + 1) * px].to_vec())
                .collect();
            b.subgoal = rows.iter().map(|&r| whole.subgoal[r]).collect();
            b.previous_subgoal = rows.iter().map(|&r| whole.previous_subgoal[r]).collect();
            b.action = rows.iter().map(|&r| whole.action[r]).collect();
            b.previous_action = rows.iter().map(|&r| whole.previous_action[r]).collect();
            b.odometry = rows.iter().map(|&r| whole.odometry[r]).collect();
            b.stop = rows.iter().map(|&r| whole.stop[r]).collect();
            b.valid = vec![1.0; rows.len()];
            b.expert = vec![1.0; rows.len()];
            b.starts = vec![starts; 2];
            b
        };
        let (first, second) = (halves(0, 3, true), halves(3, 6, false));
        let one = trainer.evaluate(&whole, &mut Carried::default()).unwrap();
        let mut carried = Carried::default();
        let a = trainer.evaluate(&first, &mut carried).unwrap();
        let b = trainer.evaluate(&second, &mut carried).unwrap();
        let split = (a.total + b.total) / 2.0;
        assert!((one.total - split).abs() < 1e-4, "{one:?} vs {a:?} {b:?}");
        // A lane that starts an episode forgets what came before.
        let mut fresh = Carried::default();
        let reset = trainer.evaluate(&halves(3, 6, true), &mut fresh).unwrap();
        assert!((reset.total - b.total).abs() > 1e-6);
    }
}

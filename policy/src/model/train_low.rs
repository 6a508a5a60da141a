//! Training the low level with its visual encoders by teacher forcing on expert
//! demonstrations: MSE on the normalised (v, ω) plus binary cross-entropy on stop, AdamW.
//! Every parameter is drawn from one seeded generator, so a run is repeatable on one thread.
//! The low level exports to `rt`'s safetensors layout; the encoders are kept beside it.

use std::collections::BTreeMap;

use candle_core::{DType, Device, Tensor, Var};
use candle_nn::{AdamW, Optimizer, ParamsAdamW, VarBuilder, VarMap};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::encoders::VisualEncoder;
use super::low_level::{CandleLowLevel, CandleState, LowLevelDims};
use crate::rt::weights::TensorFile;

/// Depth is fed in units of this many metres, so inputs stay near [0, 1].
const DEPTH_SCALE_M: f32 = 10.0;

/// A batch of demonstration windows, `B` sequences of `T` steps of `H × W` frames.
#[derive(Debug, Clone)]
pub struct Batch {
    pub sequences: usize,
    pub steps: usize,
    pub height: usize,
    pub width: usize,
    /// `[B·T·H·W·3]` bytes.
    pub rgb: Vec<u8>,
    /// `[B·T·H·W]` millimetres.
    pub depth_mm: Vec<u16>,
    /// `[B·T]` oracle sub-goals, rows of the embedding.
    pub subgoal: Vec<u32>,
    /// `[B·T]` expert (v, ω) [m/s, rad/s].
    pub action: Vec<[f32; 2]>,
    /// `[B·T]` 1 on the declared stop.
    pub stop: Vec<f32>,
}

/// How the trainer learns.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrainSettings {
    /// AdamW learning rate and decoupled weight decay.
    pub learning_rate: f64,
    pub weight_decay: f64,
    /// Weight of the stop term beside the (v, ω) regression.
    pub stop_loss_weight: f64,
}

/// The LSTM state carried from one window of an episode to the next (truncated
/// backpropagation through time: values carried, gradients cut).
pub type Carried = Option<CandleState>;

/// The encoders and the low level, with their optimiser.
pub struct LowLevelTrainer {
    dims: LowLevelDims,
    varmap: VarMap,
    encoder: VisualEncoder,
    low: CandleLowLevel,
    optimiser: AdamW,
    settings: TrainSettings,
    device: Device,
}

impl std::fmt::Debug for LowLevelTrainer {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("LowLevelTrainer")
            .field("dims", &self.dims)
            .finish()
    }
}

impl LowLevelTrainer {
    /// Fresh parameters drawn from `seed`, and AdamW as `settings` say.
    pub fn new(
        dims: LowLevelDims,
        seed: u64,
        settings: TrainSettings,
    ) -> candle_core::Result<Self> {
        let device = Device::Cpu;
        let varmap = VarMap::new();
        let vb = VarBuilder::from_varmap(&varmap, DType::F32, &device);
        let encoder = VisualEncoder::new(dims.rgb, dims.depth, vb.clone())?;
        let low = CandleLowLevel::build(&dims, vb, &device)?;
        seeded_init(&varmap, seed)?;
        let optimiser = AdamW::new(
            varmap.all_vars(),
            ParamsAdamW {
                lr: settings.learning_rate,
                weight_decay: settings.weight_decay,
                ..ParamsAdamW::default()
            },
        )?;
        Ok(Self {
            dims,
            varmap,
            encoder,
            low,
            optimiser,
            settings,
            device,
        })
    }

    /// The loss of `batch`, a window following `carried`: MSE on the normalised (v, ω) plus
    /// the weighted BCE on stop. `carried` becomes the state after the window, detached.
    pub fn loss(&self, batch: &Batch, carried: &mut Carried) -> candle_core::Result<Tensor> {
        let (b, t, h, w) = (batch.sequences, batch.steps, batch.height, batch.width);
        let n = b * t;
        let rgb = Tensor::from_slice(&batch.rgb, (n, h, w, 3), &self.device)?
            .to_dtype(DType::F32)?
            .affine(1.0 / 255.0, 0.0)?
            .permute((0, 3, 1, 2))?
            .contiguous()?;
        let depth: Vec<f32> = batch
            .depth_mm
            .iter()
            .map(|&d| f32::from(d) / 1000.0 / DEPTH_SCALE_M)
            .collect();
        let depth = Tensor::from_vec(depth, (n, 1, h, w), &self.device)?;
        let features = Tensor::cat(
            &[
                self.encoder.rgb.forward(&rgb)?.global,
                self.encoder.depth.forward(&depth)?.global,
            ],
            1,
        )?
        .reshape((b, t, ()))?;
        let [v_max, w_max] = self.low.limits();
        let target: Vec<f32> = batch
            .action
            .iter()
            .flat_map(|a| [a[0] / v_max, a[1] / w_max])
            .collect();
        // The previous step's expert action, zero at each window's start.
        let mut previous = vec![0f32; n * 2];
        for s in 0..b {
            for k in 1..t {
                let (i, j) = ((s * t + k) * 2, (s * t + k - 1) * 2);
                previous[i] = target[j];
                previous[i + 1] = target[j + 1];
            }
        }
        let target = Tensor::from_vec(target, (b, t, 2), &self.device)?;
        let previous = Tensor::from_vec(previous, (b, t, 2), &self.device)?;
        let subgoals = Tensor::from_slice(&batch.subgoal, (b, t), &self.device)?;
        let (action, stop, last) =
            self.low
                .forward_sequence(&features, &subgoals, &previous, carried.as_ref())?;
        *carried = Some(
            last.iter()
                .map(|s| -> candle_core::Result<_> {
                    Ok(candle_nn::rnn::LSTMState::new(
                        s.h().detach(),
                        s.c().detach(),
                    ))
                })
                .collect::<candle_core::Result<_>>()?,
        );
        let stop_target = Tensor::from_slice(&batch.stop, (b, t, 1), &self.device)?;
        let mse = candle_nn::loss::mse(&action, &target)?;
        let bce = candle_nn::loss::binary_cross_entropy_with_logit(&stop, &stop_target)?;
        mse + bce.affine(self.settings.stop_loss_weight, 0.0)?
    }

    /// One optimiser step on `batch`, a window following `carried`; returns its loss before
    /// the step.
    pub fn step(&mut self, batch: &Batch, carried: &mut Carried) -> candle_core::Result<f32> {
        let loss = self.loss(batch, carried)?;
        self.optimiser.backward_step(&loss)?;
        loss.to_scalar::<f32>()
    }

    /// The loss of `batch` without learning from it.
    pub fn evaluate(&self, batch: &Batch, carried: &mut Carried) -> candle_core::Result<f32> {
        self.loss(batch, carried)?.to_scalar::<f32>()
    }

    /// Every parameter, encoders included, as a safetensors checkpoint.
    pub fn save(&self, path: &std::path::Path) -> candle_core::Result<()> {
        self.varmap.save(path)
    }

    /// Takes the parameters of a checkpoint [`LowLevelTrainer::save`] wrote. The optimiser's
    /// moments start afresh.
    pub fn load(&mut self, path: &std::path::Path) -> candle_core::Result<()> {
        self.varmap.load(path)
    }

    /// The encoders' parameters.
    pub fn export_encoders(&self) -> candle_core::Result<TensorFile> {
        let mut file = TensorFile::default();
        for (name, var) in sorted(&self.varmap) {
            if is_encoder(&name) {
                let t = var.as_tensor();
                file.insert(&name, t.dims(), t.flatten_all()?.to_vec1::<f32>()?);
            }
        }
        Ok(file)
    }

    /// The low level in `rt`'s layout, with its metadata.
    pub fn export_low_level(&self, profile: &str) -> candle_core::Result<TensorFile> {
        let mut file = TensorFile::default();
        for (name, var) in sorted(&self.varmap) {
            if is_encoder(&name) {
                continue;
            }
            let t = var.as_tensor();
            file.insert(&name, t.dims(), t.flatten_all()?.to_vec1::<f32>()?);
        }
        let d = &self.dims;
        for (k, v) in [
            ("profile", profile.to_owned()),
            ("v_max", d.v_max.to_string()),
            ("w_max", d.w_max.to_string()),
            ("rgb_features", d.rgb.to_string()),
            ("depth_features", d.depth.to_string()),
        ] {
            file.metadata.insert(k.to_owned(), v);
        }
        Ok(file)
    }
}

fn is_encoder(name: &str) -> bool {
    name.starts_with("rgb_encoder.") || name.starts_with("depth_encoder.")
}

fn sorted(varmap: &VarMap) -> Vec<(String, Var)> {
    let data = varmap.data().lock().map(|m| m.clone()).unwrap_or_default();
    let map: BTreeMap<String, Var> = data.into_iter().collect();
    map.into_iter().collect()
}

/// Draws every parameter, in name order, uniformly within ±1/√fan-in (PyTorch's default for
/// linear and LSTM layers), from one generator seeded with `seed`.
fn seeded_init(varmap: &VarMap, seed: u64) -> candle_core::Result<()> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    for (_, var) in sorted(varmap) {
        let dims = var.dims().to_vec();
        let fan_in: usize = match dims.len() {
            0 | 1 => dims.first().copied().unwrap_or(1),
            _ => dims[1..].iter().product(),
        };
        let bound = 1.0 / (fan_in.max(1) as f32).sqrt();
        let values: Vec<f32> = (0..var.elem_count())
            .map(|_| rng.random_range(-bound..bound))
            .collect();
        var.set(&Tensor::from_vec(values, dims.as_slice(), var.device())?)?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]

    use super::*;
    use crate::rt::low_level::LowLevelPolicy;

    const DIMS: LowLevelDims = LowLevelDims {
        rgb: 16,
        depth: 8,
        embedding: 4,
        hidden: 12,
        layers: 1,
        v_max: 0.5,
        w_max: 1.0,
    };

    const SETTINGS: TrainSettings = TrainSettings {
        learning_rate: 3e-3,
        weight_decay: 0.01,
        stop_loss_weight: 1.0,
    };

    /// Frames that tell the sub-goal: brighter for turning, so a policy can learn it.
    fn batch(seed: u64) -> Batch {
        let (b, t, h, w) = (2, 6, 64, 64);
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let subgoal: Vec<u32> = (0..b * t).map(|_| rng.random_range(0..4)).collect();
        let mut rgb = Vec::with_capacity(b * t * h * w * 3);
        for &g in &subgoal {
            rgb.extend((0..h * w * 3).map(|_| (g as u8) * 60 + rng.random_range(0..20u8)));
        }
        let action = subgoal
            .iter()
            .map(|&g| match g {
                0 => [0.4, 0.0],
                1 => [0.1, 0.8],
                2 => [0.1, -0.8],
                _ => [0.0, 0.0],
            })
            .collect();
        let stop = (0..b * t).map(|i| f32::from(i % t == t - 1)).collect();
        Batch {
            sequences: b,
            steps: t,
            height: h,
            width: w,
            rgb,
            depth_mm: (0..b * t * h * w)
                .map(|_| rng.random_range(0..5000))
                .collect(),
            subgoal,
            action,
            stop,
        }
    }

    #[test]
    fn the_loss_falls_and_one_seed_gives_one_run() {
        let data = batch(1);
        let run = || {
            let mut trainer = LowLevelTrainer::new(DIMS, 7, SETTINGS).unwrap();
            (0..15)
                .map(|_| trainer.step(&data, &mut None).unwrap())
                .collect::<Vec<_>>()
        };
        let losses = run();
        assert!(losses[14] < 0.7 * losses[0], "{losses:?}");
        assert_eq!(losses, run(), "the same seed trains the same way");
    }

    #[test]
    fn the_exported_low_level_runs_in_rt_as_it_trained() {
        let mut trainer = LowLevelTrainer::new(DIMS, 3, SETTINGS).unwrap();
        let data = batch(2);
        trainer.step(&data, &mut None).unwrap();
        let file = trainer.export_low_level("test").unwrap();
        let rt = LowLevelPolicy::from_tensors(&file).unwrap();
        let candle = CandleLowLevel::from_tensors(&file, &Device::Cpu).unwrap();

        // A sequence through the training path, then step by step through rt and candle.
        let t = 5;
        let mut rng = ChaCha8Rng::seed_from_u64(9);
        let feats: Vec<f32> = (0..t * (DIMS.rgb + DIMS.depth))
            .map(|_| rng.random_range(0.0..1.0))
            .collect();
        let goals: Vec<u32> = (0..t).map(|k| (k % 4) as u32).collect();
        let prev: Vec<[f32; 2]> = (0..t).map(|k| [0.1 * k as f32, -0.2]).collect();
        let norm: Vec<f32> = prev.iter().flat_map(|p| [p[0] / 0.5, p[1] / 1.0]).collect();
        let (action, stop, _) = trainer
            .low
            .forward_sequence(
                &Tensor::from_slice(&feats, (1, t, DIMS.rgb + DIMS.depth), &Device::Cpu).unwrap(),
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
        let (mut rs, mut cs) = (rt.zero_state(), candle.zero_state().unwrap());
        let f = DIMS.rgb + DIMS.depth;
        for k in 0..t {
            let x = &feats[k * f..(k + 1) * f];
            let (rgb, depth) = x.split_at(DIMS.rgb);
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
}

#[cfg(test)]
mod carry_tests {
    #![allow(clippy::unwrap_used)]

    use super::*;

    #[test]
    fn two_windows_with_the_carried_state_are_one_sequence() {
        let dims = LowLevelDims {
            rgb: 3,
            depth: 2,
            embedding: 2,
            hidden: 4,
            layers: 2,
            v_max: 0.5,
            w_max: 1.0,
        };
        let settings = TrainSettings {
            learning_rate: 1e-3,
            weight_decay: 0.0,
            stop_loss_weight: 1.0,
        };
        let trainer = LowLevelTrainer::new(dims, 5, settings).unwrap();
        let d = Device::Cpu;
        let feats: Vec<f32> = (0..6 * 5).map(|i| (i as f32 * 0.37).sin()).collect();
        let goals: Vec<u32> = vec![0, 1, 2, 3, 0, 1];
        let prev: Vec<f32> = (0..12).map(|i| (i as f32 * 0.11).cos()).collect();
        let run = |from: usize, to: usize, init: Option<&CandleState>| {
            let t = to - from;
            trainer
                .low
                .forward_sequence(
                    &Tensor::from_slice(&feats[from * 5..to * 5], (1, t, 5), &d).unwrap(),
                    &Tensor::from_slice(&goals[from..to], (1, t), &d).unwrap(),
                    &Tensor::from_slice(&prev[from * 2..to * 2], (1, t, 2), &d).unwrap(),
                    init,
                )
                .unwrap()
        };
        let whole = run(0, 6, None)
            .0
            .flatten_all()
            .unwrap()
            .to_vec1::<f32>()
            .unwrap();
        let (first, _, state) = run(0, 3, None);
        let (second, _, _) = run(3, 6, Some(&state));
        let mut split = first.flatten_all().unwrap().to_vec1::<f32>().unwrap();
        split.extend(second.flatten_all().unwrap().to_vec1::<f32>().unwrap());
        for (a, b) in whole.iter().zip(&split) {
            assert!((a - b).abs() < 1e-6, "{whole:?} vs {split:?}");
        }
    }
}

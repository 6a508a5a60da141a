//! The low-level policy in candle, with the same tensors and equations as
//! [`crate::rt::low_level`]: the reference `rt` is checked and timed against.

use candle_core::{DType, Device, Tensor};
use candle_nn::rnn::{LSTM, LSTMConfig, LSTMState, RNN};
use candle_nn::{Linear, Module, VarBuilder};

use crate::rt::low_level::{SUBGOALS, depth_scan_bins};
use crate::rt::weights::TensorFile;

/// The low-level policy as candle modules.
#[derive(Debug)]
pub struct CandleLowLevel {
    embedding: Tensor,
    layers: Vec<LSTM>,
    action_head: Linear,
    stop_head: Linear,
    rgb: usize,
    /// The depth input's width: the global depth features, then the scan's bands.
    depth: usize,
    v_max: f32,
    w_max: f32,
    device: Device,
}

/// The sizes and limits a low-level model is built with.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LowLevelDims {
    /// F_rgb, F_depth, E, H, stacked layers.
    pub rgb: usize,
    pub depth: usize,
    /// Bands of the depth frame's range scan after the depth features
    /// ([`crate::rt::depth_scan`]); 0 for none.
    pub depth_scan_bins: usize,
    pub embedding: usize,
    pub hidden: usize,
    pub layers: usize,
    /// Limits the tanh outputs are scaled to [m/s, rad/s].
    pub v_max: f32,
    pub w_max: f32,
}

/// Its state: `(h, c)` of every layer.
pub type CandleState = Vec<LSTMState>;

impl CandleLowLevel {
    /// Builds the modules from the tensors an `rt` policy reads (shapes already checked there).
    pub fn from_tensors(file: &TensorFile, device: &Device) -> candle_core::Result<Self> {
        let mut map = std::collections::HashMap::new();
        for (name, t) in &file.tensors {
            map.insert(
                name.clone(),
                Tensor::from_slice(&t.values, t.shape.as_slice(), device)?,
            );
        }
        let vb = VarBuilder::from_tensors(map, DType::F32, device);
        let meta = |k: &str| -> candle_core::Result<String> {
            file.metadata
                .get(k)
                .cloned()
                .ok_or_else(|| candle_core::Error::Msg(format!("metadata {k} missing")))
        };
        let parse = |k: &str| -> candle_core::Result<f64> {
            meta(k)?
                .parse::<f64>()
                .map_err(|_| candle_core::Error::Msg(format!("metadata {k} unreadable")))
        };
        let (rgb, depth) = (
            parse("rgb_features")? as usize,
            parse("depth_features")? as usize,
        );
        let depth_scan_bins =
            depth_scan_bins(file).map_err(|e| candle_core::Error::Msg(e.to_string()))?;
        let embedding = vb.get_unchecked("subgoal_embedding.weight")?;
        let mut layers = 0;
        while file
            .tensors
            .contains_key(&format!("lstm.weight_ih_l{layers}"))
        {
            layers += 1;
        }
        let dims = LowLevelDims {
            rgb,
            depth,
            depth_scan_bins,
            embedding: embedding.dim(1)?,
            hidden: vb.get_unchecked("lstm.weight_hh_l0")?.dim(1)?,
            layers,
            v_max: parse("v_max")? as f32,
            w_max: parse("w_max")? as f32,
        };
        Self::build(&dims, vb, device)
    }

    /// Builds the modules of `dims` from `vb`: the tensors of a file, or the variables of a
    /// model being trained.
    pub fn build(
        dims: &LowLevelDims,
        vb: VarBuilder<'_>,
        device: &Device,
    ) -> candle_core::Result<Self> {
        let (e, hidden) = (dims.embedding, dims.hidden);
        let embedding = vb.get((SUBGOALS, e), "subgoal_embedding.weight")?;
        let mut layers = Vec::new();
        for k in 0..dims.layers {
            let inputs = if k == 0 {
                dims.rgb + dims.depth + dims.depth_scan_bins + e
            } else {
                hidden
            };
            let config = LSTMConfig {
                layer_idx: k,
                ..Default::default()
            };
            layers.push(candle_nn::lstm(inputs, hidden, config, vb.pp("lstm"))?);
        }
        let head = |name: &str, outputs: usize| -> candle_core::Result<Linear> {
            Ok(Linear::new(
                vb.get((outputs, hidden + 2), &format!("{name}.weight"))?,
                Some(vb.get(outputs, &format!("{name}.bias"))?),
            ))
        };
        Ok(Self {
            embedding,
            action_head: head("action_head", 2)?,
            stop_head: head("stop_head", 1)?,
            layers,
            rgb: dims.rgb,
            depth: dims.depth + dims.depth_scan_bins,
            v_max: dims.v_max,
            w_max: dims.w_max,
            device: device.clone(),
        })
    }

    /// A whole sequence at once, for training: `features` `[B, T, F_rgb + F_depth + S]`,
    /// `subgoals` `[B, T]` (u32 rows of the embedding), `previous` `[B, T, 2]` the previous
    /// (v, ω) already normalised, from `init` (zero when `None`). Returns the normalised (v, ω)
    /// `[B, T, 2]` (after tanh), the stop logits `[B, T, 1]` and the final state.
    pub fn forward_sequence(
        &self,
        features: &Tensor,
        subgoals: &Tensor,
        previous: &Tensor,
        init: Option<&CandleState>,
    ) -> candle_core::Result<(Tensor, Tensor, CandleState)> {
        let (b, t, _) = features.dims3()?;
        let emb = self
            .embedding
            .index_select(&subgoals.flatten_all()?, 0)?
            .reshape((b, t, ()))?;
        let mut x = Tensor::cat(&[features, &emb], 2)?;
        let mut last = Vec::with_capacity(self.layers.len());
        for (k, layer) in self.layers.iter().enumerate() {
            let states = match init.and_then(|s| s.get(k)) {
                Some(s) => layer.seq_init(&x, s)?,
                None => layer.seq(&x)?,
            };
            x = layer.states_to_tensor(&states)?;
            if let Some(s) = states.last() {
                last.push(s.clone());
            }
        }
        let head_in = Tensor::cat(&[&x, previous], 2)?;
        let action = self.action_head.forward(&head_in)?.tanh()?;
        let stop = self.stop_head.forward(&head_in)?;
        Ok((action, stop, last))
    }

    /// The speed limits the tanh outputs are scaled to [m/s, rad/s].
    pub fn limits(&self) -> [f32; 2] {
        [self.v_max, self.w_max]
    }

    /// A zero state at batch 1.
    pub fn zero_state(&self) -> candle_core::Result<CandleState> {
        self.layers.iter().map(|l| l.zero_state(1)).collect()
    }

    /// One step at batch 1: `[v, ω, stop probability]`.
    pub fn step(
        &self,
        state: &mut CandleState,
        rgb: &[f32],
        depth: &[f32],
        subgoal: usize,
        previous: [f32; 2],
    ) -> candle_core::Result<[f32; 3]> {
        if rgb.len() != self.rgb || depth.len() != self.depth || subgoal >= SUBGOALS {
            return Err(candle_core::Error::Msg("input of the wrong size".into()));
        }
        let feats = Tensor::cat(
            &[
                Tensor::from_slice(rgb, (1, self.rgb), &self.device)?,
                Tensor::from_slice(depth, (1, self.depth), &self.device)?,
                self.embedding.narrow(0, subgoal, 1)?,
            ],
            1,
        )?;
        let mut x = feats;
        for (layer, s) in self.layers.iter().zip(state.iter_mut()) {
            *s = layer.step(&x, s)?;
            x = s.h().clone();
        }
        let prev = Tensor::from_slice(
            &[previous[0] / self.v_max, previous[1] / self.w_max],
            (1, 2),
            &self.device,
        )?;
        let head_in = Tensor::cat(&[x, prev], 1)?;
        let action = self
            .action_head
            .forward(&head_in)?
            .tanh()?
            .flatten_all()?
            .to_vec1::<f32>()?;
        let stop = candle_nn::ops::sigmoid(&self.stop_head.forward(&head_in)?)?
            .flatten_all()?
            .to_vec1::<f32>()?;
        Ok([action[0] * self.v_max, action[1] * self.w_max, stop[0]])
    }
}

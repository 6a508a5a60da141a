//! The low-level policy of the paper: an LSTM over [global RGB feature, global depth feature,
//! embedding of the high-level sub-goal], then two heads over [LSTM output, previous (v, ω)
//! normalised]: tanh scaled to the limits for (v, ω), sigmoid for stop.
//!
//! Tensor names are PyTorch's state-dict names, so weights trained in PyTorch load unchanged:
//!
//! ```text
//! subgoal_embedding.weight  [5, E]      rows: forward, left, right, stop phase, none
//! lstm.weight_ih_l{k}       [4H, IN_k]  IN_0 = F_rgb + F_depth + S + E, IN_k = H
//! lstm.weight_hh_l{k}       [4H, H]
//! lstm.bias_ih_l{k}, lstm.bias_hh_l{k}  [4H]
//! action_head.weight [2, H + 2], action_head.bias [2]
//! stop_head.weight   [1, H + 2], stop_head.bias   [1]
//! ```
//!
//! `__metadata__`: `profile`, `v_max`, `w_max`, `rgb_features`, `depth_features`, and
//! `depth_scan_bins` S (0 when absent): the bands of a range scan from the depth frame
//! ([`super::depth_scan`]) that follow the depth features in the input.

use std::path::Path;

use super::kernels::{sigmoid, tanh};
use super::linear::Linear;
use super::lstm::{Lstm, LstmState, PytorchLayer};
use super::weights::{TensorFile, WeightsError};

/// Rows of the sub-goal embedding: the four high-level actions and "none".
pub const SUBGOALS: usize = 5;
/// The embedding row for "no sub-goal yet".
pub const NO_SUBGOAL: usize = 4;
/// The high-level action "stop phase" (after forward 0, left 1 and right 2).
pub const STOP_PHASE: usize = 3;
/// The metadata key of the range scan's bands ([`LowLevelSpec::depth_scan_bins`]).
pub const DEPTH_SCAN_BINS_KEY: &str = "depth_scan_bins";

/// The range scan's bands a weights file records; 0 for files without the key.
pub fn depth_scan_bins(file: &TensorFile) -> Result<usize, WeightsError> {
    match file.metadata.contains_key(DEPTH_SCAN_BINS_KEY) {
        true => file.meta(DEPTH_SCAN_BINS_KEY),
        false => Ok(0),
    }
}

/// The sizes and limits of a low-level policy.
#[derive(Debug, Clone, PartialEq)]
pub struct LowLevelSpec {
    /// Profile name, such as `small` or `paper`.
    pub profile: String,
    /// Global RGB feature width F_rgb.
    pub rgb_features: usize,
    /// Global depth feature width F_depth.
    pub depth_features: usize,
    /// Bands of the depth frame's range scan S after the depth features; 0 for none.
    pub depth_scan_bins: usize,
    /// Sub-goal embedding width E.
    pub embedding: usize,
    /// LSTM width H.
    pub hidden: usize,
    /// Stacked LSTM layers.
    pub layers: usize,
    /// Linear speed limit the tanh output is scaled to [m/s].
    pub v_max: f32,
    /// Angular speed limit the tanh output is scaled to [rad/s].
    pub w_max: f32,
}

impl LowLevelSpec {
    /// The depth input's width: the global depth features, then the scan's bands.
    pub fn depth_inputs(&self) -> usize {
        self.depth_features + self.depth_scan_bins
    }

    /// LSTM input width IN_0.
    pub fn lstm_inputs(&self) -> usize {
        self.rgb_features + self.depth_inputs() + self.embedding
    }
}

/// The static weights of the low-level policy.
#[derive(Debug, Clone, PartialEq)]
pub struct LowLevelPolicy {
    spec: LowLevelSpec,
    embedding: Vec<f32>,
    lstm: Lstm,
    action_head: Linear,
    stop_head: Linear,
}

/// What one step outputs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LowLevelOutput {
    /// Linear velocity [m/s].
    pub linear: f32,
    /// Angular velocity [rad/s].
    pub angular: f32,
    /// Probability that the episode should stop.
    pub stop_prob: f32,
}

/// Inputs of the wrong width for the policy; nothing is computed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
#[error("low-level policy input {input} has {found} values, expected {expected}")]
pub struct InputError {
    /// `rgb`, `depth` or `subgoal`.
    pub input: &'static str,
    /// Values (or the index) given.
    pub found: usize,
    /// Values expected (or the index bound).
    pub expected: usize,
}

/// The dynamic state of one running policy: the LSTM's state and the step's scratch.
#[derive(Debug, Clone, PartialEq)]
pub struct LowLevelState {
    lstm: LstmState,
    input: Vec<f32>,
    head_input: Vec<f32>,
}

impl LowLevelState {
    /// Back to the zero state, as at an episode's start.
    pub fn reset(&mut self) {
        self.lstm.reset();
    }
}

impl LowLevelPolicy {
    /// Reads a safetensors file with every shape checked against the others.
    pub fn load(path: &Path) -> Result<Self, WeightsError> {
        Self::from_tensors(&TensorFile::read(path)?)
    }

    /// Builds the policy from named tensors and metadata.
    pub fn from_tensors(file: &TensorFile) -> Result<Self, WeightsError> {
        let [rows, embedding] = file.matrix_shape("subgoal_embedding.weight")?;
        if rows != SUBGOALS {
            file.get_shaped("subgoal_embedding.weight", &[SUBGOALS, embedding])?;
        }
        let [gates, hidden] = file.matrix_shape("lstm.weight_hh_l0")?;
        file.get_shaped("lstm.weight_hh_l0", &[4 * hidden, hidden])?;
        let [_, inputs] = file.matrix_shape("lstm.weight_ih_l0")?;
        let rgb_features: usize = file.meta("rgb_features")?;
        let depth_features: usize = file.meta("depth_features")?;
        let depth_scan_bins = depth_scan_bins(file)?;
        let spec = LowLevelSpec {
            profile: file.meta("profile")?,
            rgb_features,
            depth_features,
            depth_scan_bins,
            embedding,
            hidden,
            layers: (0..)
                .take_while(|k| file.tensors.contains_key(&format!("lstm.weight_ih_l{k}")))
                .count(),
            v_max: file.meta("v_max")?,
            w_max: file.meta("w_max")?,
        };
        if inputs != spec.lstm_inputs() {
            file.get_shaped("lstm.weight_ih_l0", &[gates, spec.lstm_inputs()])?;
        }
        let mut layers = Vec::with_capacity(spec.layers);
        for k in 0..spec.layers {
            let width = if k == 0 { inputs } else { hidden };
            layers.push(PytorchLayer {
                weight_ih: &file
                    .get_shaped(&format!("lstm.weight_ih_l{k}"), &[4 * hidden, width])?
                    .values,
                weight_hh: &file
                    .get_shaped(&format!("lstm.weight_hh_l{k}"), &[4 * hidden, hidden])?
                    .values,
                bias_ih: &file
                    .get_shaped(&format!("lstm.bias_ih_l{k}"), &[4 * hidden])?
                    .values,
                bias_hh: &file
                    .get_shaped(&format!("lstm.bias_hh_l{k}"), &[4 * hidden])?
                    .values,
            });
        }
        let lstm =
            Lstm::from_pytorch(inputs, hidden, &layers).map_err(|e| WeightsError::Shape {
                path: file.path.clone(),
                name: format!("lstm.{}_l{}", e.tensor, e.layer),
                found: vec![e.found],
                expected: e.expected.to_string(),
            })?;
        let head = |name: &str, outputs: usize| -> Result<Linear, WeightsError> {
            let w = file.get_shaped(&format!("{name}.weight"), &[outputs, hidden + 2])?;
            let b = file.get_shaped(&format!("{name}.bias"), &[outputs])?;
            Linear::new(w.values.clone(), b.values.clone(), hidden + 2).ok_or_else(|| {
                WeightsError::Shape {
                    path: file.path.clone(),
                    name: format!("{name}.weight"),
                    found: w.shape.clone(),
                    expected: format!("[{outputs}, {}]", hidden + 2),
                }
            })
        };
        Ok(Self {
            embedding: file
                .get_shaped("subgoal_embedding.weight", &[SUBGOALS, embedding])?
                .values
                .clone(),
            action_head: head("action_head", 2)?,
            stop_head: head("stop_head", 1)?,
            lstm,
            spec,
        })
    }

    /// The tensors and metadata [`LowLevelPolicy::from_tensors`] reads.
    pub fn to_tensors(&self) -> TensorFile {
        let s = &self.spec;
        let mut f = TensorFile::default();
        f.insert(
            "subgoal_embedding.weight",
            &[SUBGOALS, s.embedding],
            self.embedding.clone(),
        );
        for k in 0..self.lstm.layers() {
            let (ih, hh, bias) = self.lstm.unfused(k);
            let width = ih.len() / (4 * s.hidden);
            f.insert(&format!("lstm.weight_ih_l{k}"), &[4 * s.hidden, width], ih);
            f.insert(
                &format!("lstm.weight_hh_l{k}"),
                &[4 * s.hidden, s.hidden],
                hh,
            );
            // The fused bias is b_ih + b_hh; writing it whole to b_ih keeps the model's output.
            f.insert(
                &format!("lstm.bias_ih_l{k}"),
                &[4 * s.hidden],
                bias.to_vec(),
            );
            f.insert(
                &format!("lstm.bias_hh_l{k}"),
                &[4 * s.hidden],
                vec![0.0; 4 * s.hidden],
            );
        }
        for (name, head) in [
            ("action_head", &self.action_head),
            ("stop_head", &self.stop_head),
        ] {
            f.insert(
                &format!("{name}.weight"),
                &[head.outputs(), head.inputs()],
                head.weight().to_vec(),
            );
            f.insert(
                &format!("{name}.bias"),
                &[head.outputs()],
                head.bias().to_vec(),
            );
        }
        for (k, v) in [
            ("profile", s.profile.clone()),
            ("v_max", s.v_max.to_string()),
            ("w_max", s.w_max.to_string()),
            ("rgb_features", s.rgb_features.to_string()),
            ("depth_features", s.depth_features.to_string()),
        ] {
            f.metadata.insert(k.into(), v);
        }
        if s.depth_scan_bins > 0 {
            f.metadata
                .insert(DEPTH_SCAN_BINS_KEY.into(), s.depth_scan_bins.to_string());
        }
        f
    }

    /// The same policy with the LSTM's matrices in half precision (f32 accumulation): for
    /// robot computers where the step is bound by memory bandwidth. Outputs move by about
    /// 1e-3; `robovln bench policy` reports by how much.
    pub fn to_half_precision(&self) -> Self {
        Self {
            lstm: self.lstm.to_half_precision(),
            ..self.clone()
        }
    }

    /// Sizes and limits.
    pub fn spec(&self) -> &LowLevelSpec {
        &self.spec
    }

    /// A zero state sized for these weights.
    pub fn zero_state(&self) -> LowLevelState {
        LowLevelState {
            lstm: self.lstm.zero_state(),
            input: vec![0.0; self.spec.lstm_inputs()],
            head_input: vec![0.0; self.spec.hidden + 2],
        }
    }

    /// One control step: features of the current frame (`depth` holds the depth features,
    /// then the scan's bands), the current sub-goal (0 forward,
    /// 1 left, 2 right, 3 stop phase, 4 none) and the previous command [m/s, rad/s].
    /// Allocates nothing.
    pub fn step(
        &self,
        state: &mut LowLevelState,
        rgb: &[f32],
        depth: &[f32],
        subgoal: usize,
        previous: [f32; 2],
    ) -> Result<LowLevelOutput, InputError> {
        let s = &self.spec;
        for (input, found, expected) in [
            ("rgb", rgb.len(), s.rgb_features),
            ("depth", depth.len(), s.depth_inputs()),
        ] {
            if found != expected {
                return Err(InputError {
                    input,
                    found,
                    expected,
                });
            }
        }
        if subgoal >= SUBGOALS {
            return Err(InputError {
                input: "subgoal",
                found: subgoal,
                expected: SUBGOALS,
            });
        }
        let (a, rest) = state.input.split_at_mut(s.rgb_features);
        let (b, e) = rest.split_at_mut(s.depth_inputs());
        a.copy_from_slice(rgb);
        b.copy_from_slice(depth);
        e.copy_from_slice(&self.embedding[subgoal * s.embedding..(subgoal + 1) * s.embedding]);
        let h = self.lstm.step(&mut state.lstm, &state.input);
        state.head_input[..s.hidden].copy_from_slice(h);
        state.head_input[s.hidden] = previous[0] / s.v_max;
        state.head_input[s.hidden + 1] = previous[1] / s.w_max;
        let (mut action, mut stop) = ([0.0f32; 2], [0.0f32; 1]);
        self.action_head.forward(&state.head_input, &mut action);
        self.stop_head.forward(&state.head_input, &mut stop);
        Ok(LowLevelOutput {
            linear: tanh(action[0]) * s.v_max,
            angular: tanh(action[1]) * s.w_max,
            stop_prob: sigmoid(stop[0]),
        })
    }
}

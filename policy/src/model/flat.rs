//! The flat agents: one network from the instruction and the frames straight to (v, ω, stop),
//! with no sub-goal between them. They run in the reasoner and send their command in
//! `SubGoal`; the controller only passes it through its safety stage.
//!
//! - **Seq2Seq**: an LSTM over the instruction's word embeddings, mean-pooled over the words;
//!   a decoder LSTM over [instruction, global RGB, global depth, previous (v, ω)].
//! - **Progress Monitor**: Seq2Seq with a head that regresses the share of the episode done,
//!   trained as an auxiliary loss.
//! - **Cross-Modal Attention**: a bidirectional instruction LSTM; a first LSTM over the
//!   global visual features and the previous command whose state attends to the words, the
//!   words' context attending in turn to the RGB and the depth grids; a second LSTM over all
//!   of it.
//! - **HCM flattened** (the `hcm_flat` ablation): the HCM high level, still supervised with
//!   the oracle's sub-goals, whose LSTM state drives (v, ω, stop) itself instead of a low
//!   level.
//!
//! Parameter names: `rgb_encoder.*`, `depth_encoder.*` and `flat.*`.

use candle_core::{D, DType, Device, IndexOp, Result, Tensor};
use candle_nn::rnn::{LSTM, LSTMConfig, LSTMState, RNN};
use candle_nn::{Embedding, Linear, Module, VarBuilder, embedding, linear};

use super::attention::{Dropout, masked_mean};
use super::encoders::{Encoded, GRID_CHANNELS, VisualEncoder};
use super::hcm::{Carried, WindowInputs, WindowOutputs, depth_tensor, rgb_tensor};
use super::high_level::{Frames, HighLevel, HighLevelDims};
use crate::rt::weights::TensorFile;

/// Which flat agent.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FlatKind {
    Seq2Seq,
    ProgressMonitor,
    CrossModal,
    HcmFlat,
}

impl FlatKind {
    /// The agent's name in config files and weight files.
    pub fn name(self) -> &'static str {
        match self {
            Self::Seq2Seq => "seq2seq",
            Self::ProgressMonitor => "pm",
            Self::CrossModal => "cma",
            Self::HcmFlat => "hcm_flat",
        }
    }

    pub fn from_name(name: &str) -> Option<Self> {
        [
            Self::Seq2Seq,
            Self::ProgressMonitor,
            Self::CrossModal,
            Self::HcmFlat,
        ]
        .into_iter()
        .find(|k| k.name() == name)
    }
}

/// The sizes of a flat agent. `high` gives the word embedding (`d_model`), the LSTM width
/// (`hidden`) and the global visual features; the cross-modal blocks only for `hcm_flat`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FlatDims {
    pub kind: FlatKind,
    pub high: HighLevelDims,
    /// The speed limits the tanh outputs are scaled to [m/s, rad/s].
    pub v_max: f32,
    pub w_max: f32,
    /// The previous command is an input. Taught with the expert's, which the next command
    /// almost repeats, a flat agent learns to copy it, and from rest it stays at rest.
    pub feeds_previous_command: bool,
}

/// The metadata keys a flat agent's file records beside the high level's.
const LIMIT_KEYS: [&str; 2] = ["v_max", "w_max"];

/// Whether the previous command is an input; a file without it is from before it was optional.
const FEEDS_PREVIOUS_COMMAND_KEY: &str = "feeds_previous_command";

/// How the instruction reaches the decoder.
#[derive(Debug)]
enum Body {
    /// Seq2Seq and PM.
    Pooled(Box<Pooled>),
    CrossModal(Box<CrossModal>),
    Hcm(Box<HighLevel>),
}

#[derive(Debug)]
struct Pooled {
    words: Embedding,
    encoder: LSTM,
    decoder: LSTM,
}

#[derive(Debug)]
struct CrossModal {
    words: Embedding,
    forward: LSTM,
    backward: LSTM,
    /// The decoder's state as the query over the words, and the words' context as the query
    /// over the grid cells.
    text_query: Linear,
    rgb_cells: Linear,
    depth_cells: Linear,
    visual_query: Linear,
    first: LSTM,
    second: LSTM,
}

/// A flat agent's instruction, encoded once: it does not change within an episode, so the
/// reasoner encodes it at the episode's start instead of at every step.
#[derive(Debug)]
pub struct EncodedInstruction(Encoding);

#[derive(Debug)]
enum Encoding {
    /// The mean-pooled words `[B, H]`.
    Pooled(Tensor),
    /// The words both ways `[B, L, H]`, and which are not padding `[B, L]`.
    CrossModal {
        words: Tensor,
        mask: Tensor,
    },
    Hcm(super::high_level::Instruction),
}

/// A flat agent's modules.
#[derive(Debug)]
pub struct Flat {
    pub dims: FlatDims,
    pub encoder: VisualEncoder,
    body: Body,
    /// (v, ω) and the stop logit from the last LSTM state and the previous command.
    head: Linear,
    progress: Option<Linear>,
}

fn lstm(inputs: usize, hidden: usize, vb: VarBuilder<'_>) -> Result<LSTM> {
    candle_nn::lstm(inputs, hidden, LSTMConfig::default(), vb)
}

/// Scaled dot-product attention of one query per row `[N, H]` over `keys` `[N, K, H]`, the
/// keys `mask` `[N, K]` zeroes (when given) left out: the context `[N, H]`.
fn attend(query: &Tensor, keys: &Tensor, mask: Option<&Tensor>) -> Result<Tensor> {
    let h = query.dim(D::Minus1)?;
    let scores = keys
        .matmul(&query.unsqueeze(2)?.contiguous()?)?
        .squeeze(2)?
        .affine(1.0 / (h as f64).sqrt(), 0.0)?;
    let scores = match mask {
        Some(m) => (scores + m.affine(1e9, -1e9)?)?,
        None => scores,
    };
    let weights = candle_nn::ops::softmax_last_dim(&scores)?;
    weights.unsqueeze(1)?.matmul(keys)?.squeeze(1)
}

/// Runs `lstm` over `x` `[B, T, in]` from `init`: the outputs `[B, T, H]` and the last state.
fn run(lstm: &LSTM, x: &Tensor, init: Option<&LSTMState>) -> Result<(Tensor, LSTMState)> {
    let b = x.dim(0)?;
    let states = match init {
        Some(s) => lstm.seq_init(x, s)?,
        None => lstm.seq(x)?,
    };
    let last = match states.last() {
        Some(s) => s.clone(),
        None => lstm.zero_state(b)?,
    };
    Ok((lstm.states_to_tensor(&states)?, last))
}

/// Per lane of `tokens` `[B, L]`, the positions of its words in reverse and then of its
/// padding: `[B, L]`, its own inverse.
fn reverse_words(tokens: &Tensor) -> Result<Tensor> {
    let (b, l) = tokens.dims2()?;
    let ids = tokens.flatten_all()?.to_vec1::<u32>()?;
    let mut order = Vec::with_capacity(b * l);
    for lane in ids.chunks(l) {
        let n = lane.iter().rposition(|&t| t != 0).map_or(0, |i| i + 1);
        order.extend((0..n as u32).rev());
        order.extend(n as u32..l as u32);
    }
    Tensor::from_vec(order, (b, l), tokens.device())
}

/// `x` `[B, ...]` repeated for each of `t` steps: `[B·T, ...]`, sequence-major.
fn per_step(x: &Tensor, t: usize) -> Result<Tensor> {
    let mut dims = x.dims().to_vec();
    dims.insert(1, t);
    let n = dims[0] * t;
    let mut out = vec![n];
    out.extend_from_slice(&dims[2..]);
    x.unsqueeze(1)?.broadcast_as(dims)?.reshape(out)
}

impl Flat {
    pub fn new(dims: FlatDims, vb: VarBuilder<'_>) -> Result<Self> {
        let h = dims.high;
        let (d, hidden) = (h.d_model, h.hidden);
        let visual = h.rgb + h.depth;
        let f = vb.pp("flat");
        let body = match dims.kind {
            FlatKind::Seq2Seq | FlatKind::ProgressMonitor => Body::Pooled(Box::new(Pooled {
                words: embedding(h.vocabulary, d, f.pp("words"))?,
                encoder: lstm(d, hidden, f.pp("instruction"))?,
                decoder: lstm(hidden + visual + 2, hidden, f.pp("decoder"))?,
            })),
            FlatKind::CrossModal => Body::CrossModal(Box::new(CrossModal {
                words: embedding(h.vocabulary, d, f.pp("words"))?,
                forward: lstm(d, hidden / 2, f.pp("instruction_forward"))?,
                backward: lstm(d, hidden - hidden / 2, f.pp("instruction_backward"))?,
                text_query: linear(hidden, hidden, f.pp("text_query"))?,
                rgb_cells: linear(GRID_CHANNELS, hidden, f.pp("rgb_cells"))?,
                depth_cells: linear(GRID_CHANNELS, hidden, f.pp("depth_cells"))?,
                visual_query: linear(hidden, hidden, f.pp("visual_query"))?,
                first: lstm(visual + 2, hidden, f.pp("state"))?,
                second: lstm(4 * hidden + 2, hidden, f.pp("decoder"))?,
            })),
            FlatKind::HcmFlat => Body::Hcm(Box::new(HighLevel::new(h, None, f.pp("high"))?)),
        };
        Ok(Self {
            dims,
            encoder: VisualEncoder::new(h.rgb, h.depth, None, vb.clone())?,
            body,
            head: linear(hidden + 2, 3, f.pp("head"))?,
            progress: match dims.kind {
                FlatKind::ProgressMonitor => Some(linear(hidden, 1, f.pp("progress"))?),
                _ => None,
            },
        })
    }

    /// One window of `B` lanes, as [`super::hcm::Hcm::forward_window`]: the sub-goal inputs
    /// are read only by `hcm_flat`, and the oracle's sub-goal by none.
    pub fn forward_window(
        &self,
        x: &WindowInputs<'_>,
        carried: &Carried,
        dropout: &mut Dropout<'_>,
    ) -> Result<(WindowOutputs, Carried)> {
        let instruction = self.encode_instruction(x.tokens)?;
        self.forward_encoded(x, &instruction, carried, dropout)
    }

    /// The instruction `tokens` `[B, L]` as the body reads it.
    pub fn encode_instruction(&self, tokens: &Tensor) -> Result<EncodedInstruction> {
        let tokens = &super::known_tokens(tokens, self.dims.high.vocabulary)?;
        let encoding = match &self.body {
            Body::Pooled(p) => {
                let mask = tokens.ne(0u32)?.to_dtype(DType::F32)?;
                let (words_h, _) = run(&p.encoder, &p.words.forward(tokens)?, None)?;
                Encoding::Pooled(masked_mean(&words_h, &mask)?)
            }
            Body::CrossModal(c) => {
                let (words, mask) = c.words(tokens)?;
                Encoding::CrossModal { words, mask }
            }
            Body::Hcm(high) => Encoding::Hcm(high.instruction(tokens)?),
        };
        Ok(EncodedInstruction(encoding))
    }

    /// [`Self::forward_window`] with the window's instruction encoded already (`x.tokens`
    /// unread).
    pub fn forward_encoded(
        &self,
        x: &WindowInputs<'_>,
        instruction: &EncodedInstruction,
        carried: &Carried,
        dropout: &mut Dropout<'_>,
    ) -> Result<(WindowOutputs, Carried)> {
        let (b, t) = x.subgoal.dims2()?;
        // Left out, the input keeps its place as zeros, so the layout is one either way.
        let previous = if self.dims.feeds_previous_command {
            x.previous_action.clone()
        } else {
            x.previous_action.zeros_like()?
        };
        let rgb = match x.rgb_map {
            Some(map) => self.encoder.rgb.forward_map(map)?,
            None => self.encoder.rgb.forward(x.rgb)?,
        };
        let depth = self.encoder.depth.forward(x.depth)?;
        let visual = Tensor::cat(&[&rgb.global, &depth.global], 1)?.reshape((b, t, ()))?;
        let first = carried.low.as_ref().and_then(|s| s.first());
        let second = carried.low.as_ref().and_then(|s| s.get(1));
        let mut logits = None;
        let (h, last) = match (&self.body, &instruction.0) {
            (Body::Pooled(p), Encoding::Pooled(pooled)) => {
                let pooled = per_step(pooled, t)?.reshape((b, t, ()))?;
                let input = Tensor::cat(&[&pooled, &visual, &previous], 2)?;
                let (h, s) = run(&p.decoder, &input, first)?;
                (h, vec![s])
            }
            (Body::CrossModal(c), Encoding::CrossModal { words, mask }) => {
                let words = (words, mask);
                let (h, states) = c.forward(
                    x,
                    words,
                    (&visual, &previous),
                    &rgb,
                    &depth,
                    [first, second],
                )?;
                (h, states)
            }
            (Body::Hcm(high), Encoding::Hcm(text)) => {
                let frames = Frames {
                    rgb: &rgb,
                    depth: &depth,
                    odometry: None,
                    map: None,
                };
                let (h, s) =
                    high.hidden_sequence(text, &frames, x.previous_subgoal, first, dropout)?;
                logits = Some(high.logits(&h)?);
                (h, vec![s])
            }
            _ => {
                return Err(candle_core::Error::Msg(
                    "an instruction encoded by another kind of flat agent".into(),
                ));
            }
        };
        let out = self.head.forward(&Tensor::cat(&[&h, &previous], 2)?)?;
        let progress = match &self.progress {
            Some(p) => Some(candle_nn::ops::sigmoid(&p.forward(&h)?)?),
            None => None,
        };
        Ok((
            WindowOutputs {
                logits,
                action: out.narrow(2, 0, 2)?.tanh()?,
                stop: out.narrow(2, 2, 1)?,
                progress,
                lookahead: None,
            },
            Carried {
                high: None,
                low: Some(last),
                previous: None,
            },
        ))
    }

    pub fn limits(&self) -> [f32; 2] {
        [self.dims.v_max, self.dims.w_max]
    }
}

impl CrossModal {
    /// The instruction's words `[B, L]` read both ways `[B, L, H]`, and which are not
    /// padding `[B, L]`.
    fn words(&self, tokens: &Tensor) -> Result<(Tensor, Tensor)> {
        // The backward direction reads each lane's words last to first with its padding
        // still after them, so no lane's features depend on another's length; the attention
        // masks the padding out.
        let embedded = self.words.forward(tokens)?;
        let reversed = reverse_words(tokens)?;
        let flip = |t: &Tensor| -> Result<Tensor> {
            let idx = reversed
                .unsqueeze(2)?
                .broadcast_as(t.dims())?
                .contiguous()?;
            t.gather(&idx, 1)
        };
        let (fw, _) = run(&self.forward, &embedded, None)?;
        let (bw, _) = run(&self.backward, &flip(&embedded)?, None)?;
        let words = Tensor::cat(&[fw, flip(&bw)?], 2)?;
        Ok((words, tokens.ne(0u32)?.to_dtype(DType::F32)?))
    }

    /// `words`: from [`Self::words`]; `inputs`: the global visual features and the previous
    /// command `[B, T, 2]`; `carried`: the state and decoder LSTMs' states from the window
    /// before.
    fn forward(
        &self,
        x: &WindowInputs<'_>,
        words: (&Tensor, &Tensor),
        (visual, previous): (&Tensor, &Tensor),
        rgb: &Encoded,
        depth: &Encoded,
        carried: [Option<&LSTMState>; 2],
    ) -> Result<(Tensor, Vec<LSTMState>)> {
        let [first, second] = carried;
        let (b, t) = x.subgoal.dims2()?;
        let n = b * t;
        let mask = per_step(words.1, t)?;
        let words = per_step(words.0, t)?;

        let state_in = Tensor::cat(&[visual, previous], 2)?;
        let (state, s1) = run(&self.first, &state_in, first)?;
        let state = state.reshape((n, ()))?;
        let text = attend(&self.text_query.forward(&state)?, &words, Some(&mask))?;
        let cells = |e: &Encoded, proj: &Linear| -> Result<Tensor> {
            // [N, C, S, S] → [N, S·S, C], contiguous (see the high level's keys).
            proj.forward(&e.grid.flatten_from(2)?.transpose(1, 2)?.contiguous()?)
        };
        let query = self.visual_query.forward(&text)?;
        let rgb_context = attend(&query, &cells(rgb, &self.rgb_cells)?, None)?;
        let depth_context = attend(&query, &cells(depth, &self.depth_cells)?, None)?;
        let decoder_in = Tensor::cat(
            &[
                state,
                text,
                rgb_context,
                depth_context,
                previous.reshape((n, 2))?,
            ],
            1,
        )?
        .reshape((b, t, ()))?;
        let (h, s2) = run(&self.second, &decoder_in, second)?;
        Ok((h, vec![s1, s2]))
    }
}

/// Writes a flat agent's sizes into a file's metadata.
pub fn write_flat_metadata(file: &mut TensorFile, dims: &FlatDims) {
    super::hcm::write_high_metadata(file, &dims.high);
    file.metadata
        .insert("agent".into(), dims.kind.name().to_owned());
    for (k, v) in LIMIT_KEYS.iter().zip([dims.v_max, dims.w_max]) {
        file.metadata.insert((*k).to_owned(), v.to_string());
    }
    file.metadata.insert(
        FEEDS_PREVIOUS_COMMAND_KEY.into(),
        u8::from(dims.feeds_previous_command).to_string(),
    );
}

/// What a flat agent decides at one observation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FlatDecision {
    /// `[v, ω, stop probability]` [m/s, rad/s, 1].
    pub command: [f32; 3],
    /// The sub-goal it chose, for `hcm_flat` (0 forward, 1 left, 2 right, 3 stop phase).
    pub subgoal: Option<usize>,
}

/// A flat agent as the reasoner runs it, one observation at a time: the training path at
/// one lane and one step, so it decides exactly as it trained.
#[derive(Debug)]
pub struct FlatReasoner {
    model: Flat,
    device: Device,
    carried: Carried,
    /// The episode's tokens, and their encoding.
    instruction: Option<(Tensor, EncodedInstruction)>,
    previous_subgoal: u32,
    previous: [f32; 2],
}

impl FlatReasoner {
    /// From the tensors and metadata of a flat agent's file.
    pub fn from_file(file: &TensorFile) -> Result<Self> {
        let device = Device::Cpu;
        let msg = |e: String| candle_core::Error::Msg(e);
        let agent = file.metadata.get("agent").cloned().unwrap_or_default();
        let kind = FlatKind::from_name(&agent)
            .ok_or_else(|| msg(format!("weights of the {agent:?} agent, not a flat one")))?;
        let high = super::hcm::read_high_metadata(file)?;
        let limit = |k: &str| file.meta::<f32>(k).map_err(|e| msg(e.to_string()));
        let dims = FlatDims {
            kind,
            high,
            v_max: limit(LIMIT_KEYS[0])?,
            w_max: limit(LIMIT_KEYS[1])?,
            feeds_previous_command: super::hcm::meta_flag(file, FEEDS_PREVIOUS_COMMAND_KEY, true)?,
        };
        let vb = VarBuilder::from_tensors(
            super::hcm::file_tensors(file, &device)?,
            DType::F32,
            &device,
        );
        Ok(Self {
            model: Flat::new(dims, vb)?,
            device,
            carried: Carried::default(),
            instruction: None,
            previous_subgoal: crate::rt::low_level::NO_SUBGOAL as u32,
            previous: [0.0; 2],
        })
    }

    pub fn dims(&self) -> FlatDims {
        self.model.dims
    }

    /// A new episode with its instruction's tokens (padding 0 may follow them).
    pub fn start_episode(&mut self, tokens: &[u32]) -> Result<()> {
        let words = super::hcm::instruction_words(tokens);
        let tokens = Tensor::from_slice(words, (1, words.len()), &self.device)?;
        let encoded = self.model.encode_instruction(&tokens)?;
        self.instruction = Some((tokens, encoded));
        self.carried = Carried::default();
        self.previous_subgoal = crate::rt::low_level::NO_SUBGOAL as u32;
        self.previous = [0.0; 2];
        Ok(())
    }

    /// The command for one `h × w` frame: RGB bytes and depth in metres.
    pub fn observe(
        &mut self,
        rgb: &[u8],
        depth_m: &[f32],
        h: usize,
        w: usize,
    ) -> Result<FlatDecision> {
        let Some((tokens, encoded)) = &self.instruction else {
            return Err(candle_core::Error::Msg(
                "observe before start_episode".into(),
            ));
        };
        let d = &self.device;
        let [v_max, w_max] = self.model.limits();
        let previous = [self.previous[0] / v_max, self.previous[1] / w_max];
        let sub = Tensor::from_slice(&[self.previous_subgoal], (1, 1), d)?;
        let inputs = WindowInputs {
            rgb: &rgb_tensor(rgb, 1, h, w, d)?,
            depth: &depth_tensor(depth_m, 1, h, w, d)?,
            rgb_map: None,
            depth_scan: None,
            tokens,
            subgoal: &sub,
            previous_subgoal: &sub,
            previous_action: &Tensor::from_slice(&previous, (1, 1, 2), d)?,
            odometry: None,
            map: None,
            own_previous: None,
            low_level_own: None,
            period: 1,
        };
        let (out, next) =
            self.model
                .forward_encoded(&inputs, encoded, &self.carried, &mut Dropout::off())?;
        self.carried = next;
        let subgoal = match &out.logits {
            Some(logits) => {
                let p = candle_nn::ops::softmax_last_dim(&logits.i((0, 0))?)?.to_vec1::<f32>()?;
                let g = super::hcm::argmax(&p);
                self.previous_subgoal = g as u32;
                Some(g)
            }
            None => None,
        };
        let a = out.action.flatten_all()?.to_vec1::<f32>()?;
        let stop = candle_nn::ops::sigmoid(&out.stop)?
            .flatten_all()?
            .to_vec1::<f32>()?;
        self.previous = [a[0] * v_max, a[1] * w_max];
        Ok(FlatDecision {
            command: [self.previous[0], self.previous[1], stop[0]],
            subgoal,
        })
    }
}

#[cfg(test)]
mod tests;

//! The HCM high level: the instruction's tokens (learned word embeddings plus a sinusoidal
//! position code) as queries, cross-attending to the RGB grid and, with separate weights, to
//! the depth grid; the two contexts mean-pooled over the tokens, with the global RGB and
//! depth features and the previous sub-goal, into an LSTM; logits over the four sub-goals.
//!
//! With `instruction_attention`, the LSTM's state from the step before attends over the
//! tokens instead: the contexts are pooled with its weights, and the words it attends to are
//! an input beside them, so the LSTM can tell which part of the route it is on; a mean keeps
//! no word's place. The LSTM then runs step by step.
//!
//! With `odometry`, each step's pose in the start frame and the ticks elapsed
//! ([`super::odometry`]) are an LSTM input beside what it sees.
//!
//! With `top_down`, the tokens also attend, with their own weights, to the cells of a
//! top-down memory of what the robot has seen where ([`super::top_down`]), a third context.
//!
//! With `attention_match`, each token's context carries how well it matched what it attended
//! to, a value a head ([`CrossAttentionBlock::forward_matched`]), so the LSTM can tell the
//! grey sofa in view from none.
//!
//! With `goal_query`, a learned query of the high level's own, which no state moves,
//! attends over the tokens once an episode, and pools each token's contexts with its weights
//! as a further input: the goal's words ("stop by the grey sofa") held against the frames and
//! the memory at every step, whatever part of the route the LSTM's state attends to.
//!
//! Without vision (the `hcm_novision` ablation) the LSTM sees the pooled instruction and the
//! previous sub-goal only. With early fusion (the `hcm_early_fusion` ablation) each grid cell's
//! RGB and depth channels become one key, and one block attends to the fused grid.

use std::sync::Arc;

use candle_core::{D, Result, Tensor};
use candle_nn::rnn::{LSTM, LSTMConfig, LSTMState, RNN};
use candle_nn::{Embedding, Linear, Module, VarBuilder, embedding, linear};

use super::attention::{CrossAttentionBlock, Dropout, masked_mean, position_code};
use super::encoders::{Encoded, GRID_CHANNELS, GRID_SIDE, RgbEncoder};
use super::hcm::choices_of;
use super::lookahead::LOOKAHEAD;
use super::odometry::ODOMETRY;
use super::pretrained::minilm::{self, MiniLm};
use super::top_down::{MAP_CELLS, MapSpec};
use crate::rt::depth_scan::ScanSpec;
use crate::rt::low_level::{NO_SUBGOAL, SUBGOALS};

/// The four sub-goals the high level chooses among: forward, left, right, stop phase.
pub const CHOICES: usize = 4;

/// The name under `high.` of the progress head's parameters.
pub const PROGRESS_HEAD: &str = "progress";

/// The name under `high.` of the look-ahead head's parameters.
pub const LOOKAHEAD_HEAD: &str = "lookahead";

/// The sizes of a high level.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HighLevelDims {
    /// Words of the vocabulary, padding and unknown included.
    pub vocabulary: usize,
    pub d_model: usize,
    pub heads: usize,
    pub ff: usize,
    /// LSTM width.
    pub hidden: usize,
    /// Global visual features (those the low level also takes).
    pub rgb: usize,
    pub depth: usize,
    /// Embedding of the previous sub-goal.
    pub embedding: usize,
    /// The cross-modal attention and the global features are used (not the no-vision
    /// ablation).
    pub vision: bool,
    /// One block over the fused RGB-D grid instead of one per modality.
    pub early_fusion: bool,
    /// The previous sub-goal is an input. Taught with the oracle's, which repeats the one
    /// before on 92% of the steps, the high level learns to copy it, and driving on its own
    /// choices it then holds one forever; without it the high level must look.
    pub feeds_previous: bool,
    /// The RGB grid is frozen MobileNetV2's (1280 channels a cell), not the small CNN's.
    pub pretrained_rgb: bool,
    /// The instruction is read through frozen MiniLM (its WordPiece ids in, its 384-wide
    /// token features projected to `d_model`), not through learned word embeddings.
    pub pretrained_text: bool,
    /// A head on the LSTM estimates the share of the episode done (the Progress Monitor's
    /// auxiliary task), which the reasoner may lean on to enter the stop phase.
    pub progress_head: bool,
    /// A head on the LSTM estimates where the expert will be a little later
    /// ([`super::lookahead`]), an auxiliary task only: driving does not read it.
    pub lookahead_head: bool,
    /// The contexts are pooled over the tokens by the LSTM state's attention, not averaged.
    pub instruction_attention: bool,
    /// The robot's motion since the episode's start ([`super::odometry`]) is an input.
    pub odometry: bool,
    /// The tokens attend to a top-down memory ([`super::top_down`]) of depth frames,
    /// projected with this spec's camera and keeping what it says; `None` without one.
    /// Needs vision.
    pub top_down: Option<MapSpec>,
    /// Each token's context carries how well it matched the grid, a value a head.
    pub attention_match: bool,
    /// A learned query of its own pools the tokens' contexts as a further input, beside the
    /// LSTM state's. Needs `instruction_attention` and vision.
    pub goal_query: bool,
    /// The reasoner sends its low level a range scan of each frame ([`crate::rt::depth_scan`])
    /// after the global depth features; `None` sends none. The high level itself does not
    /// read it.
    pub depth_scan: Option<ScanSpec>,
}

/// What the high level is given at each of `B·T` steps, in sequence-major order.
#[derive(Debug, Clone, Copy)]
pub struct Frames<'a> {
    pub rgb: &'a Encoded,
    pub depth: &'a Encoded,
    /// `[B, T, ODOMETRY]` or `[B·T, ODOMETRY]`, which a high level with
    /// [`HighLevelDims::odometry`] requires and any other ignores.
    pub odometry: Option<&'a Tensor>,
    /// `[B·T, MAP_CELLS, MapSpec::channels]` the top-down memory around the robot, which a high
    /// level with [`HighLevelDims::top_down`] requires and any other ignores.
    pub map: Option<&'a Tensor>,
}

/// The instruction encoded once per episode: `[B, L, d]` features and the `[B, L]` token
/// mask.
#[derive(Debug, Clone)]
pub struct Instruction {
    pub features: Tensor,
    pub mask: Tensor,
}

/// The high level's modules.
#[derive(Debug, Clone)]
pub struct HighLevel {
    dims: HighLevelDims,
    text: Text,
    grids: Grids,
    cell_code: Tensor,
    previous: Embedding,
    lstm: LSTM,
    head: Linear,
    progress: Option<Linear>,
    lookahead: Option<Linear>,
    /// The LSTM state's query over the tokens, with `instruction_attention`.
    query: Option<Linear>,
    /// The tokens' attention to the top-down memory, with `top_down`.
    map: Option<MapAttention>,
    /// `[1, d]` the query no state moves, with `goal_query`.
    goal_query: Option<Tensor>,
}

/// The top-down memory's cells as keys, each with its place's code, and the block that
/// attends to them.
#[derive(Debug, Clone)]
struct MapAttention {
    cells: Linear,
    code: Tensor,
    block: CrossAttentionBlock,
}

/// What the instruction and the frames give the LSTM at each of `T` steps, before the
/// previous sub-goal's embedding.
enum Seen {
    /// `[B, T, X]`, pooled by the mean over the tokens.
    Pooled(Tensor),
    /// Per-token, pooled at each step by the LSTM state's attention.
    Tokens {
        /// `[B, T, L, d]` each cross-modal block's outputs.
        contexts: Vec<Tensor>,
        /// `[B, T, G]` the global visual features; `None` without vision.
        globals: Option<Tensor>,
        /// `[B, T, ODOMETRY]`; `None` without odometry.
        odometry: Option<Tensor>,
        /// `[B, 1, L]` the goal query's weights over the tokens; `None` without one.
        goal: Option<Tensor>,
    },
}

/// What turns the instruction's ids into token features.
#[derive(Debug, Clone)]
enum Text {
    /// Word embeddings over the dataset's vocabulary.
    Learned(Embedding),
    /// Frozen MiniLM over WordPiece ids, and a learned projection of its features.
    Frozen {
        minilm: Arc<MiniLm>,
        projection: Linear,
    },
}

/// The grid cells as keys, and the blocks that attend to them.
#[derive(Debug, Clone)]
enum Grids {
    Separate {
        rgb_cells: Linear,
        depth_cells: Linear,
        rgb_block: CrossAttentionBlock,
        depth_block: CrossAttentionBlock,
    },
    Fused {
        cells: Linear,
        block: CrossAttentionBlock,
    },
}

impl HighLevel {
    /// The high level of `dims`, reading the instruction through `minilm` when the dims say
    /// so (which then must be given).
    pub fn new(
        dims: HighLevelDims,
        minilm: Option<&Arc<MiniLm>>,
        vb: VarBuilder<'_>,
    ) -> Result<Self> {
        let d = dims.d_model;
        let cells = GRID_SIDE * GRID_SIDE;
        let contexts = if dims.early_fusion { 1 } else { 2 } + usize::from(dims.top_down.is_some());
        let context = d + if dims.attention_match { dims.heads } else { 0 };
        if dims.goal_query && !(dims.vision && dims.instruction_attention) {
            return Err(candle_core::Error::Msg(
                "a goal query pools the contexts beside the LSTM state's attention; the high \
                 level has no such contexts without vision and instruction attention"
                    .into(),
            ));
        }
        let pooled_contexts = if dims.goal_query { 2 } else { 1 } * contexts;
        let inputs = match (dims.vision, dims.instruction_attention) {
            // The attended words beside the contexts.
            (true, true) => pooled_contexts * context + d + dims.rgb + dims.depth + dims.embedding,
            (true, false) => contexts * context + dims.rgb + dims.depth + dims.embedding,
            (false, _) => d + dims.embedding,
        } + if dims.odometry { ODOMETRY } else { 0 };
        let rgb_channels = RgbEncoder::cell_channels(dims.pretrained_rgb);
        let block = |name: &str| CrossAttentionBlock::new(d, dims.heads, dims.ff, vb.pp(name));
        let grids = if dims.early_fusion {
            Grids::Fused {
                cells: linear(rgb_channels + GRID_CHANNELS, d, vb.pp("fused_cells"))?,
                block: block("fused_attention")?,
            }
        } else {
            Grids::Separate {
                rgb_cells: linear(rgb_channels, d, vb.pp("rgb_cells"))?,
                depth_cells: linear(GRID_CHANNELS, d, vb.pp("depth_cells"))?,
                rgb_block: block("rgb_attention")?,
                depth_block: block("depth_attention")?,
            }
        };
        let text = match (dims.pretrained_text, minilm) {
            (false, _) => Text::Learned(embedding(dims.vocabulary, d, vb.pp("words"))?),
            (true, Some(m)) => Text::Frozen {
                minilm: Arc::clone(m),
                projection: linear(minilm::FEATURES, d, vb.pp("text_projection"))?,
            },
            (true, None) => {
                return Err(candle_core::Error::Msg(
                    "the high level reads the instruction through MiniLM and none was loaded"
                        .into(),
                ));
            }
        };
        Ok(Self {
            dims,
            text,
            grids,
            cell_code: vb.get((cells, d), "cell_code")?,
            previous: embedding(SUBGOALS, dims.embedding, vb.pp("previous_subgoal"))?,
            lstm: candle_nn::lstm(inputs, dims.hidden, LSTMConfig::default(), vb.pp("lstm"))?,
            head: linear(dims.hidden, CHOICES, vb.pp("head"))?,
            progress: dims
                .progress_head
                .then(|| linear(dims.hidden, 1, vb.pp(PROGRESS_HEAD)))
                .transpose()?,
            lookahead: dims
                .lookahead_head
                .then(|| linear(dims.hidden, LOOKAHEAD, vb.pp(LOOKAHEAD_HEAD)))
                .transpose()?,
            query: dims
                .instruction_attention
                .then(|| linear(dims.hidden, d, vb.pp("instruction_query")))
                .transpose()?,
            goal_query: dims
                .goal_query
                .then(|| vb.get((1, d), "goal_query"))
                .transpose()?,
            map: match (dims.top_down, dims.vision) {
                (None, _) => None,
                (Some(spec), true) => Some(MapAttention {
                    cells: linear(spec.channels(), d, vb.pp("map_cells"))?,
                    code: vb.get((MAP_CELLS, d), "map_code")?,
                    block: block("map_attention")?,
                }),
                (Some(_), false) => {
                    return Err(candle_core::Error::Msg(
                        "a top-down memory is attended to beside the frames; the high level \
                         without vision has none"
                            .into(),
                    ));
                }
            },
        })
    }

    pub fn dims(&self) -> HighLevelDims {
        self.dims
    }

    /// Encodes `tokens` `[B, L]`, 0 being padding: the dataset's word indices (those past the
    /// vocabulary read as unknown), or MiniLM's WordPiece ids when it reads the instruction.
    pub fn instruction(&self, tokens: &Tensor) -> Result<Instruction> {
        let (_, l) = tokens.dims2()?;
        let (ids, features) = match &self.text {
            Text::Learned(words) => {
                let ids = super::known_tokens(tokens, self.dims.vocabulary)?;
                let scale = (self.dims.d_model as f64).sqrt();
                let features = (words.forward(&ids)? * scale)?;
                (ids, features)
            }
            Text::Frozen { minilm, projection } => {
                let features = minilm.batch_features(tokens)?.detach();
                (tokens.clone(), projection.forward(&features)?)
            }
        };
        let features =
            features.broadcast_add(&position_code(l, self.dims.d_model, tokens.device())?)?;
        let mask = ids.ne(0u32)?.to_dtype(candle_core::DType::F32)?;
        Ok(Instruction { features, mask })
    }

    /// Logits `[B, T, 4]` for `T` steps of `B` sequences, and the LSTM's last state.
    /// `frames` holds the `B·T` steps' encodings in sequence-major order; `previous` `[B, T]`
    /// holds the sub-goal before each step (row 4 for none).
    pub fn forward_sequence(
        &self,
        text: &Instruction,
        frames: &Frames<'_>,
        previous: &Tensor,
        init: Option<&LSTMState>,
        dropout: &mut Dropout<'_>,
    ) -> Result<(Tensor, LSTMState)> {
        let (h, last) = self.hidden_sequence(text, frames, previous, init, dropout)?;
        Ok((self.logits(&h)?, last))
    }

    /// As [`HighLevel::forward_sequence`], the LSTM outputs `[B, T, hidden]` before the head.
    pub fn hidden_sequence(
        &self,
        text: &Instruction,
        frames: &Frames<'_>,
        previous: &Tensor,
        init: Option<&LSTMState>,
        dropout: &mut Dropout<'_>,
    ) -> Result<(Tensor, LSTMState)> {
        let (b, t) = previous.dims2()?;
        let prev = self.previous_embedding(previous)?.reshape((b, t, ()))?;
        let seen = match self.seen(text, frames, (b, t), dropout)? {
            Seen::Pooled(seen) => seen,
            tokens => {
                let mut state = match init {
                    Some(s) => s.clone(),
                    None => self.lstm.zero_state(b)?,
                };
                let mut hidden = Vec::with_capacity(t);
                for i in 0..t {
                    let x = Tensor::cat(
                        &[
                            self.seen_at(&tokens, text, i, state.h())?,
                            prev.narrow(1, i, 1)?.squeeze(1)?,
                        ],
                        D::Minus1,
                    )?;
                    state = self.lstm.step(&x, &state)?;
                    hidden.push(state.h().clone());
                }
                return Ok((Tensor::stack(&hidden, 1)?, state));
            }
        };
        let x = Tensor::cat(&[seen, prev], D::Minus1)?;
        let states = match init {
            Some(s) => self.lstm.seq_init(&x, s)?,
            None => self.lstm.seq(&x)?,
        };
        let last = match states.last() {
            Some(s) => s.clone(),
            None => self.lstm.zero_state(b)?,
        };
        Ok((self.lstm.states_to_tensor(&states)?, last))
    }

    /// As [`HighLevel::forward_sequence`] for `steps` steps, but each step's previous
    /// sub-goal is the high level's own choice at the step before, picked as the reasoner
    /// picks it ([`choices_of`] at `stop_phase_probability`), so that training sees what
    /// driving feeds it; `first` `[B]` is the one before the window's first step. Gives the LSTM
    /// outputs `[B, T, hidden]` (as [`HighLevel::hidden_sequence`]), its last state and the
    /// window's last choices.
    #[allow(clippy::too_many_arguments)] // forward_sequence's, with what replaces `previous`
    pub fn forward_own_previous(
        &self,
        text: &Instruction,
        frames: &Frames<'_>,
        first: &[u32],
        steps: usize,
        init: Option<&LSTMState>,
        dropout: &mut Dropout<'_>,
        stop_phase_probability: f32,
    ) -> Result<(Tensor, LSTMState, Vec<u32>)> {
        let b = first.len();
        let seen = self.seen(text, frames, (b, steps), dropout)?;
        let mut state = match init {
            Some(s) => s.clone(),
            None => self.lstm.zero_state(b)?,
        };
        let mut previous = first.to_vec();
        let mut hidden = Vec::with_capacity(steps);
        for i in 0..steps {
            let prev = Tensor::from_slice(&previous, b, text.features.device())?;
            let x = Tensor::cat(
                &[
                    self.seen_at(&seen, text, i, state.h())?,
                    self.previous.forward(&prev)?,
                ],
                D::Minus1,
            )?;
            state = self.lstm.step(&x, &state)?;
            previous = choices_of(&self.head.forward(state.h())?, stop_phase_probability)?;
            hidden.push(state.h().clone());
        }
        Ok((Tensor::stack(&hidden, 1)?, state, previous))
    }

    /// The sub-goal logits of LSTM outputs.
    pub fn logits(&self, h: &Tensor) -> Result<Tensor> {
        self.head.forward(h)
    }

    /// The share of the episode done that LSTM outputs `[…, hidden]` estimate, `[…, 1]` in
    /// (0, 1); `None` without a progress head.
    pub fn progress(&self, h: &Tensor) -> Result<Option<Tensor>> {
        self.progress
            .as_ref()
            .map(|p| candle_nn::ops::sigmoid(&p.forward(h)?))
            .transpose()
    }

    /// Where LSTM outputs `[…, hidden]` put the expert a little later, `[…, LOOKAHEAD]` in
    /// [`super::lookahead`]'s units; `None` without a look-ahead head.
    pub fn lookahead(&self, h: &Tensor) -> Result<Option<Tensor>> {
        self.lookahead.as_ref().map(|l| l.forward(h)).transpose()
    }

    /// One step at batch 1 (inference): logits `[4]`, and the share of the episode done when
    /// the high level estimates it.
    pub fn step(
        &self,
        state: &mut LSTMState,
        text: &Instruction,
        frames: &Frames<'_>,
        previous: usize,
    ) -> Result<(Vec<f32>, Option<f32>)> {
        let prev = Tensor::from_slice(&[previous as u32], (1, 1), text.features.device())?;
        let seen = self.seen(text, frames, (1, 1), &mut Dropout::off())?;
        let x = Tensor::cat(
            &[
                self.seen_at(&seen, text, 0, state.h())?,
                self.previous_embedding(&prev)?,
            ],
            D::Minus1,
        )?;
        *state = self.lstm.step(&x, state)?;
        let logits = self
            .head
            .forward(state.h())?
            .flatten_all()?
            .to_vec1::<f32>()?;
        let progress = match self.progress(state.h())? {
            Some(p) => Some(p.flatten_all()?.to_vec1::<f32>()?[0]),
            None => None,
        };
        Ok((logits, progress))
    }

    /// A zero LSTM state for `batch` sequences.
    pub fn zero_state(&self, batch: usize) -> Result<LSTMState> {
        self.lstm.zero_state(batch)
    }

    /// The previous sub-goals' embeddings `[B·T, embedding]` of `previous` `[B, T]`.
    fn previous_embedding(&self, previous: &Tensor) -> Result<Tensor> {
        let (b, t) = previous.dims2()?;
        if self.dims.feeds_previous {
            self.previous.forward(&previous.flatten_all()?)
        } else {
            // The "none" row at every step.
            let none = Tensor::full(NO_SUBGOAL as u32, b * t, previous.device())?;
            self.previous.forward(&none)
        }
    }

    /// What the instruction and the frames give at `T` steps of `B` sequences.
    fn seen(
        &self,
        text: &Instruction,
        frames: &Frames<'_>,
        (b, t): (usize, usize),
        dropout: &mut Dropout<'_>,
    ) -> Result<Seen> {
        let (rgb, depth) = (frames.rgb, frames.depth);
        let odometry = match (self.dims.odometry, frames.odometry) {
            (false, _) => None,
            (true, Some(o)) => Some(o.reshape((b, t, ODOMETRY))?),
            (true, None) => {
                return Err(candle_core::Error::Msg(
                    "the high level reads odometry and none was given".into(),
                ));
            }
        };
        if !self.dims.instruction_attention {
            let seen = self
                .seen_inputs(text, frames, (b, t), dropout)?
                .reshape((b, t, ()))?;
            return Ok(Seen::Pooled(match odometry {
                Some(o) => Tensor::cat(&[seen, o], D::Minus1)?,
                None => seen,
            }));
        }
        if !self.dims.vision {
            return Ok(Seen::Tokens {
                contexts: Vec::new(),
                globals: None,
                odometry,
                goal: None,
            });
        }
        let (_, l, _) = text.features.dims3()?;
        let contexts = self
            .token_contexts(text, frames, dropout)?
            .into_iter()
            .map(|c| c.reshape((b, t, l, ())))
            .collect::<Result<_>>()?;
        let globals = Tensor::cat(&[&rgb.global, &depth.global], D::Minus1)?.reshape((b, t, ()))?;
        let goal = self
            .goal_query
            .as_ref()
            .map(|q| {
                attention_weights(&q.broadcast_as((b, q.dim(1)?))?, &text.features, &text.mask)
            })
            .transpose()?;
        Ok(Seen::Tokens {
            contexts,
            globals: Some(globals),
            odometry,
            goal,
        })
    }

    /// Step `i` of `seen`, `[B, inputs − embedding]`; `h` `[B, hidden]` is the LSTM's output
    /// at the step before, which attends over the tokens when they are not pooled yet.
    fn seen_at(&self, seen: &Seen, text: &Instruction, i: usize, h: &Tensor) -> Result<Tensor> {
        let (contexts, globals, odometry, goal) = match seen {
            Seen::Pooled(x) => return x.narrow(1, i, 1)?.squeeze(1),
            Seen::Tokens {
                contexts,
                globals,
                odometry,
                goal,
            } => (contexts, globals, odometry, goal),
        };
        let query = self.query.as_ref().ok_or_else(|| {
            candle_core::Error::Msg("instruction attention without its query".into())
        })?;
        let weights = attention_weights(&query.forward(h)?, &text.features, &text.mask)?;
        let pool_with = |w: &Tensor, x: &Tensor| w.matmul(&x.contiguous()?)?.squeeze(1);
        let pool = |x: &Tensor| pool_with(&weights, x);
        let at_step = contexts
            .iter()
            .map(|c| c.narrow(1, i, 1)?.squeeze(1))
            .collect::<Result<Vec<_>>>()?;
        let mut parts = at_step.iter().map(pool).collect::<Result<Vec<_>>>()?;
        if let Some(g) = goal {
            for c in &at_step {
                parts.push(pool_with(g, c)?);
            }
        }
        if let Some(g) = globals {
            parts.push(g.narrow(1, i, 1)?.squeeze(1)?);
        }
        parts.push(pool(&text.features)?);
        if let Some(o) = odometry {
            parts.push(o.narrow(1, i, 1)?.squeeze(1)?);
        }
        Tensor::cat(&parts, D::Minus1)
    }

    /// The LSTM inputs but the previous sub-goal's embedding, `[B·T, inputs − embedding]`:
    /// what the instruction and the frames give, the contexts averaged over the tokens.
    fn seen_inputs(
        &self,
        text: &Instruction,
        frames: &Frames<'_>,
        (b, t): (usize, usize),
        dropout: &mut Dropout<'_>,
    ) -> Result<Tensor> {
        let n = b * t;
        let (_, l, _) = text.features.dims3()?;
        let mask = text
            .mask
            .unsqueeze(1)?
            .broadcast_as((b, t, l))?
            .reshape((n, l))?;
        if !self.dims.vision {
            let pooled = masked_mean(&text.features, &text.mask)?;
            let d = pooled.dim(1)?;
            return pooled
                .unsqueeze(1)?
                .broadcast_as((b, t, d))?
                .reshape((n, d));
        }
        let mut parts = self
            .token_contexts(text, frames, dropout)?
            .iter()
            .map(|c| masked_mean(c, &mask))
            .collect::<Result<Vec<_>>>()?;
        parts.extend([frames.rgb.global.clone(), frames.depth.global.clone()]);
        Tensor::cat(&parts, D::Minus1)
    }

    /// Each cross-modal block's outputs, `[B·T, L, d]`: every token of the instruction
    /// attending to each frame's grid, and to the top-down memory when there is one. With
    /// `attention_match`, `[B·T, L, d + heads]`: each output and its match.
    fn token_contexts(
        &self,
        text: &Instruction,
        frames: &Frames<'_>,
        dropout: &mut Dropout<'_>,
    ) -> Result<Vec<Tensor>> {
        let (rgb, depth) = (frames.rgb, frames.depth);
        let attend = |block: &CrossAttentionBlock,
                      keys: &Tensor,
                      dropout: &mut Dropout<'_>|
         -> Result<Tensor> {
            if !self.dims.attention_match {
                return block.forward(&text.features, keys, dropout);
            }
            let (context, matched) = block.forward_matched(&text.features, keys, dropout)?;
            Tensor::cat(&[context, matched], D::Minus1)
        };
        let keys = |grid: &Tensor, cells: &Linear| -> Result<Tensor> {
            // [N, C, S, S] → [N, S·S, C] → [N, S·S, d], each cell with its place's code.
            // Contiguous first: candle's batched matmul misreads a transposed batch past the
            // first item.
            let g = grid.flatten_from(2)?.transpose(1, 2)?.contiguous()?;
            cells.forward(&g)?.broadcast_add(&self.cell_code)
        };
        let mut contexts = match &self.grids {
            Grids::Separate {
                rgb_cells,
                depth_cells,
                rgb_block,
                depth_block,
            } => {
                let r = attend(rgb_block, &keys(&rgb.grid, rgb_cells)?, dropout)?;
                let d = attend(depth_block, &keys(&depth.grid, depth_cells)?, dropout)?;
                vec![r, d]
            }
            Grids::Fused { cells, block } => {
                let grid = Tensor::cat(&[&rgb.grid, &depth.grid], 1)?;
                vec![attend(block, &keys(&grid, cells)?, dropout)?]
            }
        };
        if let Some(m) = &self.map {
            let map = frames.map.ok_or_else(|| {
                candle_core::Error::Msg(
                    "the high level attends to a top-down memory and none was given".into(),
                )
            })?;
            let keys = m.cells.forward(map)?.broadcast_add(&m.code)?;
            contexts.push(attend(&m.block, &keys, dropout)?);
        }
        Ok(contexts)
    }
}

/// The weights `[B, 1, L]` with which `query` `[B, d]` attends over `keys` `[B, L, d]`,
/// none on the tokens `mask` `[B, L]` drops (0 for padding).
pub(crate) fn attention_weights(query: &Tensor, keys: &Tensor, mask: &Tensor) -> Result<Tensor> {
    let (_, _, d) = keys.dims3()?;
    let scores = keys
        .matmul(&query.unsqueeze(D::Minus1)?.contiguous()?)?
        .squeeze(D::Minus1)?
        .affine(1.0 / (d as f64).sqrt(), 0.0)?;
    // Padding scores far below any token's, so the softmax gives it nothing.
    let scores = (scores + ((mask - 1.0)? * 1e9)?)?;
    candle_nn::ops::softmax_last_dim(&scores)?.unsqueeze(1)
}

#[cfg(test)]
mod progress_tests;

#[cfg(test)]
mod lookahead_tests;

#[cfg(test)]
mod attention_tests;

#[cfg(test)]
mod odometry_tests;

#[cfg(test)]
mod top_down_tests;

#[cfg(test)]
mod match_tests;

#[cfg(test)]
mod goal_query_tests;

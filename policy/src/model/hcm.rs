//! The whole HCM agent in candle: the visual encoders, the high level and the low level, as
//! they train together; and the high level with its encoders as the reasoner runs them.
//!
//! Parameter names: `rgb_encoder.*`, `depth_encoder.*` and `high.*` make the reasoner's file
//! (`high_level.safetensors`); the low level's names are `rt`'s, at the root, and make
//! `low_level.safetensors`.

use std::collections::HashMap;

use candle_core::{DType, Device, Result, Tensor};
use candle_nn::VarBuilder;
use candle_nn::rnn::LSTMState;

use super::attention::Dropout;
use super::encoders::{Encoded, Frozen, FrozenRgb, VisualEncoder};
use super::high_level::{CHOICES, Frames, HighLevel, HighLevelDims, Instruction};
use super::low_level::{CandleLowLevel, CandleState, LowLevelDims};
use super::odometry::{ODOMETRY, odometry};
use super::top_down::{MAP_CELLS, MapSpec, TopDownMap};
use crate::rt::depth_scan::{self, MAX_BINS as MAX_SCAN_BINS, ScanSpec};
use crate::rt::low_level::NO_SUBGOAL;
use crate::rt::weights::TensorFile;

/// Depth is fed in units of this many metres, so inputs stay near [0, 1].
pub const DEPTH_SCALE_M: f32 = 10.0;

/// Sizes of the whole agent.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HcmDims {
    pub high: HighLevelDims,
    pub low: LowLevelDims,
}

/// The agent's modules.
#[derive(Debug)]
pub struct Hcm {
    pub dims: HcmDims,
    pub encoder: VisualEncoder,
    pub high: HighLevel,
    pub low: CandleLowLevel,
}

/// RGB as `[N, 3, H, W]` in [0, 1] from `N` interleaved `H × W × 3` byte frames.
pub fn rgb_tensor(bytes: &[u8], n: usize, h: usize, w: usize, device: &Device) -> Result<Tensor> {
    Tensor::from_slice(bytes, (n, h, w, 3), device)?
        .to_dtype(DType::F32)?
        .affine(1.0 / 255.0, 0.0)?
        .permute((0, 3, 1, 2))?
        .contiguous()
}

/// Depth as `[N, 1, H, W]` in units of [`DEPTH_SCALE_M`] from metres.
pub fn depth_tensor(
    metres: &[f32],
    n: usize,
    h: usize,
    w: usize,
    device: &Device,
) -> Result<Tensor> {
    Tensor::from_slice(metres, (n, 1, h, w), device)?.affine(1.0 / f64::from(DEPTH_SCALE_M), 0.0)
}

impl Hcm {
    /// The agent of `dims`, taking from `frozen` the pretrained encoders its high level
    /// reads (which then must be there).
    pub fn new(
        dims: HcmDims,
        frozen: &Frozen,
        vb: VarBuilder<'_>,
        device: &Device,
    ) -> Result<Self> {
        Ok(Self {
            dims,
            encoder: VisualEncoder::new(
                dims.low.rgb,
                dims.low.depth,
                frozen_rgb_for(&dims.high, frozen)?,
                vb.clone(),
            )?,
            high: HighLevel::new(dims.high, frozen.text.as_ref(), vb.pp("high"))?,
            low: CandleLowLevel::build(&dims.low, vb, device)?,
        })
    }

    /// Both encoders on `N` frames; RGB from `rgb_map`, frozen MobileNetV2's cached feature
    /// maps of the frames, when given.
    pub fn encode(
        &self,
        rgb: &Tensor,
        depth: &Tensor,
        rgb_map: Option<&Tensor>,
    ) -> Result<(Encoded, Encoded)> {
        let rgb = match rgb_map {
            Some(map) => self.encoder.rgb.forward_map(map)?,
            None => self.encoder.rgb.forward(rgb)?,
        };
        Ok((rgb, self.encoder.depth.forward(depth)?))
    }
}

/// Whether a parameter belongs to the reasoner's file rather than the low level's.
pub fn is_reasoner_parameter(name: &str) -> bool {
    name.starts_with("rgb_encoder.")
        || name.starts_with("depth_encoder.")
        || name.starts_with("high.")
}

/// Frozen MobileNetV2 when `dims` take its grid; an error when they do and it is missing.
fn frozen_rgb_for<'a>(dims: &HighLevelDims, frozen: &'a Frozen) -> Result<Option<&'a FrozenRgb>> {
    match (dims.pretrained_rgb, frozen.rgb.as_ref()) {
        (true, None) => Err(candle_core::Error::Msg(
            "the high level takes frozen MobileNetV2's grid and none was loaded".into(),
        )),
        (true, Some(f)) => Ok(Some(f)),
        (false, _) => Ok(None),
    }
}

/// The metadata key naming a high level's RGB encoder, and its values; files without it
/// took the small CNN's grid.
pub const RGB_ENCODER_KEY: &str = "rgb_encoder";
pub const RGB_ENCODER_CNN: &str = "cnn";
pub const RGB_ENCODER_MOBILENET: &str = "mobilenet_v2";
pub use crate::rt::weights::REASONER_PERIOD_KEY;

/// The metadata key of the side frozen MobileNetV2 took frames at.
pub const RGB_INPUT_PX_KEY: &str = "rgb_input_px";
/// The metadata key naming a high level's text encoder, and its values; files without it
/// took learned word embeddings.
pub const TEXT_ENCODER_KEY: &str = "text_encoder";
pub const TEXT_ENCODER_LEARNED: &str = "learned";
pub const TEXT_ENCODER_MINILM: &str = "minilm";
/// The metadata keys of the camera a high level's top-down memory projects frames with
/// ([`HighLevelDims::top_down`]); files without them have no memory.
pub const TOP_DOWN_HFOV_KEY: &str = "top_down_hfov_deg";
pub const TOP_DOWN_HEIGHT_KEY: &str = "top_down_camera_height_m";
/// The metadata keys of the range scan a reasoner sends its low level
/// ([`HighLevelDims::depth_scan`]); files without them send none.
pub const DEPTH_SCAN_BINS_KEY: &str = crate::rt::low_level::DEPTH_SCAN_BINS_KEY;
pub const DEPTH_SCAN_HFOV_KEY: &str = "depth_scan_hfov_deg";
pub const DEPTH_SCAN_HEIGHT_KEY: &str = "depth_scan_camera_height_m";
pub const DEPTH_SCAN_TOP_KEY: &str = "depth_scan_top_m";
/// The metadata key saying a top-down memory keeps the floor's colour
/// ([`MapSpec::floor_colour`]); files without it keep none.
pub const TOP_DOWN_FLOOR_KEY: &str = "top_down_floor_colour";

/// The metadata keys a high-level file records its sizes under.
const META: [&str; 17] = [
    "vocabulary",
    "d_model",
    "heads",
    "ff",
    "high_hidden",
    "rgb_features",
    "depth_features",
    "previous_embedding",
    "vision",
    "early_fusion",
    "feeds_previous",
    "progress_head",
    "instruction_attention",
    "odometry",
    "attention_match",
    "lookahead_head",
    "goal_query",
];

/// The name weights record for the text encoder: MiniLM's, or learned word embeddings.
fn text_encoder_name(pretrained: bool) -> &'static str {
    if pretrained {
        TEXT_ENCODER_MINILM
    } else {
        TEXT_ENCODER_LEARNED
    }
}

/// Writes `dims` into a file's metadata.
pub fn write_high_metadata(file: &mut TensorFile, dims: &HighLevelDims) {
    let values = [
        dims.vocabulary,
        dims.d_model,
        dims.heads,
        dims.ff,
        dims.hidden,
        dims.rgb,
        dims.depth,
        dims.embedding,
        usize::from(dims.vision),
        usize::from(dims.early_fusion),
        usize::from(dims.feeds_previous),
        usize::from(dims.progress_head),
        usize::from(dims.instruction_attention),
        usize::from(dims.odometry),
        usize::from(dims.attention_match),
        usize::from(dims.lookahead_head),
        usize::from(dims.goal_query),
    ];
    for (k, v) in META.iter().zip(values) {
        file.metadata.insert((*k).to_owned(), v.to_string());
    }
    let rgb = if dims.pretrained_rgb {
        RGB_ENCODER_MOBILENET
    } else {
        RGB_ENCODER_CNN
    };
    file.metadata.insert(RGB_ENCODER_KEY.into(), rgb.into());
    file.metadata.insert(
        TEXT_ENCODER_KEY.into(),
        text_encoder_name(dims.pretrained_text).into(),
    );
    if let Some(spec) = dims.top_down {
        file.metadata
            .insert(TOP_DOWN_HFOV_KEY.into(), spec.hfov_deg.to_string());
        file.metadata
            .insert(TOP_DOWN_HEIGHT_KEY.into(), spec.height_m.to_string());
        if spec.floor_colour {
            file.metadata.insert(TOP_DOWN_FLOOR_KEY.into(), "1".into());
        }
    }
    if let Some(s) = dims.depth_scan {
        for (k, v) in [
            (DEPTH_SCAN_BINS_KEY, s.bins.to_string()),
            (DEPTH_SCAN_HFOV_KEY, s.hfov_deg.to_string()),
            (DEPTH_SCAN_HEIGHT_KEY, s.camera_height_m.to_string()),
            (DEPTH_SCAN_TOP_KEY, s.top_m.to_string()),
        ] {
            file.metadata.insert(k.into(), v);
        }
    }
}

/// Metadata `key` of `file`, parsed, as a candle error when missing or unreadable.
fn meta<T: std::str::FromStr>(file: &TensorFile, key: &str) -> Result<T> {
    file.meta::<T>(key)
        .map_err(|e| candle_core::Error::Msg(e.to_string()))
}

/// The range scan [`write_high_metadata`] recorded, if it did.
fn depth_scan_spec(file: &TensorFile) -> Result<Option<ScanSpec>> {
    if !file.metadata.contains_key(DEPTH_SCAN_BINS_KEY) {
        return Ok(None);
    }
    let bins: usize = meta(file, DEPTH_SCAN_BINS_KEY)?;
    let spec = ScanSpec {
        bins,
        hfov_deg: meta(file, DEPTH_SCAN_HFOV_KEY)?,
        camera_height_m: meta(file, DEPTH_SCAN_HEIGHT_KEY)?,
        top_m: meta(file, DEPTH_SCAN_TOP_KEY)?,
    };
    let sane = (1..=MAX_SCAN_BINS).contains(&bins)
        && spec.hfov_deg > 0.0
        && spec.hfov_deg < 180.0
        && spec.camera_height_m > 0.0
        && spec.top_m.is_finite();
    if !sane {
        return Err(candle_core::Error::Msg(format!(
            "metadata {DEPTH_SCAN_BINS_KEY}, {DEPTH_SCAN_HFOV_KEY}, {DEPTH_SCAN_HEIGHT_KEY}, \
             {DEPTH_SCAN_TOP_KEY}: {spec:?} is no range scan (1 to {MAX_SCAN_BINS} bands, a \
             field of view under 180°, a camera above the floor)"
        )));
    }
    Ok(Some(spec))
}

/// The memory [`write_high_metadata`] recorded, if it did.
fn top_down_spec(file: &TensorFile) -> Result<Option<MapSpec>> {
    if !file.metadata.contains_key(TOP_DOWN_HFOV_KEY) {
        return Ok(None);
    }
    Ok(Some(MapSpec {
        hfov_deg: meta(file, TOP_DOWN_HFOV_KEY)?,
        height_m: meta(file, TOP_DOWN_HEIGHT_KEY)?,
        floor_colour: meta_flag(file, TOP_DOWN_FLOOR_KEY, false)?,
    }))
}

/// Whether metadata `key` names `yes` (true) or `no` (false, also when absent).
fn named(file: &TensorFile, key: &str, no: &str, yes: &str) -> Result<bool> {
    match file.metadata.get(key).map(String::as_str) {
        None => Ok(false),
        Some(v) if v == no => Ok(false),
        Some(v) if v == yes => Ok(true),
        Some(other) => Err(candle_core::Error::Msg(format!(
            "metadata {key} = {other:?}: neither {no:?} nor {yes:?}"
        ))),
    }
}

/// A 0/1 flag of a file's metadata; `absent` for files from before the flag was written.
pub(crate) fn meta_flag(file: &TensorFile, key: &str, absent: bool) -> Result<bool> {
    if !file.metadata.contains_key(key) {
        return Ok(absent);
    }
    let v = file
        .meta::<usize>(key)
        .map_err(|e| candle_core::Error::Msg(e.to_string()))?;
    Ok(v != 0)
}

/// The sizes [`write_high_metadata`] wrote.
pub fn read_high_metadata(file: &TensorFile) -> Result<HighLevelDims> {
    let get = |k: &str| -> Result<usize> {
        file.meta::<usize>(k)
            .map_err(|e| candle_core::Error::Msg(e.to_string()))
    };
    Ok(HighLevelDims {
        vocabulary: get(META[0])?,
        d_model: get(META[1])?,
        heads: get(META[2])?,
        ff: get(META[3])?,
        hidden: get(META[4])?,
        rgb: get(META[5])?,
        depth: get(META[6])?,
        embedding: get(META[7])?,
        vision: get(META[8])? != 0,
        // Files from before the ablation have separate blocks.
        early_fusion: meta_flag(file, META[9], false)?,
        feeds_previous: meta_flag(file, META[10], true)?,
        progress_head: meta_flag(file, META[11], false)?,
        instruction_attention: meta_flag(file, META[12], false)?,
        odometry: meta_flag(file, META[13], false)?,
        attention_match: meta_flag(file, META[14], false)?,
        lookahead_head: meta_flag(file, META[15], false)?,
        goal_query: meta_flag(file, META[16], false)?,
        top_down: top_down_spec(file)?,
        depth_scan: depth_scan_spec(file)?,
        pretrained_rgb: named(
            file,
            RGB_ENCODER_KEY,
            RGB_ENCODER_CNN,
            RGB_ENCODER_MOBILENET,
        )?,
        pretrained_text: named(
            file,
            TEXT_ENCODER_KEY,
            TEXT_ENCODER_LEARNED,
            TEXT_ENCODER_MINILM,
        )?,
    })
}

/// A file's tensors by name, for a `VarBuilder`.
pub fn file_tensors(file: &TensorFile, device: &Device) -> Result<HashMap<String, Tensor>> {
    let mut map = HashMap::new();
    for (name, t) in &file.tensors {
        map.insert(
            name.clone(),
            Tensor::from_slice(&t.values, t.shape.as_slice(), device)?,
        );
    }
    Ok(map)
}

/// An instruction's tokens up to its last word; an empty instruction is one padding token,
/// which the pooling masks out.
pub fn instruction_words(tokens: &[u32]) -> &[u32] {
    tokens
        .iter()
        .rposition(|&t| t != 0)
        .map_or(&[0u32][..], |i| &tokens[..=i])
}

/// The high level with its encoders, as the reasoner runs it, one observation at a time.
#[derive(Debug)]
pub struct HcmReasoner {
    encoder: VisualEncoder,
    high: HighLevel,
    device: Device,
    state: LSTMState,
    text: Option<Instruction>,
    previous: usize,
    /// The least probability at which the stop phase is chosen.
    stop_phase_probability: f32,
    /// The share of the episode done past which the stop phase is chosen whatever its
    /// probability (a high level with a progress head); 1 never.
    stop_phase_progress: f32,
    /// The tick of an episode before which the stop phase is never chosen.
    stop_phase_earliest_tick: u64,
    /// The probability at which the stop phase is chosen, likeliest or not, from tick
    /// `stop_phase_floor_tick` on; 1 never.
    stop_phase_floor: f32,
    stop_phase_floor_tick: u64,
    /// The pose of the episode's first observation, which odometry is measured from.
    start_pose: Option<[f64; 3]>,
    /// The top-down memory of the episode so far, and the grid read from it, for a high
    /// level that attends to one.
    map: Option<(TopDownMap, Vec<f32>)>,
    /// Further high levels that vote: each sees the same frames and the sub-goal chosen
    /// before, and the sub-goal is chosen from the mean of all their probabilities.
    voters: Vec<HcmReasoner>,
}

/// What the high level decides at one observation.
#[derive(Debug, Clone, PartialEq)]
pub struct Decision {
    /// The sub-goal chosen (0 forward, 1 left, 2 right, 3 stop phase): the most probable,
    /// unless that is an unsure stop phase (see [`choose`]).
    pub subgoal: usize,
    pub probabilities: [f32; CHOICES],
    /// The global RGB then depth features, then the range scan when the high level sends
    /// one, for the low level.
    pub features: Vec<f32>,
    /// The share of the episode done, when the high level estimates it.
    pub progress: Option<f32>,
}

impl HcmReasoner {
    /// From the tensors and metadata of a `high_level.safetensors` file, and the frozen
    /// encoders the file's high level reads (see [`read_high_metadata`]).
    pub fn from_file(file: &TensorFile, frozen: &Frozen) -> Result<Self> {
        let device = Device::Cpu;
        let dims = read_high_metadata(file)?;
        let vb = VarBuilder::from_tensors(file_tensors(file, &device)?, DType::F32, &device);
        let encoder = VisualEncoder::new(
            dims.rgb,
            dims.depth,
            frozen_rgb_for(&dims, frozen)?,
            vb.clone(),
        )?;
        let high = HighLevel::new(dims, frozen.text.as_ref(), vb.pp("high"))?;
        let state = high.zero_state(1)?;
        let map = dims.top_down.map(|spec| {
            (
                TopDownMap::new(spec),
                vec![0.0; MAP_CELLS * spec.channels()],
            )
        });
        Ok(Self {
            map,
            encoder,
            high,
            device,
            state,
            text: None,
            previous: NO_SUBGOAL,
            stop_phase_probability: 0.0,
            stop_phase_progress: 1.0,
            stop_phase_earliest_tick: 0,
            stop_phase_floor: 1.0,
            stop_phase_floor_tick: 0,
            start_pose: None,
            voters: Vec::new(),
        })
    }

    /// Adds a high level that votes with this one from now on (see [`Decision`]). It must read
    /// the same instruction tokens: the same text encoder over the same vocabulary.
    pub fn add_voter(&mut self, voter: HcmReasoner) -> Result<()> {
        let (a, b) = (self.dims(), voter.dims());
        if (a.pretrained_text, a.vocabulary) != (b.pretrained_text, b.vocabulary) {
            return Err(candle_core::Error::Msg(format!(
                "a voter must read the instruction as this high level does: it reads {} over \
                 {} words, this one {} over {}",
                text_encoder_name(b.pretrained_text),
                b.vocabulary,
                text_encoder_name(a.pretrained_text),
                a.vocabulary
            )));
        }
        self.voters.push(voter);
        Ok(())
    }

    /// How many high levels vote, this one included.
    pub fn voters(&self) -> usize {
        1 + self.voters.len()
    }

    /// Enters the stop phase only at probability `p` or more; below, the likeliest move.
    pub fn set_stop_phase_probability(&mut self, p: f32) {
        self.stop_phase_probability = p;
    }

    /// Enters the stop phase, whatever its probability, once the high level estimates more
    /// than `share` of the episode done; 1 never. Only a high level with a progress head
    /// estimates it.
    pub fn set_stop_phase_progress(&mut self, share: f32) {
        self.stop_phase_progress = share;
    }

    /// Never enters the stop phase before tick `tick` of an episode: the likeliest move
    /// instead, whatever the stop phase's probability or the progress estimated.
    pub fn set_stop_phase_earliest_tick(&mut self, tick: u64) {
        self.stop_phase_earliest_tick = tick;
    }

    /// Also enters the stop phase, likeliest or not, at probability `p` or more from tick
    /// `tick` of an episode on; `p` = 1 never.
    pub fn set_stop_phase_floor(&mut self, p: f32, tick: u64) {
        self.stop_phase_floor = p;
        self.stop_phase_floor_tick = tick;
    }

    pub fn dims(&self) -> HighLevelDims {
        self.high.dims()
    }

    /// A new episode with its instruction's tokens (padding 0 may follow them).
    pub fn start_episode(&mut self, tokens: &[u32]) -> Result<()> {
        let words = instruction_words(tokens);
        let t = Tensor::from_slice(words, (1, words.len()), &self.device)?;
        self.text = Some(self.high.instruction(&t)?);
        self.state = self.high.zero_state(1)?;
        self.previous = NO_SUBGOAL;
        self.start_pose = None;
        if let Some((map, _)) = &mut self.map {
            map.reset();
        }
        for voter in &mut self.voters {
            voter.start_episode(tokens)?;
        }
        Ok(())
    }

    /// The decision for one `h × w` frame, at tick `tick` of the episode and pose `pose`
    /// `[x, y, yaw]` [m, m, rad]: RGB bytes and depth in metres. With voters, the
    /// probabilities are the mean of every high level's; the features and the progress are
    /// this one's.
    pub fn observe(
        &mut self,
        tick: u64,
        pose: [f64; 3],
        rgb: &[u8],
        depth_m: &[f32],
        h: usize,
        w: usize,
    ) -> Result<Decision> {
        let frame = Frame {
            tick,
            pose,
            rgb,
            depth_m,
            h,
            w,
        };
        let (mut probabilities, progress, globals) = self.probabilities(&frame)?;
        for voter in &mut self.voters {
            voter.previous = self.previous;
            let (p, _, _) = voter.probabilities(&frame)?;
            for (sum, v) in probabilities.iter_mut().zip(p) {
                *sum += v;
            }
        }
        let n = self.voters() as f32;
        for p in &mut probabilities {
            *p /= n;
        }
        let early = tick < self.stop_phase_earliest_tick;
        let subgoal = match progress {
            _ if early => argmax(&probabilities[..crate::rt::low_level::STOP_PHASE]),
            Some(done) if done > self.stop_phase_progress => crate::rt::low_level::STOP_PHASE,
            _ if self.stop_phase_floor < 1.0
                && tick >= self.stop_phase_floor_tick
                && probabilities[crate::rt::low_level::STOP_PHASE] >= self.stop_phase_floor =>
            {
                crate::rt::low_level::STOP_PHASE
            }
            _ => choose(&probabilities, self.stop_phase_probability),
        };
        self.previous = subgoal;
        let [r, d] = globals;
        let mut features = r.flatten_all()?.to_vec1::<f32>()?;
        features.extend(d.flatten_all()?.to_vec1::<f32>()?);
        if let Some(spec) = self.high.dims().depth_scan {
            let from = features.len();
            features.resize(from + spec.bins, 0.0);
            depth_scan::scan(&spec, |i| depth_m[i], h, w, &mut features[from..]);
        }
        Ok(Decision {
            subgoal,
            probabilities,
            features,
            progress,
        })
    }

    /// This high level's own probabilities and progress for one frame, after the sub-goal
    /// `self.previous`, with its global RGB and depth features.
    fn probabilities(
        &mut self,
        f: &Frame<'_>,
    ) -> Result<([f32; CHOICES], Option<f32>, [Tensor; 2])> {
        let Some(text) = &self.text else {
            return Err(candle_core::Error::Msg(
                "observe before start_episode".into(),
            ));
        };
        let (h, w) = (f.h, f.w);
        let r = self
            .encoder
            .rgb
            .forward(&rgb_tensor(f.rgb, 1, h, w, &self.device)?)?;
        let d = self
            .encoder
            .depth
            .forward(&depth_tensor(f.depth_m, 1, h, w, &self.device)?)?;
        let start = *self.start_pose.get_or_insert(f.pose);
        let odometry = match self.high.dims().odometry {
            true => Some(Tensor::from_slice(
                &odometry(start, f.pose, f.tick),
                (1, 1, ODOMETRY),
                &self.device,
            )?),
            false => None,
        };
        let map = match &mut self.map {
            Some((map, grid)) => {
                map.observe(f.pose, f.rgb, |i| f64::from(f.depth_m[i]), h, w);
                map.egocentric(f.pose, grid);
                Some(Tensor::from_slice(
                    grid,
                    (1, MAP_CELLS, map.spec().channels()),
                    &self.device,
                )?)
            }
            None => None,
        };
        let frames = Frames {
            rgb: &r,
            depth: &d,
            odometry: odometry.as_ref(),
            map: map.as_ref(),
        };
        let (logits, progress) = self
            .high
            .step(&mut self.state, text, &frames, self.previous)?;
        Ok((softmax4(&logits), progress, [r.global, d.global]))
    }
}

/// One observation as the reasoner reads it.
struct Frame<'a> {
    tick: u64,
    pose: [f64; 3],
    rgb: &'a [u8],
    depth_m: &'a [f32],
    h: usize,
    w: usize,
}

/// The sub-goal to follow: the likeliest, unless that is the stop phase at a probability
/// under `stop_phase_probability`, when it is the likeliest move.
pub fn choose(p: &[f32; CHOICES], stop_phase_probability: f32) -> usize {
    use crate::rt::low_level::STOP_PHASE;
    let best = argmax(p);
    if best == STOP_PHASE && p[STOP_PHASE] < stop_phase_probability {
        argmax(&p[..STOP_PHASE])
    } else {
        best
    }
}

/// The first index of the largest value.
pub fn argmax(p: &[f32]) -> usize {
    let mut best = 0;
    for (i, v) in p.iter().enumerate() {
        if *v > p[best] {
            best = i;
        }
    }
    best
}

fn softmax4(logits: &[f32]) -> [f32; CHOICES] {
    let max = logits.iter().copied().fold(f32::NEG_INFINITY, f32::max);
    let mut p = [0f32; CHOICES];
    let mut sum = 0.0;
    for (slot, l) in p.iter_mut().zip(logits) {
        *slot = (l - max).exp();
        sum += *slot;
    }
    for slot in &mut p {
        *slot /= sum;
    }
    p
}

/// The state carried from one window to the next, per lane.
#[derive(Debug, Clone, Default)]
pub struct Carried {
    pub high: Option<LSTMState>,
    pub low: Option<CandleState>,
    /// The high level's own last choice per lane, when it is fed its own previous sub-goal.
    pub previous: Option<Vec<u32>>,
}

impl Carried {
    /// The carried values with the gradients cut and the lanes `keep` marks 0 zeroed (those
    /// starting a new episode).
    pub fn for_next(&self, keep: &Tensor) -> Result<Self> {
        let cut = |s: &LSTMState| -> Result<LSTMState> {
            Ok(LSTMState::new(
                s.h().detach().broadcast_mul(keep)?,
                s.c().detach().broadcast_mul(keep)?,
            ))
        };
        let previous = match &self.previous {
            Some(p) => {
                let keep = keep.flatten_all()?.to_vec1::<f32>()?;
                let none = NO_SUBGOAL as u32;
                Some(
                    p.iter()
                        .zip(keep)
                        .map(|(&p, k)| if k == 0.0 { none } else { p })
                        .collect(),
                )
            }
            None => None,
        };
        Ok(Self {
            previous,
            high: self.high.as_ref().map(cut).transpose()?,
            low: self
                .low
                .as_ref()
                .map(|layers| layers.iter().map(cut).collect::<Result<Vec<_>>>())
                .transpose()?,
        })
    }
}

/// What a window gives: sub-goal logits `[B, T, 4]` (agents with a sub-goal), normalised
/// (v, ω) `[B, T, 2]`, stop logits `[B, T, 1]`, the share of the episode done `[B, T, 1]`
/// (the Progress Monitor, and an HCM high level with a progress head), and where the expert
/// will be `[B, T, LOOKAHEAD]` (an HCM high level with a look-ahead head).
#[derive(Debug)]
pub struct WindowOutputs {
    pub logits: Option<Tensor>,
    pub action: Tensor,
    pub stop: Tensor,
    pub progress: Option<Tensor>,
    pub lookahead: Option<Tensor>,
}

/// Teacher-forced inputs of one window: what [`Hcm::forward_window`] reads.
#[derive(Debug)]
pub struct WindowInputs<'a> {
    /// `[B·T, 3, H, W]` and `[B·T, 1, H, W]`.
    pub rgb: &'a Tensor,
    pub depth: &'a Tensor,
    /// `[B·T, S]` the range scan of every depth frame, for a low level that reads one
    /// ([`HighLevelDims::depth_scan`]).
    pub depth_scan: Option<&'a Tensor>,
    /// `[B·T, 1280, h, w]` frozen MobileNetV2's feature maps of `rgb`, cached at collection;
    /// `None` computes what the RGB encoder needs from `rgb`.
    pub rgb_map: Option<&'a Tensor>,
    /// `[B, L]`.
    pub tokens: &'a Tensor,
    /// `[B, T]` the oracle's sub-goal and the one before it.
    pub subgoal: &'a Tensor,
    pub previous_subgoal: &'a Tensor,
    /// `[B, T, 2]` the previous expert (v, ω), normalised.
    pub previous_action: &'a Tensor,
    /// `[B, T, ODOMETRY]` the robot's motion since its episode's start
    /// ([`super::odometry`]), which a high level with odometry reads.
    pub odometry: Option<&'a Tensor>,
    /// `[B·T, MAP_CELLS, MapSpec::channels]` the top-down memory around the robot
    /// ([`super::top_down`]), which a high level with one reads.
    pub map: Option<&'a Tensor>,
    /// Feed the high level its own previous choice, picked with this stop-phase threshold,
    /// instead of `previous_subgoal` (see [`HighLevel::forward_own_previous`]).
    pub own_previous: Option<f32>,
    /// Feed the low level the high level's own choice at each step, picked with this
    /// stop-phase threshold, instead of `subgoal`, as the controller is fed it when the agent
    /// drives: taught with the oracle's, the low level trusts sub-goals its high level gets
    /// wrong on more than half the steps.
    pub low_level_own: Option<f32>,
    /// The high level answers one step in this many, from the window's first, as the reasoner
    /// answers one tick in `agent.reasoner_period`; the low level holds its sub-goal and
    /// global features between. A window must start on a step the high level answers.
    pub period: usize,
}

/// Whether the high level answers step `step` of a window at one answer every `period` steps
/// (a window starts on an answer); the steps between hold the last answer.
pub fn is_answered(step: usize, period: usize) -> bool {
    step.is_multiple_of(period.max(1))
}

/// Where a window's steps meet the high level's, at one answer every `period` steps.
struct Answers {
    /// `[T']` the steps the high level answers: 0, n, 2n, …
    answered: Tensor,
    /// `[T]` for each step, the index into `answered` of the answer it holds.
    held: Tensor,
    /// `[T]` for each step, the step of the answer it holds.
    held_step: Tensor,
    /// `[B·T']` rows of a `[B·T, …]` tensor at the answered steps.
    rows: Tensor,
    count: usize,
}

impl Answers {
    fn new(lanes: usize, steps: usize, period: usize, device: &Device) -> Result<Self> {
        let answered: Vec<u32> = (0..steps)
            .filter(|&k| is_answered(k, period))
            .map(|k| k as u32)
            .collect();
        let count = answered.len();
        let held: Vec<u32> = (0..steps).map(|k| (k / period) as u32).collect();
        let held_step: Vec<u32> = (0..steps).map(|k| (k - k % period) as u32).collect();
        let rows: Vec<u32> = (0..lanes as u32)
            .flat_map(|b| answered.iter().map(move |&k| b * steps as u32 + k))
            .collect();
        Ok(Self {
            answered: Tensor::new(answered, device)?,
            held: Tensor::new(held, device)?,
            held_step: Tensor::new(held_step, device)?,
            rows: Tensor::new(rows, device)?,
            count,
        })
    }
}

impl Hcm {
    /// One window of `B` lanes; `carried` (already reset per lane) in, the last state out.
    pub fn forward_window(
        &self,
        x: &WindowInputs<'_>,
        carried: &Carried,
        dropout: &mut Dropout<'_>,
    ) -> Result<(WindowOutputs, Carried)> {
        let (b, t) = x.subgoal.dims2()?;
        // At a period of 1 every step is answered and nothing is gathered.
        let answers = match x.period {
            0 | 1 => None,
            n => Some(Answers::new(b, t, n, x.subgoal.device())?),
        };
        let scan = match &answers {
            None => x.depth_scan.cloned(),
            Some(a) => x
                .depth_scan
                .map(|s| s.index_select(&a.rows, 0))
                .transpose()?,
        };
        let (rgb, depth, rgb_map, odometry, map, previous_subgoal, th) = match &answers {
            None => (
                x.rgb.clone(),
                x.depth.clone(),
                x.rgb_map.cloned(),
                x.odometry.cloned(),
                x.map.cloned(),
                x.previous_subgoal.clone(),
                t,
            ),
            Some(a) => (
                x.rgb.index_select(&a.rows, 0)?,
                x.depth.index_select(&a.rows, 0)?,
                x.rgb_map.map(|m| m.index_select(&a.rows, 0)).transpose()?,
                x.odometry
                    .map(|o| o.index_select(&a.answered, 1))
                    .transpose()?,
                x.map.map(|m| m.index_select(&a.rows, 0)).transpose()?,
                // The oracle's sub-goal on the step before an answer: teacher forcing's
                // stand-in for the reasoner's previous answer.
                x.previous_subgoal.index_select(&a.answered, 1)?,
                a.count,
            ),
        };
        // Held between answers: `[B, T', …]` to `[B, T, …]`.
        let hold = |x: Tensor| -> Result<Tensor> {
            match &answers {
                None => Ok(x),
                Some(a) => x.index_select(&a.held, 1),
            }
        };
        let (rgb, depth) = self.encode(&rgb, &depth, rgb_map.as_ref())?;
        let text = self.high.instruction(x.tokens)?;
        let frames = Frames {
            rgb: &rgb,
            depth: &depth,
            odometry: odometry.as_ref(),
            map: map.as_ref(),
        };
        let (hidden, high_last, previous) = match x.own_previous {
            Some(stop_phase_probability) => {
                let first = match &carried.previous {
                    Some(p) => p.clone(),
                    None => vec![NO_SUBGOAL as u32; b],
                };
                let (hidden, last, choices) = self.high.forward_own_previous(
                    &text,
                    &frames,
                    &first,
                    th,
                    carried.high.as_ref(),
                    dropout,
                    stop_phase_probability,
                )?;
                (hidden, last, Some(choices))
            }
            None => {
                let (hidden, last) = self.high.hidden_sequence(
                    &text,
                    &frames,
                    &previous_subgoal,
                    carried.high.as_ref(),
                    dropout,
                )?;
                (hidden, last, None)
            }
        };
        let mut globals = vec![&rgb.global, &depth.global];
        globals.extend(scan.as_ref());
        let features = hold(Tensor::cat(&globals, 1)?.reshape((b, th, ()))?)?;
        let logits = hold(self.high.logits(&hidden)?)?;
        let progress = self.high.progress(&hidden)?.map(hold).transpose()?;
        let lookahead = self.high.lookahead(&hidden)?.map(hold).transpose()?;
        let own = x
            .low_level_own
            .map(|threshold| own_choices(&logits, threshold))
            .transpose()?;
        let oracle = match &answers {
            None => x.subgoal.clone(),
            Some(a) => x.subgoal.index_select(&a.held_step, 1)?,
        };
        let (action, stop, low_last) = self.low.forward_sequence(
            &features,
            own.as_ref().unwrap_or(&oracle),
            x.previous_action,
            carried.low.as_ref(),
        )?;
        Ok((
            WindowOutputs {
                logits: Some(logits),
                action,
                stop,
                progress,
                lookahead,
            },
            Carried {
                high: Some(high_last),
                low: Some(low_last),
                previous,
            },
        ))
    }
}

/// `[B, T]` the sub-goal [`choose`] picks at each step of `logits` `[B, T, 4]`.
fn own_choices(logits: &Tensor, stop_phase_probability: f32) -> Result<Tensor> {
    let (b, t, _) = logits.dims3()?;
    let choices = choices_of(logits, stop_phase_probability)?;
    Tensor::from_vec(choices, (b, t), logits.device())
}

/// The sub-goal [`choose`] picks from each row of `logits` `[…, 4]`, in order, as the
/// reasoner would; no gradient flows back through a choice.
pub fn choices_of(logits: &Tensor, stop_phase_probability: f32) -> Result<Vec<u32>> {
    let p = candle_nn::ops::softmax_last_dim(&logits.detach())?
        .flatten_all()?
        .to_vec1::<f32>()?;
    Ok(p.chunks_exact(CHOICES)
        .map(|p| choose(&[p[0], p[1], p[2], p[3]], stop_phase_probability) as u32)
        .collect())
}

#[cfg(test)]
mod reasoner_tests;

#[cfg(test)]
mod period_tests;

#[cfg(test)]
mod depth_scan_tests;

#[cfg(test)]
mod ensemble_tests;

#[cfg(test)]
mod tests {
    use super::choose;

    #[test]
    fn an_unsure_stop_phase_gives_way_to_the_likeliest_move() {
        let unsure = [0.05, 0.28, 0.27, 0.40];
        assert_eq!(choose(&unsure, 0.0), 3, "0 keeps the plain argmax");
        assert_eq!(choose(&unsure, 0.40), 3, "at the threshold it stops");
        assert_eq!(choose(&unsure, 0.5), 1);
        // Moves are never overridden, however unsure.
        assert_eq!(choose(&[0.3, 0.2, 0.25, 0.25], 0.9), 0);
    }
}

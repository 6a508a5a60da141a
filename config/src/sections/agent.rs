use std::path::PathBuf;

use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

use crate::capacity::INSTRUCTION_MAX_TOKENS;
use crate::validate::{Rule, ensure, within_int};

/// The most further high levels `agent.ensemble` may name.
pub const MAX_ENSEMBLE: usize = 8;

/// The agent that drives: which one, its weights, its encoders and its sizes. The sizes of the
/// default are the `small` profile; `configs/paper.toml` holds the paper's.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(default, deny_unknown_fields)]
pub struct AgentConfig {
    /// Which agent drives [choice].
    pub kind: AgentKind,
    /// Size profile; weights record theirs and must match [choice].
    pub profile: Profile,
    /// Directory with the agent's safetensors weights [path].
    pub weights_dir: PathBuf,
    /// Further HCM weights directories whose high levels vote with `agent.weights_dir`'s: each
    /// sees every frame, and the sub-goal is chosen from the mean of all their probabilities
    /// (an ensemble of draws). The low level, and the visual features it reads, stay
    /// `agent.weights_dir`'s. Each must be trained at the same reasoner period and read the
    /// instruction the same way; at most 8. Empty: `agent.weights_dir`'s high level alone.
    /// Four draws voting drove level with one (docs/results.md) [paths].
    pub ensemble: Vec<PathBuf>,
    /// The reasoner answers once every this many control ticks, and the controller holds its
    /// answer between. `robovln train` steps a hierarchical agent's high level at this period
    /// too (`train.tbptt_steps` must be a multiple of it; flat agents train at 1 only), and the
    /// weights record it: run at another, they drive worse (a warning says so). 0 follows the
    /// weights: a run takes the period `agent.weights_dir`'s high level records (1 where it
    /// records none, and for the expert and random agents), and training takes `--init`'s, or
    /// 1 [ticks].
    pub reasoner_period: u32,
    /// Instruction text encoder of the HCM agents: `learned` word embeddings over the
    /// dataset's vocabulary, or `minilm`, frozen all-MiniLM-L6-v2 (`robovln assets fetch`)
    /// over the instruction's WordPiece ids, its 384-wide token features projected to
    /// `d_model`. Weights record theirs and must match; the flat agents take `learned`
    /// only [choice].
    pub text_encoder: TextEncoder,
    /// RGB encoder of the HCM agents: `cnn` is trained with the agent; `mobilenet_v2` is
    /// frozen ImageNet MobileNetV2 (`robovln assets fetch`) run on every frame, whose
    /// 1280-channel grid the cross-attention reads; `robovln collect` then caches its feature
    /// maps for training. Weights record theirs and must match; the flat agents take `cnn`
    /// only [choice].
    pub rgb_encoder: RgbEncoder,
    /// Side of the square image frozen MobileNetV2 takes; frames are resized to it (the
    /// small CNN takes 64² frames) [px].
    pub rgb_input_px: u32,
    /// Side of the square image the depth encoder takes; the small CNN takes 64 only [px].
    pub depth_input_px: u32,
    /// Instruction tokens kept; longer instructions are cut [tokens].
    pub max_instruction_tokens: u32,
    /// Side of the square spatial grid the visual encoders pool to; 4 only, for now [cells].
    pub visual_grid: u32,
    /// Width of the cross-modal transformer [features].
    pub d_model: u32,
    /// Attention heads; must divide `d_model` [heads].
    pub heads: u32,
    /// Width of the transformer's feed-forward layer [features].
    pub ff_dim: u32,
    /// Dropout probability during training [probability].
    pub dropout: f64,
    /// Hidden size of the high-level LSTM [features].
    pub high_hidden: u32,
    /// Hidden size of the low-level LSTM [features].
    pub low_hidden: u32,
    /// Stacked layers of the low-level LSTM [layers].
    pub low_layers: u32,
    /// Global RGB feature the low level consumes [features].
    pub rgb_feature_dim: u32,
    /// Global depth feature the low level consumes [features].
    pub depth_feature_dim: u32,
    /// Embedding of the high-level sub-goal the low level consumes [features].
    pub subgoal_embedding_dim: u32,
    /// The learned low level declares the episode done when its stop probability reaches
    /// this; 1 never stops early, so episodes run to `eval.max_steps` [probability].
    pub stop_probability: f64,
    /// A hierarchical agent also declares the episode done once its high level has chosen the
    /// stop phase for this many ticks in a row (the expert's stop phase lasts about 27); 0
    /// leaves stopping to the low level's stop head alone. 1, its first tick, was the best on
    /// all of val_seen for the HCM shipped before DAgger, of 0, 1, 3, 6 and 15; the DAgger
    /// weights shipped since were judged at it (docs/results.md) [ticks].
    pub stop_phase_ticks: u32,
    /// A hierarchical agent's high level enters the stop phase only when it gives it at least
    /// this probability; below, it takes the likeliest of the three moves. 0 takes the
    /// likeliest sub-goal of all four, as does anything up to 0.25 (the likeliest of four has
    /// at least that). 0 was the best on all of val_seen for the HCM shipped before DAgger, of
    /// 0 to 0.7, and the DAgger weights shipped since were judged at it; earlier weights were
    /// judged at 0.7 (docs/results.md) [probability].
    pub stop_phase_probability: f64,
    /// No agent but the expert ends an episode before this tick: a hierarchical agent's high
    /// level does not choose the stop phase (it takes the likeliest of the three moves), and
    /// neither its low level's stop head nor a flat or random agent's stop counts. No train
    /// demonstration of the default benchmark enters its stop phase before tick 143
    /// (docs/results.md); 0 lets an agent stop from the first tick [ticks].
    pub earliest_stop_tick: u32,
    /// The HCM high level takes its previous sub-goal as an input, as the paper's does. Taught
    /// with the oracle's previous sub-goal, which repeats on 92% of the steps, it learns to copy
    /// it and then holds its own first choice; off, it must read the frames [bool].
    pub feed_previous_subgoal: bool,
    /// The HCM high level also estimates the share of the episode done, the Progress
    /// Monitor's auxiliary task, trained with `train.progress_loss_weight`; weights record
    /// whether they have the head [bool].
    pub progress_head: bool,
    /// The HCM high level also learns where the expert will be 1 s and 3 s later, in the
    /// robot's frame, trained with `train.lookahead_loss_weight`. The sub-goal labels say
    /// only which way to turn now and flip between left and right as the heading wavers;
    /// where the route goes a few metres on says which door it takes. Training only: the
    /// reasoner does not read the head. The hierarchical agents but `hcm_flat` have it;
    /// weights record whether they have the head. Tried over two draws of seven epochs, it
    /// drove worse (docs/results.md) [bool].
    pub lookahead_head: bool,
    /// The HCM high level's LSTM state, from the step before, attends over the instruction's
    /// tokens, and the cross-modal contexts are pooled with those weights, the attended words
    /// fed beside them; off, they are a plain mean over the tokens, which keeps no word's
    /// place (which turn comes first). The hierarchical agents and `hcm_flat` have it;
    /// Seq2Seq, PM and CMA refuse it. Weights record which they were trained with [bool].
    pub instruction_attention: bool,
    /// The HCM high level also takes the robot's odometry: its position and heading in the
    /// frame of the episode's start pose, and the ticks elapsed. The frames alone do not show
    /// whether a turn the instruction names is done or how far the robot has come. The
    /// hierarchical agents have it; the flat ones refuse it. Weights record whether they
    /// were trained with it [bool].
    pub odometry: bool,
    /// The HCM high level also attends to a top-down memory of what the robot has seen where:
    /// each depth frame it is given projected onto the floor (free, obstacle and the
    /// obstacle's colour, and where the robot has been), read out as a 6 m grid around the
    /// robot turned to its heading. A frame shows 90°; the memory keeps the doorway passed
    /// and the sofa glimpsed before a turn. Projected with `sensor.hfov_deg` and
    /// `robot.camera_height_m`, which the weights record and the reasoner then requires.
    /// The hierarchical agents but `hcm_novision` have it; the flat ones refuse it [bool].
    pub top_down_map: bool,
    /// The top-down memory (`agent.top_down_map`) also keeps the floor's mean colour in each
    /// cell. Rooms of different kinds have floors of different colours (tiles in the
    /// kitchen and bathroom, wood in the bedrooms and living rooms), so the memory shows which room
    /// lies through a doorway it saw and which one the robot stands in. Weights record it;
    /// it needs `agent.top_down_map` [bool].
    pub top_down_floor_colour: bool,
    /// Each instruction token's cross-modal context in the HCM high level also carries how
    /// well the token matched what it attended to, a value a head (the log of the mean of
    /// e^score over the cells). The attention's softmax keeps which cell a word matches, not
    /// how well, so without it the grey sofa in view and no sofa at all read much alike. The
    /// hierarchical agents but `hcm_novision` have it; the flat ones refuse it. Weights
    /// record whether they were trained with it. Tried over two draws of six epochs, it drove
    /// worse (docs/results.md) [bool].
    pub attention_match: bool,
    /// The HCM high level pools its words' cross-modal contexts a second time, with a
    /// learned query of its own that no state moves, beside the LSTM state's attention, so
    /// that the goal's words ("stop by the grey sofa") are held against the frames and the
    /// memory at every step, whatever part of the route the state attends to. Needs
    /// `agent.instruction_attention`; the hierarchical agents but `hcm_novision` have it, the
    /// flat ones refuse it. Weights record whether they were trained with it. Tried over two
    /// draws of six epochs, its stop phase fired in the first seconds of a quarter of the
    /// episodes, and it drove worse (docs/results.md) [bool].
    pub goal_query: bool,
    /// The HCM's low level also reads a range scan of each depth frame in this many bands
    /// of image columns: in each, the nearest hit between 0.1 m above the floor and
    /// `robot.height_m`, within 3 m, as a ROS robot's `depthimage_to_laserscan` gives it.
    /// The global depth feature says what the scene is; the scan says where the furniture
    /// beside the robot is. The reasoner measures it with `sensor.hfov_deg` and
    /// `robot.camera_height_m` and sends it after the global features; the weights record
    /// it. 0 for none; the hierarchical agents but `hcm_novision` have it, the flat ones
    /// refuse it [bands].
    pub depth_scan_bins: u32,
    /// A high level with a progress head enters the stop phase, whatever its probability,
    /// once it estimates more than this share of the episode done; 1 never [share].
    pub stop_phase_progress: f64,
    /// A hierarchical agent's high level also enters the stop phase, likeliest or not, when
    /// it gives it at least this probability from tick `agent.stop_phase_floor_tick` on; 1
    /// never. `robovln eval stop-grid` scores settings of both from a record without running
    /// them. For the HCM shipped before DAgger the pick on val_seen lost strict SR on
    /// val_unseen, where no setting gained more than one episode in 320 (docs/results.md)
    /// [probability].
    pub stop_phase_floor: f64,
    /// The tick of an episode from which `agent.stop_phase_floor` applies [ticks].
    pub stop_phase_floor_tick: u32,
    /// A flat agent (Seq2Seq, PM, CMA, `hcm_flat`) takes its previous command as an input, as
    /// the paper's do. Taught with the expert's, which the next command almost repeats, it
    /// learns to copy it, and from rest at an episode's start it stays at rest; off (the small
    /// profile's default), the input is zero. Weights record which they were trained with. The
    /// HCM's low level always takes it [bool].
    pub feed_previous_command: bool,
    /// Diagnostic: a hierarchical agent's low level follows the oracle's sub-goals instead of
    /// its high level's (the high level still gives the visual features), which bounds what
    /// the low level alone can do [bool].
    pub oracle_subgoals: bool,
}

/// The agents robovln can run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum AgentKind {
    /// The oracle's sub-goals and the feedback controller on the reference path.
    Expert,
    /// The Hierarchical Cross-Modal agent.
    Hcm,
    /// Flat Seq2Seq baseline.
    Seq2seq,
    /// Flat Progress Monitor baseline.
    Pm,
    /// Flat Cross-Modal Attention baseline.
    Cma,
    /// Uniformly random velocities, each held for a second; stops at random, about as
    /// often as the expert's episodes end.
    Random,
    /// HCM ablation without vision.
    HcmNovision,
    /// HCM ablation with the hierarchy flattened (sub-goal supervision kept).
    HcmFlat,
    /// HCM ablation with early RGB-D fusion.
    HcmEarlyFusion,
}

impl AgentKind {
    /// The name the config and the command line use.
    pub fn name(self) -> &'static str {
        match self {
            Self::Expert => "expert",
            Self::Hcm => "hcm",
            Self::Seq2seq => "seq2seq",
            Self::Pm => "pm",
            Self::Cma => "cma",
            Self::Random => "random",
            Self::HcmNovision => "hcm_novision",
            Self::HcmFlat => "hcm_flat",
            Self::HcmEarlyFusion => "hcm_early_fusion",
        }
    }

    /// Flat agents send (v, ω, stop) themselves; the controller passes it through its safety
    /// stage instead of running a low level.
    pub fn is_flat(self) -> bool {
        matches!(
            self,
            Self::Seq2seq | Self::Pm | Self::Cma | Self::Random | Self::HcmFlat
        )
    }
}

/// Model size profiles.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum Profile {
    /// 64×64 RGB-D, d_model 128, LSTM 256; trained weights ship in `assets/`.
    Small,
    /// The paper's sizes: RGB 224², depth 256², d_model 256, FF 1024, LSTM 512.
    Paper,
}

impl Profile {
    /// The name the config uses, and weight files record.
    pub fn name(self) -> &'static str {
        match self {
            Self::Small => "small",
            Self::Paper => "paper",
        }
    }
}

/// Instruction encoders.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum TextEncoder {
    /// Word embeddings learned over the dataset's vocabulary.
    Learned,
    /// all-MiniLM-L6-v2 (384-d), from `robovln assets fetch`.
    Minilm,
}

/// RGB encoders.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum RgbEncoder {
    /// A small CNN trained with the agent.
    Cnn,
    /// torchvision's ImageNet MobileNetV2, frozen, from `robovln assets fetch`.
    MobilenetV2,
}

impl Default for AgentConfig {
    fn default() -> Self {
        Self {
            kind: AgentKind::Hcm,
            profile: Profile::Small,
            weights_dir: "assets/small".into(),
            ensemble: Vec::new(),
            reasoner_period: 0,
            text_encoder: TextEncoder::Learned,
            rgb_encoder: RgbEncoder::Cnn,
            rgb_input_px: 64,
            depth_input_px: 64,
            max_instruction_tokens: INSTRUCTION_MAX_TOKENS,
            visual_grid: 4,
            d_model: 128,
            heads: 4,
            ff_dim: 256,
            dropout: 0.25,
            high_hidden: 256,
            low_hidden: 256,
            low_layers: 1,
            rgb_feature_dim: 128,
            depth_feature_dim: 64,
            subgoal_embedding_dim: 32,
            stop_probability: 0.5,
            stop_phase_ticks: 1,
            stop_phase_probability: 0.0,
            earliest_stop_tick: 0,
            feed_previous_subgoal: false,
            progress_head: false,
            lookahead_head: false,
            instruction_attention: false,
            odometry: false,
            top_down_map: false,
            top_down_floor_colour: false,
            attention_match: false,
            goal_query: false,
            depth_scan_bins: 0,
            stop_phase_progress: 1.0,
            stop_phase_floor: 1.0,
            stop_phase_floor_tick: 0,
            feed_previous_command: false,
            oracle_subgoals: false,
        }
    }
}

impl AgentConfig {
    pub(crate) fn validate(&self) -> Rule {
        within_int("agent.reasoner_period", self.reasoner_period, 0, 10_000)?;
        ensure(
            self.ensemble.len() <= MAX_ENSEMBLE,
            "agent.ensemble",
            self.ensemble.len(),
            format_args!("names too many weights directories (at most {MAX_ENSEMBLE})"),
        )?;
        within_int("agent.rgb_input_px", self.rgb_input_px, 16, 1024)?;
        within_int("agent.depth_input_px", self.depth_input_px, 16, 1024)?;
        within_int(
            "agent.max_instruction_tokens",
            self.max_instruction_tokens,
            1,
            INSTRUCTION_MAX_TOKENS,
        )?;
        within_int("agent.visual_grid", self.visual_grid, 1, 16)?;
        within_int("agent.d_model", self.d_model, 1, 8192)?;
        within_int("agent.heads", self.heads, 1, self.d_model)?;
        ensure(
            self.d_model.is_multiple_of(self.heads),
            "agent.heads",
            self.heads,
            format_args!("must divide agent.d_model ({})", self.d_model),
        )?;
        within_int("agent.ff_dim", self.ff_dim, 1, 65_536)?;
        ensure(
            self.dropout.is_finite() && (0.0..1.0).contains(&self.dropout),
            "agent.dropout",
            self.dropout,
            "must be at least 0 and below 1",
        )?;
        within_int("agent.high_hidden", self.high_hidden, 1, 8192)?;
        within_int("agent.low_hidden", self.low_hidden, 1, 8192)?;
        within_int("agent.low_layers", self.low_layers, 1, 8)?;
        within_int("agent.rgb_feature_dim", self.rgb_feature_dim, 1, 8192)?;
        within_int("agent.depth_feature_dim", self.depth_feature_dim, 1, 8192)?;
        within_int("agent.depth_scan_bins", self.depth_scan_bins, 0, 64)?;
        within_int(
            "agent.subgoal_embedding_dim",
            self.subgoal_embedding_dim,
            1,
            1024,
        )?;
        self.validate_stop_rule()
    }

    /// The stop settings: thresholds within [0, 1], tick counts bounded.
    fn validate_stop_rule(&self) -> Rule {
        ensure(
            self.stop_probability > 0.0 && self.stop_probability <= 1.0,
            "agent.stop_probability",
            self.stop_probability,
            "must be above 0 and at most 1",
        )?;
        within_int("agent.stop_phase_ticks", self.stop_phase_ticks, 0, 100_000)?;
        within_int(
            "agent.earliest_stop_tick",
            self.earliest_stop_tick,
            0,
            100_000,
        )?;
        ensure(
            (0.0..=1.0).contains(&self.stop_phase_probability),
            "agent.stop_phase_probability",
            self.stop_phase_probability,
            "must be at least 0 and at most 1",
        )?;
        ensure(
            (0.0..=1.0).contains(&self.stop_phase_progress),
            "agent.stop_phase_progress",
            self.stop_phase_progress,
            "must be at least 0 and at most 1",
        )?;
        ensure(
            (0.0..=1.0).contains(&self.stop_phase_floor),
            "agent.stop_phase_floor",
            self.stop_phase_floor,
            "must be at least 0 and at most 1",
        )?;
        within_int(
            "agent.stop_phase_floor_tick",
            self.stop_phase_floor_tick,
            0,
            100_000,
        )
    }
}

use std::path::PathBuf;

use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

use crate::validate::{Rule, ensure, non_negative, positive, within_int};

/// Imitation learning from the expert's demonstrations.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(default, deny_unknown_fields)]
pub struct TrainConfig {
    /// Directory of collected demonstrations (`robovln collect`) [path].
    pub demos_dir: PathBuf,
    /// Seed for initialisation and episode order [integer].
    pub seed: u64,
    /// AdamW learning rate [1/step].
    pub learning_rate: f64,
    /// AdamW decoupled weight decay [fraction].
    pub weight_decay: f64,
    /// Most passes over the training episodes [epochs].
    pub max_epochs: u32,
    /// Stop after this many epochs without a lower `val_seen` loss [epochs].
    pub patience: u32,
    /// Truncated backpropagation through time, in chunks of this many steps [steps].
    pub tbptt_steps: u32,
    /// Episodes trained side by side per optimiser step, each window of each in its own lane
    /// (the reference code used one; eight train about twice as many steps a second on two
    /// cores) [episodes].
    pub batch_episodes: u32,
    /// Weight of the stop term beside the (v, ω) regression [weight].
    pub stop_loss_weight: f64,
    /// Weight of the steps that stop, beside those that do not, inside the stop term: a
    /// demonstration stops on one step in a few hundred, and unweighted the stop head learns
    /// never to reach `agent.stop_probability` [weight].
    pub stop_positive_weight: f64,
    /// Weights of the four sub-goals (forward, left, right, stop phase) in the sub-goal
    /// cross-entropy, a weighted mean over the steps: above 1, a sub-goal counts more than
    /// its share of the demonstrations. All equal is the plain cross-entropy [weights].
    pub subgoal_weights: [f64; 4],
    /// Weight of the Progress Monitor's auxiliary progress loss [weight].
    pub progress_loss_weight: f64,
    /// Weight of the look-ahead loss of a high level with `agent.lookahead_head`: the mean
    /// squared error of where it puts the expert 1 s and 3 s later, each over its scale
    /// (1 m and 3 m) [weight].
    pub lookahead_loss_weight: f64,
    /// Chunks of demonstrations (16 episodes each) an epoch trains on, taken in turn from
    /// shuffled passes over the train split; 0 is one whole pass. Shorter epochs validate,
    /// checkpoint and export more often [chunks].
    pub epoch_chunks: u32,
    /// Chunks of val_seen demonstrations the validation loss is taken over, the first ones in
    /// file order; 0 is all of them [chunks].
    pub val_chunks: u32,
    /// Threads for training, each computing the loss and gradient of its share of a window's
    /// `batch_episodes` lanes (at most that many threads). A run is repeatable for a seed and
    /// a thread count; runs on different counts round their sums differently and part after
    /// some steps. Two threads train 1.5 to 1.8 times as fast as one on two free cores
    /// [threads].
    pub threads: u32,
    /// A hierarchical agent's high level that takes its previous sub-goal
    /// (`agent.feed_previous_subgoal`) is fed its own previous choice while it trains, as it
    /// is when it drives, instead of the oracle's, which it learns to copy. Its choices are
    /// picked with `agent.stop_phase_probability` alone, so `agent.earliest_stop_tick` and a
    /// progress head's `agent.stop_phase_progress` must keep their defaults [bool].
    pub own_previous_subgoal: bool,
    /// A hierarchical agent's low level is fed its high level's own choice while it trains,
    /// as it is when the agent drives, instead of the oracle's sub-goal, which its high level
    /// gets wrong on more than half the steps. The choice is picked as for
    /// `own_previous_subgoal`. With `trainable = ["lstm.", "action_head.", "stop_head.",
    /// "subgoal_embedding."]` (the low level's parameters) it fits a low level to a trained,
    /// frozen high level [bool].
    pub low_level_own_subgoal: bool,
    /// Only the parameters whose names start with one of these learn; the rest keep their
    /// `--init` (or seeded) values. `["high.progress."]` fits a progress head
    /// (`agent.progress_head`) on top of frozen trained weights. Empty, all learn; a prefix
    /// that names no parameter is refused [names].
    pub trainable: Vec<String>,
    /// Each train episode is played mirrored, left for right, with this probability: its
    /// frames flipped, "left" and "right" swapped in its instruction and its sub-goals, its
    /// turn rates and sideways motion negated. A mirrored scene is as real as the scene, so
    /// the agent sees twice the layouts and cannot favour one turn. Validation is never
    /// mirrored; 0 plays every episode as it was collected [probability].
    pub mirror_probability: f64,
    /// Over the last this many epochs up to `max_epochs`, the learning rate falls step by
    /// step in a straight line from `learning_rate` to 0; before them it holds. 0 holds it to
    /// the end. A constant rate's noise keeps the weights circling a minimum that a falling one
    /// lets them settle into; `--init` with `decay_epochs = max_epochs` anneals trained
    /// weights. The fall is planned over `max_epochs`, so a resume that raises it moves the
    /// fall [epochs].
    pub decay_epochs: u32,
}

impl Default for TrainConfig {
    fn default() -> Self {
        Self {
            demos_dir: ".robovln/demos".into(),
            seed: 0,
            learning_rate: 1e-4,
            weight_decay: 0.01,
            max_epochs: 30,
            patience: 3,
            tbptt_steps: 100,
            batch_episodes: 8,
            stop_loss_weight: 1.0,
            stop_positive_weight: 20.0,
            subgoal_weights: [1.0; 4],
            progress_loss_weight: 0.5,
            lookahead_loss_weight: 1.0,
            epoch_chunks: 0,
            val_chunks: 0,
            threads: 1,
            own_previous_subgoal: false,
            low_level_own_subgoal: false,
            trainable: Vec::new(),
            mirror_probability: 0.0,
            decay_epochs: 0,
        }
    }
}

impl TrainConfig {
    pub(crate) fn validate(&self) -> Rule {
        ensure(
            !self.demos_dir.as_os_str().is_empty(),
            "train.demos_dir",
            "\"\"",
            "must not be empty",
        )?;
        positive("train.learning_rate", self.learning_rate)?;
        non_negative("train.weight_decay", self.weight_decay)?;
        within_int("train.max_epochs", self.max_epochs, 1, 100_000)?;
        within_int("train.tbptt_steps", self.tbptt_steps, 1, 100_000)?;
        within_int("train.batch_episodes", self.batch_episodes, 1, 4096)?;
        non_negative("train.stop_loss_weight", self.stop_loss_weight)?;
        positive("train.stop_positive_weight", self.stop_positive_weight)?;
        for w in self.subgoal_weights {
            positive("train.subgoal_weights", w)?;
        }
        non_negative("train.progress_loss_weight", self.progress_loss_weight)?;
        non_negative("train.lookahead_loss_weight", self.lookahead_loss_weight)?;
        ensure(
            (0.0..=1.0).contains(&self.mirror_probability),
            "train.mirror_probability",
            self.mirror_probability,
            "must be within [0, 1]",
        )?;
        ensure(
            self.decay_epochs <= self.max_epochs,
            "train.decay_epochs",
            self.decay_epochs,
            format!(
                "must not exceed train.max_epochs ({}), the epochs it falls over",
                self.max_epochs
            ),
        )?;
        within_int("train.threads", self.threads, 1, 1024)?;
        ensure(
            self.threads <= self.batch_episodes,
            "train.threads",
            self.threads,
            format!(
                "must not exceed train.batch_episodes ({}): each thread trains a share of a \
                 window's lanes",
                self.batch_episodes
            ),
        )
    }
}

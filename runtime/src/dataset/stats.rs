//! `stats.json`: the share of candidates the expert filter kept, episode counts, expert
//! trajectory lengths, instruction lengths and the distribution of oracle high-level actions,
//! per split and over all; and the table `robovln dataset stats` prints from it.

use std::fmt::Write as _;
use std::path::Path;

use robovln_sim::episode::vocab::tokenize;
use robovln_sim::oracle::HighLevelAction;
use serde::{Deserialize, Serialize};

use super::{DatasetError, SPLITS, Split};

/// The oracle's four actions, in label order.
pub const ACTIONS: [&str; 4] = ["forward", "left", "right", "stop"];

/// Counts of one split (or of all).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct SplitTally {
    /// Episodes kept.
    pub kept: u32,
    /// Candidates the expert replayed.
    pub replayed: u32,
    /// Dropped: the expert was stuck.
    pub dropped_stuck: u32,
    /// Dropped: the expert never arrived.
    pub dropped_never_arrived: u32,
    /// Share of replayed candidates kept.
    pub kept_share: f64,
    /// Expert steps over the kept episodes.
    pub expert_steps_total: u64,
    /// Mean expert steps per episode.
    pub expert_steps_mean: f64,
    /// Longest expert trajectory [steps].
    pub expert_steps_max: u64,
    /// Instruction words (punctuation left out) over the kept episodes.
    pub instruction_words_total: u64,
    /// Mean instruction length [words].
    pub instruction_words_mean: f64,
    /// Mean geodesic start-to-goal distance [m].
    pub geodesic_m_mean: f64,
    /// Sum behind the mean [m].
    pub geodesic_m_total: f64,
    /// Oracle labels over every expert step: forward, left, right, stop.
    pub oracle_actions: [u64; 4],
    /// The same as shares.
    pub oracle_action_shares: [f64; 4],
    /// Expert steps of each kept episode, for the figure.
    #[serde(default)]
    pub expert_steps_per_episode: Vec<u32>,
}

impl SplitTally {
    /// Adds another tally's counts.
    pub fn add(&mut self, o: &SplitTally) {
        self.kept += o.kept;
        self.replayed += o.replayed;
        self.dropped_stuck += o.dropped_stuck;
        self.dropped_never_arrived += o.dropped_never_arrived;
        self.expert_steps_total += o.expert_steps_total;
        self.expert_steps_max = self.expert_steps_max.max(o.expert_steps_max);
        self.instruction_words_total += o.instruction_words_total;
        self.geodesic_m_total += o.geodesic_m_total;
        for (a, b) in self.oracle_actions.iter_mut().zip(o.oracle_actions) {
            *a += b;
        }
        self.expert_steps_per_episode
            .extend_from_slice(&o.expert_steps_per_episode);
    }

    /// Records one kept episode.
    pub fn record(
        &mut self,
        steps: usize,
        text: &str,
        geodesic_m: f64,
        labels: &[HighLevelAction],
    ) {
        let words = tokenize(text)
            .iter()
            .filter(|t| t.chars().any(char::is_alphanumeric))
            .count();
        self.expert_steps_total += steps as u64;
        self.expert_steps_max = self.expert_steps_max.max(steps as u64);
        self.expert_steps_per_episode
            .push(u32::try_from(steps).unwrap_or(u32::MAX));
        self.instruction_words_total += words as u64;
        self.geodesic_m_total += geodesic_m;
        for &l in labels {
            self.oracle_actions[l as usize] += 1;
        }
    }

    fn finish(&mut self) {
        let per = |total: f64, n: u32| if n == 0 { 0.0 } else { total / f64::from(n) };
        self.kept_share = per(f64::from(self.kept), self.replayed);
        self.expert_steps_mean = per(self.expert_steps_total as f64, self.kept);
        self.instruction_words_mean = per(self.instruction_words_total as f64, self.kept);
        self.geodesic_m_mean = per(self.geodesic_m_total, self.kept);
        let labels: u64 = self.oracle_actions.iter().sum();
        self.oracle_action_shares = self.oracle_actions.map(|n| {
            if labels == 0 {
                0.0
            } else {
                n as f64 / labels as f64
            }
        });
    }
}

/// One tally per split.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct PerSplit {
    /// `train`.
    pub train: SplitTally,
    /// `val_seen`.
    pub val_seen: SplitTally,
    /// `val_unseen`.
    pub val_unseen: SplitTally,
    /// `test_homes`.
    pub test_homes: SplitTally,
}

/// Everything `stats.json` holds.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BuildStats {
    /// The dataset seed.
    pub seed: u64,
    /// Threads the build ran on.
    pub threads: usize,
    /// Scenes planned (procedural and homes).
    pub scenes: usize,
    /// Scenes left out, and why.
    pub skipped_scenes: Vec<String>,
    /// Words in the vocabulary, the two special ones included.
    pub vocabulary: usize,
    /// Share of replayed candidates kept, over all splits.
    pub kept_share: f64,
    /// Per split.
    pub splits: PerSplit,
    /// Over all splits.
    pub total: SplitTally,
    /// Wall-clock time of the build on this machine: a benchmark, not part of the data [s].
    pub build_seconds: f64,
}

impl BuildStats {
    /// Empty, before the build.
    pub fn new(seed: u64, threads: usize) -> Self {
        Self {
            seed,
            threads,
            scenes: 0,
            skipped_scenes: Vec::new(),
            vocabulary: 0,
            kept_share: 0.0,
            splits: PerSplit::default(),
            total: SplitTally::default(),
            build_seconds: 0.0,
        }
    }

    /// The tally of one split.
    pub fn tally_mut(&mut self, split: Split) -> &mut SplitTally {
        let p = &mut self.splits;
        match split {
            Split::Train => &mut p.train,
            Split::ValSeen => &mut p.val_seen,
            Split::ValUnseen => &mut p.val_unseen,
            Split::TestHomes => &mut p.test_homes,
        }
    }

    /// Every split with its tally, in split order.
    pub fn each(&self) -> [(Split, &SplitTally); 4] {
        let p = &self.splits;
        [
            (Split::Train, &p.train),
            (Split::ValSeen, &p.val_seen),
            (Split::ValUnseen, &p.val_unseen),
            (Split::TestHomes, &p.test_homes),
        ]
    }

    /// Computes the shares and means of each split, then sums them into the total.
    pub fn finish(&mut self) {
        let mut total = SplitTally::default();
        for split in SPLITS {
            let t = self.tally_mut(split);
            t.finish();
            total.add(t);
        }
        total.finish();
        self.kept_share = total.kept_share;
        self.total = total;
    }

    /// Writes `stats.json`.
    pub fn save(&self, path: &Path) -> Result<(), DatasetError> {
        let text = serde_json::to_string_pretty(self)
            .map_err(|e| DatasetError::Runtime(format!("cannot encode statistics: {e}")))?;
        std::fs::write(path, text + "\n")
            .map_err(|e| DatasetError::Runtime(format!("{}: cannot write: {e}", path.display())))
    }

    /// Reads `stats.json`.
    pub fn load(path: &Path) -> Result<Self, DatasetError> {
        let text = std::fs::read_to_string(path).map_err(|e| {
            DatasetError::BadInput(format!(
                "{}: cannot read: {e} (is this a directory `robovln dataset build` wrote?)",
                path.display()
            ))
        })?;
        serde_json::from_str(&text)
            .map_err(|e| DatasetError::BadInput(format!("{}: {e}", path.display())))
    }

    /// The table `robovln dataset stats` prints.
    pub fn table(&self) -> String {
        let mut s = String::new();
        let _ = writeln!(
            s,
            "{:<11} {:>8} {:>6} {:>10} {:>9} {:>9} {:>7} {:>6} {:>6} {:>6} {:>6}",
            "split",
            "episodes",
            "kept",
            "steps_mean",
            "steps_max",
            "words",
            "geo_m",
            "fwd",
            "left",
            "right",
            "stop"
        );
        let rows = self
            .each()
            .into_iter()
            .filter(|(_, t)| t.replayed > 0)
            .map(|(s, t)| (s.name(), t))
            .chain(std::iter::once(("all", &self.total)));
        for (name, t) in rows {
            let sh = t.oracle_action_shares.map(|x| format!("{:.1}%", 100.0 * x));
            let _ = writeln!(
                s,
                "{:<11} {:>8} {:>5.1}% {:>10.1} {:>9} {:>9.1} {:>7.2} {:>6} {:>6} {:>6} {:>6}",
                name,
                t.kept,
                100.0 * t.kept_share,
                t.expert_steps_mean,
                t.expert_steps_max,
                t.instruction_words_mean,
                t.geodesic_m_mean,
                sh[0],
                sh[1],
                sh[2],
                sh[3]
            );
        }
        let _ = writeln!(
            s,
            "\nkept {:.1}% of {} replayed candidates ({} stuck, {} never arrived); {} scenes, \
             vocabulary of {} words; built in {:.1} s on {} threads",
            100.0 * self.kept_share,
            self.total.replayed,
            self.total.dropped_stuck,
            self.total.dropped_never_arrived,
            self.scenes,
            self.vocabulary,
            self.build_seconds,
            self.threads
        );
        for why in &self.skipped_scenes {
            let _ = writeln!(s, "left out: {why}");
        }
        s
    }
}

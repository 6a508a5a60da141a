use std::path::PathBuf;

use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

use crate::validate::{Rule, ensure};

/// What to run, with which seed, and where its outputs go.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(default, deny_unknown_fields)]
pub struct RunConfig {
    /// Run name; outputs go under `{out_dir}/{name}/` [text].
    pub name: String,
    /// Directory holding the runs [path].
    pub out_dir: PathBuf,
    /// How the roles are clocked: `lockstep` (simulated time, deterministic) or `realtime`
    /// (each role on the monotonic clock) [mode].
    pub mode: Mode,
    /// Dataset split to evaluate, such as `val_unseen` [split name].
    pub split: String,
    /// Episodes to run from the split, in file order; 0 runs them all [episodes].
    pub episodes: u32,
    /// Episodes passed over at the split's start before `episodes` are taken, so a held-out
    /// range (say episodes 41–80) runs without its first 40 [episodes].
    pub skip_episodes: u32,
    /// This run takes every `shard_count`-th of those episodes, starting at this one (0-based),
    /// so an evaluation spreads over machines; `robovln eval merge` joins the shards [index].
    pub shard_index: u32,
    /// Shards the episodes are dealt into; 1 runs them all [shards].
    pub shard_count: u32,
    /// Seed for everything random in the run [integer].
    pub seed: u64,
    /// Run the roles as threads of one process instead of separate processes [bool].
    pub in_process: bool,
    /// Worker threads for dataset building, rendering and evaluation; 0 uses every core [threads].
    pub threads: u32,
    /// Where `robovln assets fetch` puts optional assets: Sweet Home 3D homes, encoders [path].
    pub assets_dir: PathBuf,
}

/// How the roles share time.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum Mode {
    /// Simulated time; every role waits for its peer, so runs are bit-for-bit repeatable.
    Lockstep,
    /// Every role on `CLOCK_MONOTONIC` with latest-value inputs and staleness limits.
    Realtime,
}

impl Mode {
    /// The name the config file uses.
    pub fn name(self) -> &'static str {
        match self {
            Self::Lockstep => "lockstep",
            Self::Realtime => "realtime",
        }
    }
}

impl Default for RunConfig {
    fn default() -> Self {
        Self {
            name: "default".into(),
            out_dir: "runs".into(),
            mode: Mode::Lockstep,
            split: "val_unseen".into(),
            episodes: 10,
            skip_episodes: 0,
            shard_index: 0,
            shard_count: 1,
            seed: 0,
            in_process: false,
            threads: 0,
            assets_dir: ".robovln/assets".into(),
        }
    }
}

impl RunConfig {
    pub(crate) fn validate(&self) -> Rule {
        crate::validate::within_int("run.shard_count", self.shard_count, 1, 1_000_000)?;
        ensure(
            self.shard_index < self.shard_count,
            "run.shard_index",
            self.shard_index,
            format_args!("must be below run.shard_count ({})", self.shard_count),
        )?;
        ensure(
            is_file_name(&self.name),
            "run.name",
            format_args!("{:?}", self.name),
            "must be a plain directory name: letters, digits, '-', '_' or '.', not starting with '.'",
        )?;
        ensure(
            !self.out_dir.as_os_str().is_empty(),
            "run.out_dir",
            "\"\"",
            "must not be empty",
        )?;
        ensure(
            !self.assets_dir.as_os_str().is_empty(),
            "run.assets_dir",
            "\"\"",
            "must not be empty",
        )?;
        ensure(
            is_file_name(&self.split),
            "run.split",
            format_args!("{:?}", self.split),
            "must be a split name such as train, val_seen or val_unseen",
        )
    }
}

/// A single path component that is safe on every file system and never climbs out of its parent.
pub(crate) fn is_file_name(name: &str) -> bool {
    !name.is_empty()
        && !name.starts_with('.')
        && name
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || matches!(c, '-' | '_' | '.'))
}

//! The Robo-VLN benchmark on disk: building it (scenes, episodes, the expert filter), checking
//! it, and its statistics. It lives in the runtime because the build replays every episode with
//! the expert feedback controller of `policy::rt` in the world of `sim_backend`.
//!
//! Layout of a dataset directory, as VLN-CE lays one out:
//! `{split}/{split}.json.gz`, `{split}/{split}_gt.json.gz`, `scenes/…/*.glb`, `vocab.json`,
//! `stats.json` and, from `robovln dataset stats`, `stats.png`.

pub mod build;
pub mod check;
pub mod expert;
pub mod figure;
pub mod furniture;
pub mod stats;
pub mod world;
pub mod world_figure;
pub mod world_stats;

use std::path::{Path, PathBuf};

use robovln_sim::SimError;

/// The benchmark's splits.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Split {
    /// Procedural scenes the agents train on.
    Train,
    /// New episodes in the training scenes.
    ValSeen,
    /// Held-out procedural scenes.
    ValUnseen,
    /// The Sweet Home 3D homes: evaluation only, never trained on.
    TestHomes,
}

/// Every split, in file order.
pub const SPLITS: [Split; 4] = [
    Split::Train,
    Split::ValSeen,
    Split::ValUnseen,
    Split::TestHomes,
];

impl Split {
    /// The name on disk and on the command line.
    pub fn name(self) -> &'static str {
        match self {
            Self::Train => "train",
            Self::ValSeen => "val_seen",
            Self::ValUnseen => "val_unseen",
            Self::TestHomes => "test_homes",
        }
    }

    /// The split of a name.
    pub fn parse(name: &str) -> Option<Self> {
        SPLITS.into_iter().find(|s| s.name() == name)
    }
}

/// `{dir}/{split}/{split}.json.gz`.
pub fn split_file(dir: &Path, split: Split) -> PathBuf {
    dir.join(split.name())
        .join(format!("{}.json.gz", split.name()))
}

/// `{dir}/{split}/{split}_gt.json.gz`.
pub fn split_gt_file(dir: &Path, split: Split) -> PathBuf {
    dir.join(split.name())
        .join(format!("{}_gt.json.gz", split.name()))
}

/// Where a dataset's scenes are.
pub fn scenes_dir(dir: &Path) -> PathBuf {
    dir.join("scenes")
}

/// Why a dataset could not be built, read or checked.
#[derive(Debug, thiserror::Error)]
pub enum DatasetError {
    /// A file, key or value at fault, named in the message.
    #[error("{0}")]
    BadInput(String),
    /// The input was fine but the work failed.
    #[error("{0}")]
    Runtime(String),
}

impl From<SimError> for DatasetError {
    fn from(e: SimError) -> Self {
        // A file that cannot be read was named by the user; one that cannot be written is the
        // machine's failure.
        match e {
            SimError::Io { action, .. } if !action.contains("read") => Self::Runtime(e.to_string()),
            _ => Self::BadInput(e.to_string()),
        }
    }
}

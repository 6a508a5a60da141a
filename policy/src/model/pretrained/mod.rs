//! Pretrained encoders fetched by `robovln assets fetch`, frozen: all-MiniLM-L6-v2 for the
//! instruction (per-token features) and torchvision's ImageNet MobileNetV2 for RGB (a pooled
//! spatial grid). Each loads from its own directory under the assets directory and says which
//! file is missing, and how to get it, when it cannot.

pub mod legacy_pth;
pub mod minilm;
pub mod mobilenet;

use std::path::{Path, PathBuf};

/// Why a pretrained encoder could not be loaded or run.
#[derive(Debug, thiserror::Error)]
pub enum PretrainedError {
    /// A file is missing: the assets were not fetched.
    #[error("{}: missing; run `robovln assets fetch` to get it", .0.display())]
    Missing(PathBuf),
    /// A file is there but unreadable.
    #[error("{}: {why}", .path.display())]
    Unreadable { path: PathBuf, why: String },
    /// The model failed on its input.
    #[error("{0}")]
    Model(#[from] candle_core::Error),
}

/// `dir/name`, which must exist.
fn required(dir: &Path, name: &str) -> Result<PathBuf, PretrainedError> {
    let p = dir.join(name);
    if p.is_file() {
        Ok(p)
    } else {
        Err(PretrainedError::Missing(p))
    }
}

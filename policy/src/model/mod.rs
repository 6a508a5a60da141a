//! The learned models in candle: the HCM agent (visual encoders, cross-modal high level, the
//! low level with `rt`'s layout, which also checks and benchmarks `rt` against candle) and its
//! training; the flat baselines (Seq2Seq, Progress Monitor, Cross-Modal Attention) and the
//! flattened-HCM ablation.

pub mod attention;
pub mod encoders;
pub mod flat;
pub mod hcm;
pub mod high_level;
pub mod low_level;
pub mod pretrained;
pub mod trainer;

/// The vocabulary's unknown-word index (`<UNK>`, after `<PAD>` at 0).
pub const UNKNOWN_TOKEN: u32 = 1;

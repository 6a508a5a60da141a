//! The learned models in candle: the low-level policy with `rt`'s layout (which checks and
//! benchmarks `rt` against candle), the small visual encoders, and the low level's training.
//! The HCM high level and the baselines arrive with the rest of their issue.

pub mod encoders;
pub mod low_level;
pub mod train_low;

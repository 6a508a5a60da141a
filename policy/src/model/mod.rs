//! The learned models in candle: today the low-level policy with `rt`'s layout, which checks
//! and benchmarks `rt` against candle; the HCM high level and the baselines arrive with their
//! issue.

pub mod low_level;

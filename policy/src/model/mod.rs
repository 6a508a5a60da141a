//! The learned models in candle: the HCM agent (visual encoders, cross-modal high level, the
//! low level with `rt`'s layout, which also checks and benchmarks `rt` against candle) and its
//! training; the flat baselines (Seq2Seq, Progress Monitor, Cross-Modal Attention) and the
//! flattened-HCM ablation.

pub mod adamw;
pub mod attention;
pub mod encoders;
pub mod flat;
pub mod hcm;
pub mod high_level;
pub mod lookahead;
pub mod low_level;
pub mod odometry;
pub mod pretrained;
pub mod shares;
pub mod top_down;
pub mod trainer;

/// The vocabulary's unknown-word index (`<UNK>`, after `<PAD>` at 0).
pub const UNKNOWN_TOKEN: u32 = 1;

/// `tokens` with every index past a vocabulary of `vocabulary` words read as unknown, so a
/// word the training split never had cannot index past an embedding.
pub fn known_tokens(
    tokens: &candle_core::Tensor,
    vocabulary: usize,
) -> candle_core::Result<candle_core::Tensor> {
    let limit = (vocabulary as u32).saturating_sub(1);
    let ids: Vec<u32> = tokens
        .flatten_all()?
        .to_vec1::<u32>()?
        .into_iter()
        .map(|t| if t > limit { UNKNOWN_TOKEN } else { t })
        .collect();
    candle_core::Tensor::from_vec(ids, tokens.dims(), tokens.device())
}

//! Weights for tests: a low-level policy with deterministic pseudo-random values.

#![allow(dead_code)] // each test binary uses part of it

use robovln_policy::rt::low_level::SUBGOALS;
use robovln_policy::rt::weights::TensorFile;

/// Values in [-scale, scale) from a fixed hash of `(i, salt)`.
pub fn values(n: usize, salt: u64, scale: f32) -> Vec<f32> {
    (0..n as u64)
        .map(|i| {
            let mut x =
                i.wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ salt.wrapping_mul(0xD1B5_4A32_D192_ED03);
            x ^= x >> 29;
            x = x.wrapping_mul(0xBF58_476D_1CE4_E5B9);
            x ^= x >> 32;
            ((x % 20_000) as f32 / 10_000.0 - 1.0) * scale
        })
        .collect()
}

/// A low-level policy's tensors: RGB `rgb`, depth `depth`, embedding `e`, `layers` LSTM layers of `h`.
pub fn policy_file(rgb: usize, depth: usize, e: usize, h: usize, layers: usize) -> TensorFile {
    let mut f = TensorFile::default();
    let s = 1.0 / (h as f32).sqrt();
    f.insert(
        "subgoal_embedding.weight",
        &[SUBGOALS, e],
        values(SUBGOALS * e, 1, 1.0),
    );
    for k in 0..layers {
        let width = if k == 0 { rgb + depth + e } else { h };
        let salt = 10 + k as u64 * 4;
        f.insert(
            &format!("lstm.weight_ih_l{k}"),
            &[4 * h, width],
            values(4 * h * width, salt, s),
        );
        f.insert(
            &format!("lstm.weight_hh_l{k}"),
            &[4 * h, h],
            values(4 * h * h, salt + 1, s),
        );
        f.insert(
            &format!("lstm.bias_ih_l{k}"),
            &[4 * h],
            values(4 * h, salt + 2, s),
        );
        f.insert(
            &format!("lstm.bias_hh_l{k}"),
            &[4 * h],
            values(4 * h, salt + 3, s),
        );
    }
    f.insert("action_head.weight", &[2, h + 2], values(2 * (h + 2), 3, s));
    f.insert("action_head.bias", &[2], values(2, 4, s));
    f.insert("stop_head.weight", &[1, h + 2], values(h + 2, 5, s));
    f.insert("stop_head.bias", &[1], values(1, 6, s));
    for (k, v) in [
        ("profile", "test"),
        ("v_max", "1"),
        ("w_max", "1"),
        ("rgb_features", &rgb.to_string()),
        ("depth_features", &depth.to_string()),
    ] {
        f.metadata.insert(k.into(), v.to_string());
    }
    f
}

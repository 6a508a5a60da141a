//! The arithmetic the policy is made of: a matrix-vector product with bias, and the
//! activations. The product picks the widest instructions the CPU has once, at first use.

use std::sync::OnceLock;

/// Logistic sigmoid.
#[inline]
pub fn sigmoid(x: f32) -> f32 {
    1.0 / (1.0 + (-x).exp())
}

/// Hyperbolic tangent.
#[inline]
pub fn tanh(x: f32) -> f32 {
    x.tanh()
}

type MatVec = fn(&[f32], &[f32], &[f32], &mut [f32]);

/// `out = W·x + bias` for a row-major `W` of `out.len()` rows and `x.len()` columns.
///
/// # Panics
/// When the slices disagree in size: callers size them once, at construction.
#[inline]
pub fn matvec_bias(w: &[f32], x: &[f32], bias: &[f32], out: &mut [f32]) {
    assert!(
        w.len() == out.len() * x.len() && bias.len() == out.len(),
        "matvec_bias: sizes disagree"
    );
    static KERNEL: OnceLock<MatVec> = OnceLock::new();
    (KERNEL.get_or_init(select))(w, x, bias, out);
}

fn select() -> MatVec {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma") {
        return matvec_avx2;
    }
    matvec_portable
}

/// Eight independent partial sums per row, so the compiler keeps them in vector registers.
#[inline(always)]
fn matvec_body(w: &[f32], x: &[f32], bias: &[f32], out: &mut [f32]) {
    let cols = x.len();
    for ((o, row), b) in out.iter_mut().zip(w.chunks_exact(cols)).zip(bias) {
        let mut acc = [0.0f32; 8];
        let (row_body, row_tail) = row.split_at(cols - cols % 8);
        let (x_body, x_tail) = x.split_at(cols - cols % 8);
        for (r, v) in row_body.chunks_exact(8).zip(x_body.chunks_exact(8)) {
            for k in 0..8 {
                acc[k] = r[k].mul_add(v[k], acc[k]);
            }
        }
        let mut sum =
            ((acc[0] + acc[4]) + (acc[1] + acc[5])) + ((acc[2] + acc[6]) + (acc[3] + acc[7]));
        for (r, v) in row_tail.iter().zip(x_tail) {
            sum = r.mul_add(*v, sum);
        }
        *o = sum + b;
    }
}

fn matvec_portable(w: &[f32], x: &[f32], bias: &[f32], out: &mut [f32]) {
    matvec_body(w, x, bias, out);
}

#[cfg(target_arch = "x86_64")]
fn matvec_avx2(w: &[f32], x: &[f32], bias: &[f32], out: &mut [f32]) {
    #[target_feature(enable = "avx2,fma")]
    fn wide(w: &[f32], x: &[f32], bias: &[f32], out: &mut [f32]) {
        matvec_body(w, x, bias, out);
    }
    // SAFETY: `select` only returns this kernel after detecting AVX2 and FMA on this CPU.
    unsafe { wide(w, x, bias, out) }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn matvec_matches_a_plain_loop_for_every_tail_length() {
        for cols in [1, 7, 8, 9, 31, 64, 100] {
            let rows = 5;
            let w: Vec<f32> = (0..rows * cols)
                .map(|i| ((i * 37 % 101) as f32 - 50.0) / 50.0)
                .collect();
            let x: Vec<f32> = (0..cols)
                .map(|i| ((i * 13 % 17) as f32 - 8.0) / 8.0)
                .collect();
            let b: Vec<f32> = (0..rows).map(|i| i as f32 * 0.1).collect();
            let mut out = vec![0.0; rows];
            matvec_bias(&w, &x, &b, &mut out);
            for r in 0..rows {
                let plain: f32 = (0..cols).map(|c| w[r * cols + c] * x[c]).sum::<f32>() + b[r];
                assert!(
                    (out[r] - plain).abs() < 1e-5,
                    "cols {cols} row {r}: {} vs {plain}",
                    out[r]
                );
            }
        }
    }

    #[test]
    fn activations() {
        assert!((sigmoid(0.0) - 0.5).abs() < 1e-7);
        assert!(sigmoid(-100.0) >= 0.0 && sigmoid(100.0) <= 1.0);
        assert!((tanh(0.5) - 0.5f32.tanh()).abs() < 1e-7);
    }
}

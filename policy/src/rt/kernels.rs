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

type MatVecHalf = fn(&[u16], &[f32], &[f32], &mut [f32]);

/// [`matvec_bias`] with `W` stored in bfloat16 (see [`to_half`]), accumulating in f32: half the
/// bytes per step for a product that is bound by memory bandwidth. bfloat16 widens to f32 by a
/// shift, so the widening costs next to nothing.
///
/// # Panics
/// When the slices disagree in size.
#[inline]
pub fn matvec_bias_half(w: &[u16], x: &[f32], bias: &[f32], out: &mut [f32]) {
    assert!(
        w.len() == out.len() * x.len() && bias.len() == out.len(),
        "matvec_bias_half: sizes disagree"
    );
    static KERNEL: OnceLock<MatVecHalf> = OnceLock::new();
    (KERNEL.get_or_init(select_half))(w, x, bias, out);
}

/// Where column `col` of a row of `cols` is stored in the half-precision layout. Within every
/// whole block of 16 the middle two quarters swap, because AVX2's word unpack widens a block
/// as elements 0-3 with 8-11 and 4-7 with 12-15; stored this way the two halves come out in
/// column order. The tail past the last whole block stays in place.
pub fn half_slot(col: usize, cols: usize) -> usize {
    if col >= cols - cols % 16 {
        return col;
    }
    let (block, j) = (col - col % 16, col % 16);
    block
        + match j {
            4..=7 => j + 4,
            8..=11 => j - 4,
            _ => j,
        }
}

/// A row-major `rows × cols` f32 matrix in the half-precision layout: bfloat16 bits, rounded
/// to nearest, each row arranged by [`half_slot`].
pub fn to_half(values: &[f32], cols: usize) -> Vec<u16> {
    let mut out = vec![0u16; values.len()];
    for (row_in, row_out) in values.chunks_exact(cols).zip(out.chunks_exact_mut(cols)) {
        for (c, &v) in row_in.iter().enumerate() {
            row_out[half_slot(c, cols)] = half::bf16::from_f32(v).to_bits();
        }
    }
    out
}

/// The f32 value at `(row, col)` of a matrix stored by [`to_half`].
pub fn half_value(w: &[u16], cols: usize, row: usize, col: usize) -> f32 {
    half::bf16::from_bits(w[row * cols + half_slot(col, cols)]).to_f32()
}

fn select_half() -> MatVecHalf {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma") {
        return matvec_half_avx2;
    }
    matvec_half_portable
}

fn matvec_half_portable(w: &[u16], x: &[f32], bias: &[f32], out: &mut [f32]) {
    let cols = x.len();
    for (r, (o, b)) in out.iter_mut().zip(bias).enumerate() {
        *o = (0..cols)
            .map(|c| half_value(w, cols, r, c) * x[c])
            .sum::<f32>()
            + b;
    }
}

#[cfg(target_arch = "x86_64")]
fn matvec_half_avx2(w: &[u16], x: &[f32], bias: &[f32], out: &mut [f32]) {
    // SAFETY: `select_half` only returns this kernel after detecting AVX2 and FMA, and
    // `matvec_bias_half` checked the sizes.
    unsafe { avx2::matvec_half(w, x, bias, out) }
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
    // SAFETY: `select` only returns this kernel after detecting AVX2 and FMA on this CPU, and
    // `matvec_bias` checked that `w` holds `out.len()` rows of `x.len()` values.
    unsafe { avx2::matvec(w, x, bias, out) }
}

#[cfg(target_arch = "x86_64")]
mod avx2 {
    use std::arch::x86_64::{
        __m256, __m256i, _mm_add_ps, _mm_add_ss, _mm_cvtss_f32, _mm_movehl_ps, _mm_shuffle_ps,
        _mm256_castps256_ps128, _mm256_castsi256_ps, _mm256_extractf128_ps, _mm256_fmadd_ps,
        _mm256_loadu_ps, _mm256_loadu_si256, _mm256_setzero_ps, _mm256_setzero_si256,
        _mm256_unpackhi_epi16, _mm256_unpacklo_epi16,
    };

    /// Horizontal sum of eight lanes.
    #[target_feature(enable = "avx2,fma")]
    fn sum(v: __m256) -> f32 {
        let quad = _mm_add_ps(_mm256_castps256_ps128(v), _mm256_extractf128_ps::<1>(v));
        let pair = _mm_add_ps(quad, _mm_movehl_ps(quad, quad));
        _mm_cvtss_f32(_mm_add_ss(pair, _mm_shuffle_ps::<1>(pair, pair)))
    }

    /// Four rows at a time share each load of `x`; eight lanes per FMA.
    ///
    /// # Safety
    /// The CPU has AVX2 and FMA, and `w.len() == out.len() * x.len()`, `bias.len() == out.len()`.
    #[target_feature(enable = "avx2,fma")]
    pub unsafe fn matvec(w: &[f32], x: &[f32], bias: &[f32], out: &mut [f32]) {
        let cols = x.len();
        let body = cols - cols % 8;
        let rows = out.len();
        let xp = x.as_ptr();
        let mut r = 0;
        while r + 4 <= rows {
            let base = w.as_ptr().wrapping_add(r * cols);
            let mut acc = [_mm256_setzero_ps(); 4];
            let mut c = 0;
            while c < body {
                // SAFETY: c + 8 <= body <= cols, so x[c..c + 8] and row k's [c..c + 8] are in
                // bounds for k < 4 because r + 4 <= rows.
                unsafe {
                    let xv = _mm256_loadu_ps(xp.add(c));
                    for (k, a) in acc.iter_mut().enumerate() {
                        *a = _mm256_fmadd_ps(_mm256_loadu_ps(base.add(k * cols + c)), xv, *a);
                    }
                }
                c += 8;
            }
            for (k, a) in acc.iter().enumerate() {
                let row = &w[(r + k) * cols..(r + k + 1) * cols];
                let tail: f32 = row[body..].iter().zip(&x[body..]).map(|(a, b)| a * b).sum();
                out[r + k] = sum(*a) + tail + bias[r + k];
            }
            r += 4;
        }
        while r < rows {
            let row = &w[r * cols..(r + 1) * cols];
            let mut acc = _mm256_setzero_ps();
            let mut c = 0;
            while c < body {
                // SAFETY: c + 8 <= body <= cols = row.len() = x.len().
                unsafe {
                    acc = _mm256_fmadd_ps(
                        _mm256_loadu_ps(row.as_ptr().add(c)),
                        _mm256_loadu_ps(xp.add(c)),
                        acc,
                    )
                };
                c += 8;
            }
            let tail: f32 = row[body..].iter().zip(&x[body..]).map(|(a, b)| a * b).sum();
            out[r] = sum(acc) + tail + bias[r];
            r += 1;
        }
    }

    /// As [`matvec`], with the weights in the bfloat16 layout of [`super::to_half`].
    ///
    /// # Safety
    /// The CPU has AVX2 and FMA, and the sizes agree as for [`matvec`].
    #[target_feature(enable = "avx2,fma")]
    pub unsafe fn matvec_half(w: &[u16], x: &[f32], bias: &[f32], out: &mut [f32]) {
        let cols = x.len();
        let body = cols - cols % 16;
        let rows = out.len();
        let xp = x.as_ptr();
        let zero = _mm256_setzero_si256();
        // Sixteen columns of one row, widened: columns c..c+8 and c+8..c+16.
        let widen = |row: &[u16], c: usize| {
            // SAFETY: callers pass c + 16 <= body <= row.len(); the load is unaligned.
            let v = unsafe { _mm256_loadu_si256(row.as_ptr().add(c).cast::<__m256i>()) };
            (
                _mm256_castsi256_ps(_mm256_unpacklo_epi16(zero, v)),
                _mm256_castsi256_ps(_mm256_unpackhi_epi16(zero, v)),
            )
        };
        let tail = |row: &[u16]| -> f32 {
            (body..cols)
                .map(|c| half::bf16::from_bits(row[c]).to_f32() * x[c])
                .sum()
        };
        let mut r = 0;
        while r + 4 <= rows {
            let rows4: [&[u16]; 4] =
                std::array::from_fn(|k| &w[(r + k) * cols..(r + k + 1) * cols]);
            let mut acc = [_mm256_setzero_ps(); 4];
            let mut c = 0;
            while c < body {
                // SAFETY: c + 16 <= body <= cols = x.len().
                let (xlo, xhi) =
                    unsafe { (_mm256_loadu_ps(xp.add(c)), _mm256_loadu_ps(xp.add(c + 8))) };
                for (a, row) in acc.iter_mut().zip(rows4) {
                    let (lo, hi) = widen(row, c);
                    *a = _mm256_fmadd_ps(hi, xhi, _mm256_fmadd_ps(lo, xlo, *a));
                }
                c += 16;
            }
            for (k, (a, row)) in acc.iter().zip(rows4).enumerate() {
                out[r + k] = sum(*a) + tail(row) + bias[r + k];
            }
            r += 4;
        }
        while r < rows {
            let row = &w[r * cols..(r + 1) * cols];
            let mut acc = _mm256_setzero_ps();
            let mut c = 0;
            while c < body {
                // SAFETY: c + 16 <= body <= cols = x.len().
                let (xlo, xhi) =
                    unsafe { (_mm256_loadu_ps(xp.add(c)), _mm256_loadu_ps(xp.add(c + 8))) };
                let (lo, hi) = widen(row, c);
                acc = _mm256_fmadd_ps(hi, xhi, _mm256_fmadd_ps(lo, xlo, acc));
                c += 16;
            }
            out[r] = sum(acc) + tail(row) + bias[r];
            r += 1;
        }
    }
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
    fn half_precision_matvec_matches_f32_within_rounding() {
        for cols in [1, 8, 13, 16, 17, 64, 100] {
            let rows = 7;
            let w: Vec<f32> = (0..rows * cols)
                .map(|i| ((i * 37 % 101) as f32 - 50.0) / 50.0)
                .collect();
            let x: Vec<f32> = (0..cols)
                .map(|i| ((i * 13 % 17) as f32 - 8.0) / 8.0)
                .collect();
            let b = vec![0.25; rows];
            let (mut full, mut half) = (vec![0.0; rows], vec![0.0; rows]);
            matvec_bias(&w, &x, &b, &mut full);
            let stored = to_half(&w, cols);
            matvec_bias_half(&stored, &x, &b, &mut half);
            let mut portable = vec![0.0; rows];
            matvec_half_portable(&stored, &x, &b, &mut portable);
            for r in 0..rows {
                // bfloat16 keeps 8 significant bits: about 4e-3 relative per weight.
                let tolerance = 8e-3 * cols as f32;
                assert!(
                    (full[r] - half[r]).abs() < tolerance,
                    "cols {cols}: {} vs {}",
                    full[r],
                    half[r]
                );
                assert!(
                    (portable[r] - half[r]).abs() < 1e-4 * cols as f32,
                    "cols {cols}: {} vs {}",
                    portable[r],
                    half[r]
                );
                for c in 0..cols {
                    assert_eq!(
                        half_value(&stored, cols, r, c),
                        half::bf16::from_f32(w[r * cols + c]).to_f32()
                    );
                }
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

//! Exact Euclidean distance transform (Felzenszwalb & Huttenlocher), in cells.

/// Squared distance, in cells, from every cell to the nearest cell where `seed` is true;
/// `f64::INFINITY` when there is none.
pub fn squared_distance(seed: &[bool], width: usize, height: usize) -> Vec<f64> {
    let mut d: Vec<f64> = seed
        .iter()
        .map(|&s| if s { 0.0 } else { f64::INFINITY })
        .collect();
    let n = width.max(height);
    let (mut f, mut out, mut v, mut z) = (
        vec![0.0; n],
        vec![0.0; n],
        vec![0usize; n],
        vec![0.0; n + 1],
    );
    for x in 0..width {
        for y in 0..height {
            f[y] = d[y * width + x];
        }
        transform(&f[..height], &mut out[..height], &mut v, &mut z);
        for y in 0..height {
            d[y * width + x] = out[y];
        }
    }
    for y in 0..height {
        let row = &mut d[y * width..(y + 1) * width];
        f[..width].copy_from_slice(row);
        transform(&f[..width], &mut out[..width], &mut v, &mut z);
        row.copy_from_slice(&out[..width]);
    }
    d
}

/// One-dimensional squared distance transform of `f` into `d` (lower envelope of parabolas).
fn transform(f: &[f64], d: &mut [f64], v: &mut [usize], z: &mut [f64]) {
    let n = f.len();
    let Some(first) = f.iter().position(|x| x.is_finite()) else {
        d.fill(f64::INFINITY);
        return;
    };
    let mut k = 0;
    v[0] = first;
    z[0] = f64::NEG_INFINITY;
    z[1] = f64::INFINITY;
    for q in first + 1..n {
        if !f[q].is_finite() {
            continue;
        }
        // z[0] is -inf, so this stops at k = 0 at the latest.
        let s = loop {
            let p = v[k];
            let s = ((f[q] + (q * q) as f64) - (f[p] + (p * p) as f64)) / (2.0 * (q - p) as f64);
            if s > z[k] {
                break s;
            }
            k -= 1;
        };
        k += 1;
        v[k] = q;
        z[k] = s;
        z[k + 1] = f64::INFINITY;
    }
    let mut k = 0;
    for (q, out) in d.iter_mut().enumerate().take(n) {
        while z[k + 1] < q as f64 {
            k += 1;
        }
        let p = v[k];
        *out = (q as f64 - p as f64).powi(2) + f[p];
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn matches_brute_force() {
        let (w, h) = (17, 11);
        let mut seed = vec![false; w * h];
        for &(x, y) in &[(3, 2), (15, 9), (8, 5), (0, 10)] {
            seed[y * w + x] = true;
        }
        let d = squared_distance(&seed, w, h);
        for y in 0..h {
            for x in 0..w {
                let brute = (0..w * h)
                    .filter(|&i| seed[i])
                    .map(|i| {
                        let (sx, sy) = ((i % w) as f64, (i / w) as f64);
                        (sx - x as f64).powi(2) + (sy - y as f64).powi(2)
                    })
                    .fold(f64::INFINITY, f64::min);
                assert_eq!(d[y * w + x], brute, "at {x},{y}");
            }
        }
    }

    #[test]
    fn no_seed_is_infinitely_far() {
        assert!(
            squared_distance(&[false; 6], 3, 2)
                .iter()
                .all(|d| d.is_infinite())
        );
    }
}

//! Latency histograms with fixed buckets, so recording a sample never allocates: 64 buckets
//! per power of two of nanoseconds, a relative resolution of 1/64, from 1 ns to about 17 s.

use serde::Serialize;

const SUB: usize = 64;
const POWERS: usize = 35;
const BUCKETS: usize = SUB * POWERS;

/// Counts of durations in logarithmic buckets.
#[derive(Debug, Clone)]
pub struct Histogram {
    counts: Box<[u32; BUCKETS]>,
    total: u64,
    max_ns: u64,
}

impl Default for Histogram {
    fn default() -> Self {
        Self {
            counts: Box::new([0; BUCKETS]),
            total: 0,
            max_ns: 0,
        }
    }
}

fn bucket(ns: u64) -> usize {
    if ns < SUB as u64 {
        return ns as usize;
    }
    let power = 63 - ns.leading_zeros() as usize; // ≥ 6
    let shift = power - 6;
    let sub = ((ns >> shift) as usize) - SUB;
    ((power - 5) * SUB + sub).min(BUCKETS - 1)
}

/// The largest duration that falls in bucket `b` [ns].
fn upper(b: usize) -> u64 {
    if b < SUB {
        return b as u64;
    }
    let power = b / SUB + 5;
    let sub = (b % SUB) as u64;
    ((SUB as u64 + sub + 1) << (power - 6)) - 1
}

/// Percentiles of a histogram [µs].
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct Summary {
    /// Samples recorded.
    pub count: u64,
    pub p50_us: f64,
    pub p90_us: f64,
    pub p99_us: f64,
    pub p999_us: f64,
    pub max_us: f64,
}

impl Histogram {
    /// Records one duration [ns].
    pub fn record(&mut self, ns: u64) {
        let b = bucket(ns);
        self.counts[b] = self.counts[b].saturating_add(1);
        self.total += 1;
        self.max_ns = self.max_ns.max(ns);
    }

    /// Samples recorded.
    pub fn count(&self) -> u64 {
        self.total
    }

    /// The longest duration recorded [ns].
    pub fn max_ns(&self) -> u64 {
        self.max_ns
    }

    /// The duration under which a share `q` of the samples fall, to the bucket's resolution
    /// [ns]; 0 with no samples.
    pub fn quantile_ns(&self, q: f64) -> u64 {
        if self.total == 0 {
            return 0;
        }
        let rank = ((q * self.total as f64).ceil() as u64).clamp(1, self.total);
        let mut seen = 0u64;
        for (b, &c) in self.counts.iter().enumerate() {
            seen += u64::from(c);
            if seen >= rank {
                return upper(b).min(self.max_ns);
            }
        }
        self.max_ns
    }

    /// p50, p90, p99, p99.9 and max.
    pub fn summary(&self) -> Summary {
        let us = |ns: u64| ns as f64 / 1000.0;
        Summary {
            count: self.total,
            p50_us: us(self.quantile_ns(0.5)),
            p90_us: us(self.quantile_ns(0.9)),
            p99_us: us(self.quantile_ns(0.99)),
            p999_us: us(self.quantile_ns(0.999)),
            max_us: us(self.max_ns),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn buckets_hold_their_values_within_a_sixty_fourth() {
        for ns in [
            0u64,
            1,
            63,
            64,
            65,
            1000,
            12_345,
            1_000_000,
            987_654_321,
            10_000_000_000,
        ] {
            let b = bucket(ns);
            assert!(upper(b) >= ns, "{ns} above its bucket's top {}", upper(b));
            assert!(
                (upper(b) - ns) as f64 <= ns as f64 / 64.0 + 1.0,
                "{ns} in a bucket topping at {}",
                upper(b)
            );
            if b > 0 {
                assert!(upper(b - 1) < ns, "{ns} belongs in an earlier bucket");
            }
        }
    }

    #[test]
    fn quantiles_of_a_known_set() {
        let mut h = Histogram::default();
        for us in 1..=1000u64 {
            h.record(us * 1000);
        }
        let s = h.summary();
        assert_eq!(s.count, 1000);
        assert!((s.p50_us - 500.0).abs() <= 500.0 / 64.0 + 0.01, "{s:?}");
        assert!((s.p99_us - 990.0).abs() <= 990.0 / 64.0 + 0.01, "{s:?}");
        assert_eq!(s.max_us, 1000.0);
        assert_eq!(Histogram::default().summary().p99_us, 0.0);
    }
}

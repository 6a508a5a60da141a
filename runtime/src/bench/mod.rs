//! Benchmarks behind `robovln bench`: each measures on this machine, reports distributions
//! rather than means, and sets every figure beside a baseline measured in the same run.
//!
//! Benchmarks are the one place outside the runtime's `Clock` that reads the OS clock: what
//! they measure is wall time itself.

pub mod ipc;
pub mod policy;
pub mod render;
pub mod sim;
pub mod timer;

use serde_json::json;

/// The machine measured on: CPU model, cores, kernel.
pub fn machine() -> String {
    let cpu = std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|text| {
            text.lines()
                .find(|l| l.starts_with("model name"))
                .and_then(|l| l.split(':').nth(1))
                .map(|m| m.trim().to_owned())
        })
        .unwrap_or_else(|| std::env::consts::ARCH.to_owned());
    let cores = std::thread::available_parallelism().map_or(1, usize::from);
    let kernel = std::fs::read_to_string("/proc/sys/kernel/osrelease")
        .map(|k| format!(", Linux {}", k.trim()))
        .unwrap_or_default();
    format!("{cpu}, {cores} cores{kernel}")
}

/// A latency distribution [µs].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Percentiles {
    /// Median [µs].
    pub p50: f64,
    /// 99th percentile [µs].
    pub p99: f64,
    /// Slowest sample [µs].
    pub max: f64,
    /// Number of samples.
    pub count: usize,
}

impl Percentiles {
    /// The distribution of `samples` [µs]; `None` when there are none.
    pub fn of(samples: &mut [f64]) -> Option<Self> {
        if samples.is_empty() {
            return None;
        }
        samples.sort_by(f64::total_cmp);
        let at = |q: f64| samples[((samples.len() - 1) as f64 * q).round() as usize];
        Some(Self {
            p50: at(0.5),
            p99: at(0.99),
            max: samples[samples.len() - 1],
            count: samples.len(),
        })
    }

    /// As JSON, rounded to 0.01 µs.
    pub fn to_json(self) -> serde_json::Value {
        let r = |v: f64| (v * 100.0).round() / 100.0;
        json!({ "p50_us": r(self.p50), "p99_us": r(self.p99), "max_us": r(self.max), "count": self.count })
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]

    use super::*;

    #[test]
    fn percentiles_pick_ranked_samples() {
        let mut v: Vec<f64> = (1..=1000).rev().map(f64::from).collect();
        let p = Percentiles::of(&mut v).unwrap();
        assert_eq!((p.p50, p.p99, p.max, p.count), (501.0, 990.0, 1000.0, 1000));
        assert!(Percentiles::of(&mut []).is_none());
    }
}

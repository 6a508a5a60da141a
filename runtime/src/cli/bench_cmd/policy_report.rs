//! `bench policy`'s report: rt, its half-precision store, candle and the naive loop.

use std::fmt::Write as _;

use serde_json::json;

use super::{r2, ratio};
use crate::bench::policy::PolicyReport;

pub(super) fn policy_json(reports: &[PolicyReport]) -> serde_json::Value {
    let rows: Vec<_> = reports
        .iter()
        .map(|r| {
            let p = r.profile;
            json!({
                "profile": p.name,
                "rgb_features": p.rgb,
                "depth_features": p.depth,
                "embedding": p.embedding,
                "hidden": p.hidden,
                "weight_bytes": r.weight_bytes,
                "rt": r.rt.to_json(),
                "rt_half_precision": r.rt_half.to_json(),
                "half_precision_max_error_vs_f32": r.half_error,
                "half_precision_speedup_vs_candle_p50": r.candle.map(|c| r2(ratio(c.p50, r.rt_half.p50))),
                "candle": r.candle.map(|c| c.to_json()),
                "naive": r.naive.to_json(),
                "speedup_vs_candle_p50": r.candle.map(|c| r2(ratio(c.p50, r.rt.p50))),
                "speedup_vs_naive_p50": r2(ratio(r.naive.p50, r.rt.p50)),
                "max_output_difference": r.max_difference,
                "compared_with": if r.candle.is_some() { "candle" } else { "naive" },
            })
        })
        .collect();
    json!({ "profiles": rows, "batch": 1, "threads": 1 })
}

pub(super) fn policy_table(reports: &[PolicyReport]) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "{:<8} {:>7} {:>9} {:>9} {:>10} {:>10} {:>10} {:>10} {:>9} {:>9} {:>10}",
        "profile",
        "weights",
        "rt p50",
        "rt p99",
        "candle p50",
        "candle p99",
        "naive p50",
        "naive p99",
        "×candle",
        "×naive",
        "max |Δ|"
    );
    for r in reports {
        let c = |f: fn(&crate::bench::Percentiles) -> f64| {
            r.candle
                .as_ref()
                .map_or("-".to_string(), |p| format!("{:.1}", f(p)))
        };
        let _ = writeln!(
            s,
            "{:<8} {:>5.1}MB {:>9.1} {:>9.1} {:>10} {:>10} {:>10.1} {:>10.1} {:>9} {:>8.1}× {:>10.2e}",
            r.profile.name,
            r.weight_bytes as f64 / 1e6,
            r.rt.p50,
            r.rt.p99,
            c(|p| p.p50),
            c(|p| p.p99),
            r.naive.p50,
            r.naive.p99,
            r.candle.map_or("-".to_string(), |p| format!(
                "{:.1}×",
                ratio(p.p50, r.rt.p50)
            )),
            ratio(r.naive.p50, r.rt.p50),
            r.max_difference
        );
    }
    for r in reports {
        let _ = writeln!(
            s,
            "{:<8} half-precision LSTM: p50 {:.1} µs, p99 {:.1} µs, {} candle; outputs within {:.2e} of f32",
            r.profile.name,
            r.rt_half.p50,
            r.rt_half.p99,
            r.candle.map_or("-".to_string(), |p| format!(
                "{:.1}×",
                ratio(p.p50, r.rt_half.p50)
            )),
            r.half_error
        );
    }
    let _ = writeln!(
        s,
        "\nµs per low-level step (LSTM + heads), batch 1, one thread; ratios of p50."
    );
    s
}

//! 95% intervals over a split's episodes: for a success rate, and for the difference of two
//! evaluations of the same episodes. Episodes share scenes, and those of one scene succeed or
//! fail together more often than chance, so the episodes are not independent draws. A rate's
//! interval is Wilson's score interval over an effective number of episodes: the count
//! divided by the design effect that the scenes' clustering gives, never below 1, so that it is
//! never narrower than for independent episodes. A difference is paired episode by episode and
//! judged over the scenes.

use std::collections::BTreeMap;

use serde_json::Value;

/// The normal quantile of a two-sided 95% interval.
const Z95: f64 = 1.959_963_984_540_054;

/// The interval of the mean of `key` (a 0/1 outcome per episode) over `episodes`, clustered by
/// their `scene_id`; none without episodes.
pub fn success_interval95(episodes: &[Value], key: &str) -> Option<[f64; 2]> {
    let rows: Vec<(&str, f64)> = episodes
        .iter()
        .filter_map(|e| Some((e["scene_id"].as_str().unwrap_or(""), e[key].as_f64()?)))
        .collect();
    if rows.is_empty() {
        return None;
    }
    let n = rows.len() as f64;
    let p = rows.iter().map(|(_, y)| y).sum::<f64>() / n;
    let n_eff = n / design_effect(&rows, p);
    Some(wilson(p, n_eff))
}

/// The variance of the mean `mean` of `rows` with the rows clustered by scene (the sandwich
/// estimate: the scenes' summed residuals, squared), and how many scenes there are; none
/// under two scenes, where it cannot be told.
fn clustered_variance(rows: &[(&str, f64)], mean: f64) -> Option<(f64, usize)> {
    let mut residuals: BTreeMap<&str, f64> = BTreeMap::new();
    for (scene, y) in rows {
        *residuals.entry(scene).or_default() += y - mean;
    }
    let clusters = residuals.len();
    if clusters < 2 {
        return None;
    }
    let (c, n) = (clusters as f64, rows.len() as f64);
    let squares = residuals.values().map(|r| r * r).sum::<f64>();
    Some((c / (c - 1.0) * squares / (n * n), clusters))
}

/// The variance of the mean with the episodes clustered by scene over its variance for
/// independent episodes; 1 where either cannot be told.
fn design_effect(rows: &[(&str, f64)], p: f64) -> f64 {
    let independent = p * (1.0 - p) / rows.len() as f64;
    match clustered_variance(rows, p) {
        Some((clustered, _)) if independent > 0.0 => (clustered / independent).max(1.0),
        _ => 1.0,
    }
}

/// The mean of paired differences (one per episode, with its scene) and its 95% interval:
/// Student's t over the scenes, with their cluster-robust standard error and one degree of
/// freedom fewer than there are scenes; none under two scenes.
pub fn paired_difference95(rows: &[(&str, f64)]) -> Option<[f64; 3]> {
    let mean = rows.iter().map(|(_, d)| d).sum::<f64>() / rows.len() as f64;
    let (variance, clusters) = clustered_variance(rows, mean)?;
    let half = t975(clusters - 1) * variance.sqrt();
    Some([mean, mean - half, mean + half])
}

/// Student's t quantile at 0.975 for `df` degrees of freedom: tabled to 30, then its
/// Cornish–Fisher expansion about the normal quantile (within 0.001 of it there).
fn t975(df: usize) -> f64 {
    const TABLE: [f64; 30] = [
        12.706, 4.303, 3.182, 2.776, 2.571, 2.447, 2.365, 2.306, 2.262, 2.228, 2.201, 2.179, 2.160,
        2.145, 2.131, 2.120, 2.110, 2.101, 2.093, 2.086, 2.080, 2.074, 2.069, 2.064, 2.060, 2.056,
        2.052, 2.048, 2.045, 2.042,
    ];
    match df {
        0 => f64::INFINITY,
        1..=30 => TABLE[df - 1],
        _ => {
            let (z, v) = (Z95, df as f64);
            z + (z.powi(3) + z) / (4.0 * v)
                + (5.0 * z.powi(5) + 16.0 * z.powi(3) + 3.0 * z) / (96.0 * v * v)
        }
    }
}

/// Wilson's score interval for a proportion `p` over `n` trials.
fn wilson(p: f64, n: f64) -> [f64; 2] {
    let z2 = Z95 * Z95;
    let scale = 1.0 + z2 / n;
    let centre = (p + z2 / (2.0 * n)) / scale;
    let half = Z95 * (p * (1.0 - p) / n + z2 / (4.0 * n * n)).sqrt() / scale;
    [(centre - half).max(0.0), (centre + half).min(1.0)]
}

#[cfg(test)]
mod tests {
    use serde_json::json;

    use super::*;

    /// `successes` of `n` episodes, `per_scene` to a scene, the successes in the first ones.
    fn episodes(n: usize, successes: usize, per_scene: usize) -> Vec<Value> {
        (0..n)
            .map(|i| json!({"scene_id": format!("s{}", i / per_scene), "ok": f64::from(u8::from(i < successes))}))
            .collect()
    }

    fn close(a: [f64; 2], b: [f64; 2]) -> bool {
        (a[0] - b[0]).abs() < 5e-4 && (a[1] - b[1]).abs() < 5e-4
    }

    #[test]
    fn spread_over_scenes_it_is_wilsons_interval() {
        // 61 of 240, one episode a scene: Wilson's [0.2033, 0.3128].
        let got = success_interval95(&episodes(240, 61, 1), "ok").unwrap();
        assert!(close(got, [0.2033, 0.3128]), "{got:?}");
    }

    #[test]
    fn outcomes_shared_by_a_scene_widen_it() {
        // The same 60 of 240, whole scenes of 12 succeeding (5 scenes) or failing (15), and
        // then mixed evenly over the scenes (3 of each 12).
        let clustered = success_interval95(&episodes(240, 60, 12), "ok").unwrap();
        let mixed: Vec<Value> = (0..240)
            .map(|i| json!({"scene_id": format!("s{}", i / 12), "ok": f64::from(u8::from(i % 12 < 3))}))
            .collect();
        let mixed = success_interval95(&mixed, "ok").unwrap();
        let width = |i: [f64; 2]| i[1] - i[0];
        assert!(
            width(clustered) > 2.0 * width(mixed),
            "{clustered:?} {mixed:?}"
        );
        assert!(clustered[0] < 0.25 && 0.25 < clustered[1]);
        // Evenly mixed, the scenes explain nothing: no narrower than for independent episodes.
        let independent = success_interval95(&episodes(240, 60, 1), "ok").unwrap();
        assert!(close(mixed, independent), "{mixed:?} {independent:?}");
    }

    #[test]
    fn a_paired_difference_is_judged_over_the_scenes() {
        // Four scenes: B fails where A succeeds on one episode of each.
        let rows: Vec<(&str, f64)> = ["a", "a", "b", "b", "c", "c", "d", "d"]
            .iter()
            .zip([1.0, 0.0, 1.0, 0.0, 1.0, 0.0, 1.0, 0.0])
            .map(|(s, d)| (*s, d))
            .collect();
        // Every scene gains the same: no doubt about the mean.
        assert_eq!(paired_difference95(&rows), Some([0.5, 0.5, 0.5]));
        // All the gain in one scene of four: the mean is the same, the interval holds 0.
        let lumped: Vec<(&str, f64)> = ["a", "a", "b", "b", "c", "c", "d", "d"]
            .iter()
            .zip([1.0, 1.0, 1.0, 1.0, 0.0, 0.0, 0.0, 0.0])
            .map(|(s, d)| (*s, d))
            .collect();
        let [mean, lo, hi] = paired_difference95(&lumped).unwrap();
        assert_eq!(mean, 0.5);
        // Residuals ±1 per scene: se = sqrt(4/3 · 4) / 8, times t(3) = 3.182.
        let half = 3.182 * (16.0f64 / 3.0).sqrt() / 8.0;
        assert!(
            (hi - lo - 2.0 * half).abs() < 1e-12 && lo < 0.0,
            "{lo} {hi}"
        );
        assert_eq!(paired_difference95(&[("a", 1.0), ("a", 0.0)]), None);
    }

    #[test]
    fn the_t_quantile_meets_its_table_and_the_normal_one() {
        assert_eq!(t975(9), 2.262);
        assert!((t975(31) - 2.040).abs() < 1e-3, "{}", t975(31));
        assert!((t975(120) - 1.980).abs() < 1e-3, "{}", t975(120));
        assert!((t975(100_000) - Z95).abs() < 1e-4);
    }

    #[test]
    fn no_success_still_leaves_room_above_zero() {
        let got = success_interval95(&episodes(40, 0, 4), "ok").unwrap();
        assert_eq!(got[0], 0.0);
        assert!(got[1] > 0.05 && got[1] < 0.1, "{got:?}");
        assert_eq!(success_interval95(&[], "ok"), None);
        assert_eq!(success_interval95(&[json!({"scene_id": "a"})], "ok"), None);
    }
}

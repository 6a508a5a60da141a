//! A 95% interval for a success rate over a split's episodes. Episodes share scenes, and
//! those of one scene succeed or fail together more often than chance, so the episodes are
//! not independent draws: the interval is Wilson's score interval over an effective number of
//! episodes, the count divided by the design effect that the scenes' clustering gives (never
//! below 1, so it is never narrower than for independent episodes).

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

/// The variance of the mean with the episodes clustered by scene (the sandwich estimate),
/// over its variance for independent episodes; 1 where either cannot be told.
fn design_effect(rows: &[(&str, f64)], p: f64) -> f64 {
    let mut residuals: BTreeMap<&str, f64> = BTreeMap::new();
    for (scene, y) in rows {
        *residuals.entry(scene).or_default() += y - p;
    }
    let clusters = residuals.len() as f64;
    let n = rows.len() as f64;
    let independent = p * (1.0 - p) / n;
    if clusters < 2.0 || independent <= 0.0 {
        return 1.0;
    }
    let clustered =
        clusters / (clusters - 1.0) * residuals.values().map(|r| r * r).sum::<f64>() / (n * n);
    (clustered / independent).max(1.0)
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
    fn no_success_still_leaves_room_above_zero() {
        let got = success_interval95(&episodes(40, 0, 4), "ok").unwrap();
        assert_eq!(got[0], 0.0);
        assert!(got[1] > 0.05 && got[1] < 0.1, "{got:?}");
        assert_eq!(success_interval95(&[], "ok"), None);
        assert_eq!(success_interval95(&[json!({"scene_id": "a"})], "ok"), None);
    }
}

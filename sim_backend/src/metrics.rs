//! Task metrics of one driven episode, as VLN-CE and the Robo-VLN paper define them. Pure
//! functions of the trajectory, the episode and a distance-to-goal function (the goal's
//! geodesic field, in practice), so they can be checked on hand-worked cases.

use nalgebra::Point2;
use robovln_config::Config;
use serde::Serialize;

use crate::nav::{GeodesicField, NavGrid};

/// What a policy drove in one episode.
#[derive(Debug, Clone, PartialEq)]
pub struct DrivenTrajectory {
    /// Positions at every step, the start first [m].
    pub positions: Vec<Point2<f64>>,
    /// Whether the agent itself called stop (rather than running out of steps).
    pub stopped: bool,
}

/// Thresholds of the metrics.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MetricSpec {
    /// Success radius [m].
    pub success_distance_m: f64,
    /// Distance scale of nDTW [m].
    pub ndtw_distance_m: f64,
}

impl MetricSpec {
    /// From `[eval]`.
    pub fn from_config(cfg: &Config) -> Self {
        Self {
            success_distance_m: cfg.eval.success_distance_m,
            ndtw_distance_m: cfg.eval.ndtw_distance_m,
        }
    }
}

/// The metrics of one episode.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct EpisodeMetrics {
    /// Navigation error: geodesic distance from the final position to the goal [m].
    pub ne: f64,
    /// The paper's rule: entering the success radius ends the episode as a success.
    pub success_paper: f64,
    /// VLN-CE's rule: the agent stopped, within the success radius.
    pub success_strict: f64,
    /// Oracle success: ever within the success radius.
    pub os: f64,
    /// Success weighted by path length, with the strict rule.
    pub spl: f64,
    /// Success weighted by path length, with the paper's rule.
    pub spl_paper: f64,
    /// Trajectory length: the sum of the Euclidean step lengths [m].
    pub tl: f64,
    /// Normalised dynamic time warping against the reference locations.
    pub ndtw: f64,
    /// Success (strict) weighted by nDTW.
    pub sdtw: f64,
    /// Steps driven.
    pub steps: f64,
}

/// The metrics of `driven` toward a goal whose shortest start-to-goal distance is
/// `geodesic_m`, against the dense `reference` locations (the expert's), with
/// `distance_to_goal` giving the geodesic distance from any point.
pub fn evaluate(
    driven: &DrivenTrajectory,
    geodesic_m: f64,
    reference: &[Point2<f64>],
    distance_to_goal: impl Fn(&Point2<f64>) -> f64,
    spec: MetricSpec,
) -> EpisodeMetrics {
    let r = spec.success_distance_m;
    let last = driven.positions.last();
    let ne = last.map_or(f64::INFINITY, &distance_to_goal);
    let entered = driven.positions.iter().any(|p| distance_to_goal(p) < r);
    let success_strict = driven.stopped && ne < r;
    let tl = path_length(&driven.positions);
    let weight = |success: bool| {
        if success {
            spl_weight(geodesic_m, tl)
        } else {
            0.0
        }
    };
    let ndtw = ndtw(&driven.positions, reference, spec.ndtw_distance_m);
    EpisodeMetrics {
        ne,
        success_paper: f64::from(u8::from(entered)),
        success_strict: f64::from(u8::from(success_strict)),
        os: f64::from(u8::from(entered)),
        spl: weight(success_strict),
        spl_paper: weight(entered),
        tl,
        ndtw,
        sdtw: if success_strict { ndtw } else { 0.0 },
        steps: driven.positions.len().saturating_sub(1) as f64,
    }
}

/// Geodesic distance to a goal through its field; infinite far off the navigable area.
pub fn geodesic(grid: &NavGrid, field: &GeodesicField) -> impl Fn(&Point2<f64>) -> f64 {
    move |p| field.at(grid, p)
}

/// What a success counts for in SPL: the shortest distance over the longer of it and the
/// path driven, `geodesic_m` and `tl` [m].
pub fn spl_weight(geodesic_m: f64, tl: f64) -> f64 {
    geodesic_m / geodesic_m.max(tl)
}

/// Sum of the Euclidean step lengths [m].
pub fn path_length(points: &[Point2<f64>]) -> f64 {
    points.windows(2).map(|w| (w[1] - w[0]).norm()).sum()
}

/// `exp(−DTW(Q, R) / (|R| · d))` with Euclidean point distances; 0 when either is empty.
pub fn ndtw(query: &[Point2<f64>], reference: &[Point2<f64>], d: f64) -> f64 {
    if query.is_empty() || reference.is_empty() {
        return 0.0;
    }
    (-dtw(query, reference) / (reference.len() as f64 * d)).exp()
}

/// Dynamic time warping distance, one row of the table at a time.
pub fn dtw(query: &[Point2<f64>], reference: &[Point2<f64>]) -> f64 {
    let m = reference.len();
    let mut prev = vec![f64::INFINITY; m + 1];
    let mut row = vec![f64::INFINITY; m + 1];
    prev[0] = 0.0;
    for q in query {
        row[0] = f64::INFINITY;
        for (j, r) in reference.iter().enumerate() {
            let best = prev[j].min(prev[j + 1]).min(row[j]);
            row[j + 1] = (q - r).norm() + best;
        }
        std::mem::swap(&mut prev, &mut row);
    }
    prev[m]
}

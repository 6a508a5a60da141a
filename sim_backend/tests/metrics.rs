//! The task metrics on hand-worked cases: a 10 m straight corridor from (0, 0) to a goal at
//! (10, 0), with Euclidean distance standing in for the geodesic field (they agree there).

use nalgebra::Point2;
use robovln_sim::metrics::{DrivenTrajectory, EpisodeMetrics, MetricSpec, dtw, evaluate};

const GOAL: Point2<f64> = Point2::new(10.0, 0.0);
const SPEC: MetricSpec = MetricSpec {
    success_distance_m: 3.0,
    ndtw_distance_m: 3.0,
};

fn to_goal(p: &Point2<f64>) -> f64 {
    (p - GOAL).norm()
}

/// Points every `step` metres along the polyline through `corners`.
fn walk(corners: &[Point2<f64>], step: f64) -> Vec<Point2<f64>> {
    let mut out = vec![corners[0]];
    for w in corners.windows(2) {
        let n = ((w[1] - w[0]).norm() / step).round() as usize;
        for k in 1..=n {
            out.push(w[0] + (w[1] - w[0]) * (k as f64 / n as f64));
        }
    }
    out
}

fn metrics(
    positions: Vec<Point2<f64>>,
    stopped: bool,
    reference: &[Point2<f64>],
) -> EpisodeMetrics {
    evaluate(
        &DrivenTrajectory { positions, stopped },
        10.0,
        reference,
        to_goal,
        SPEC,
    )
}

fn expert() -> Vec<Point2<f64>> {
    walk(&[Point2::new(0.0, 0.0), GOAL], 0.1)
}

#[test]
fn an_exact_replay_of_the_expert_scores_one() {
    let m = metrics(expert(), true, &expert());
    assert_eq!(m.ndtw, 1.0);
    assert!((m.spl - 1.0).abs() < 1e-12, "SPL {}", m.spl);
    assert!((m.tl - 10.0).abs() < 1e-9);
    assert_eq!(m.ne, 0.0);
    assert_eq!((m.success_paper, m.success_strict, m.os), (1.0, 1.0, 1.0));
    assert_eq!(m.sdtw, 1.0);
    assert_eq!(m.steps, 100.0);
}

#[test]
fn a_path_twice_the_geodesic_length_halves_spl() {
    // Two legs of 10 m each: out to (5, √75) and down to the goal.
    let apex = Point2::new(5.0, 75f64.sqrt());
    let m = metrics(
        walk(&[Point2::new(0.0, 0.0), apex, GOAL], 0.1),
        true,
        &expert(),
    );
    assert!((m.tl - 20.0).abs() < 1e-9, "TL {}", m.tl);
    assert!((m.spl - 0.5).abs() < 1e-9, "SPL {}", m.spl);
    assert!((m.spl_paper - 0.5).abs() < 1e-9);
    assert!(m.ndtw < 1.0 && m.ndtw > 0.0);
}

#[test]
fn a_stop_3_1_m_from_the_goal_fails_both_rules() {
    let m = metrics(
        walk(&[Point2::new(0.0, 0.0), Point2::new(6.9, 0.0)], 0.1),
        true,
        &expert(),
    );
    assert!((m.ne - 3.1).abs() < 1e-9, "NE {}", m.ne);
    assert_eq!((m.success_paper, m.success_strict, m.os), (0.0, 0.0, 0.0));
    assert_eq!((m.spl, m.spl_paper, m.sdtw), (0.0, 0.0, 0.0));
}

#[test]
fn entering_the_radius_without_stopping_passes_only_the_papers_rule() {
    let m = metrics(
        walk(&[Point2::new(0.0, 0.0), Point2::new(8.0, 0.0)], 0.1),
        false,
        &expert(),
    );
    assert_eq!(m.success_paper, 1.0);
    assert_eq!(m.success_strict, 0.0);
    assert_eq!(m.os, 1.0);
    assert_eq!(m.spl, 0.0);
    assert!(
        m.spl_paper > 0.99,
        "reached with 8 m against a 10 m geodesic"
    );
}

#[test]
fn passing_through_the_radius_and_leaving_it_is_an_oracle_success_only_when_stopped_outside() {
    let out_and_back = walk(
        &[
            Point2::new(0.0, 0.0),
            Point2::new(8.0, 0.0),
            Point2::new(2.0, 0.0),
        ],
        0.1,
    );
    let m = metrics(out_and_back, true, &expert());
    assert_eq!(m.os, 1.0);
    assert_eq!(m.success_strict, 0.0);
    assert!((m.ne - 8.0).abs() < 1e-9);
}

#[test]
fn dtw_of_a_worked_example() {
    let q = [Point2::new(0.0, 0.0), Point2::new(1.0, 0.0)];
    let r = [
        Point2::new(0.0, 0.0),
        Point2::new(1.0, 0.0),
        Point2::new(2.0, 0.0),
    ];
    // Best warping: (q0,r0) 0, (q1,r1) 0, (q1,r2) 1.
    assert_eq!(dtw(&q, &r), 1.0);
    let m = metrics(q.to_vec(), false, &r);
    assert!((m.ndtw - (-1.0f64 / 9.0).exp()).abs() < 1e-12);
}

//! The feedback controller drives a unicycle along random polylines to their ends.

#![allow(clippy::unwrap_used)] // a test that cannot unwrap has failed

use nalgebra::{Point2, Vector2};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use robovln_config::Config;
use robovln_policy::rt::controller::{
    ControllerSpec, FeedbackController, PATH_CAPACITY, PathError, ReferencePath,
};
use robovln_policy::rt::safety::{Safety, SafetyLimits};

#[test]
fn the_carrot_follower_ends_within_half_a_metre_of_every_path_end() {
    let cfg = Config::default();
    let dt = 1.0 / cfg.timing.rate_hz;
    let spec = ControllerSpec::from_config(&cfg);
    let mut rng = ChaCha8Rng::seed_from_u64(42);
    for path_no in 0..100 {
        // 2 to 12 segments of 0.5 to 3 m, each turning up to 100° from the last.
        let mut p = Point2::new(0.0, 0.0);
        let mut heading: f64 = rng.random_range(-3.0..3.0);
        let mut points = vec![p];
        for _ in 0..rng.random_range(2..=12) {
            heading += rng.random_range(-1.75..1.75);
            p += Vector2::new(heading.cos(), heading.sin()) * rng.random_range(0.5..3.0);
            points.push(p);
        }
        let mut controller = FeedbackController::new(spec, ReferencePath::new(&points).unwrap());
        let mut safety = Safety::new(SafetyLimits::from_config(&cfg));
        let (mut pos, mut yaw) = (Point2::new(0.0, 0.0), rng.random_range(-3.0..3.0));
        let mut done = false;
        for _ in 0..20_000 {
            let out = controller.step(&pos, yaw);
            if out.done {
                done = true;
                break;
            }
            let cmd = safety.filter(out.linear, out.angular, true);
            pos += Vector2::new(yaw.cos(), yaw.sin()) * cmd.linear * dt;
            yaw += cmd.angular * dt;
        }
        let miss = (pos - points[points.len() - 1]).norm();
        assert!(done, "path {path_no}: never done, {miss:.2} m from the end");
        assert!(
            miss <= 0.5,
            "path {path_no}: ended {miss:.2} m from the last waypoint"
        );
    }
}

#[test]
fn paths_beyond_capacity_or_empty_or_not_finite_are_refused() {
    assert_eq!(ReferencePath::new(&[]).unwrap_err(), PathError::Empty);
    let long = vec![Point2::new(0.0, 0.0); PATH_CAPACITY + 1];
    assert_eq!(
        ReferencePath::new(&long).unwrap_err(),
        PathError::TooLong(PATH_CAPACITY + 1)
    );
    let bad = [Point2::new(0.0, 0.0), Point2::new(f64::NAN, 1.0)];
    assert_eq!(
        ReferencePath::new(&bad).unwrap_err(),
        PathError::NonFinite(1)
    );
    let one = ReferencePath::new(&[Point2::new(1.0, 2.0)]).unwrap();
    assert_eq!(one.at(0.5), Point2::new(1.0, 2.0));
}

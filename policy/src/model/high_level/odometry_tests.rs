//! A high level that takes odometry: it trains, records it, drives step by step as it was
//! trained on whole windows, and reads the pose it is given.
#![allow(clippy::unwrap_used)]

use crate::model::encoders::Frozen;
use crate::model::hcm::{HcmDims, HcmReasoner};
use crate::model::trainer::tests::{
    DIMS, Driven, frame, pose, trains_and_drives_as_trained, untrained_high_level,
};

use super::HighLevelDims;

#[test]
fn with_odometry_the_high_level_trains_and_drives_as_trained() {
    let dims = HcmDims {
        high: HighLevelDims {
            odometry: true,
            // The reasoner then feeds back nothing a teacher-forced window would not see.
            feeds_previous: false,
            ..DIMS.high
        },
        ..DIMS
    };
    // The reasoner measures from the first pose it sees, as the lanes do from the episode's.
    let Driven {
        mut reasoner,
        lane,
        trained,
        ..
    } = trains_and_drives_as_trained(dims);
    assert!(reasoner.dims().odometry, "the file records it");

    // The same frames along another path give other probabilities: the pose is read.
    reasoner.start_episode(&lane.tokens).unwrap();
    let (rgb, depth) = frame(&lane, 0);
    reasoner.observe(0, pose(0), rgb, &depth, 64, 64).unwrap();
    let (rgb, depth) = frame(&lane, 1);
    let far = [pose(0)[0] + 4.0, pose(0)[1] - 3.0, pose(0)[2] + 2.0];
    let elsewhere = reasoner.observe(400, far, rgb, &depth, 64, 64).unwrap();
    let gap: f32 = elsewhere
        .probabilities
        .iter()
        .zip(&trained[4..8])
        .map(|(a, b)| (a - b).abs())
        .sum();
    assert!(
        gap > 1e-4,
        "{:?} against {:?}",
        elsewhere.probabilities,
        &trained[4..8]
    );

    // Weights without it read as without it, and ignore the pose.
    let plain = untrained_high_level(DIMS);
    let mut reasoner = HcmReasoner::from_file(&plain, &Frozen::default()).unwrap();
    assert!(!reasoner.dims().odometry);
    let mut second_step = |tick: u64, at: [f64; 3]| {
        reasoner.start_episode(&lane.tokens).unwrap();
        let (rgb, depth) = frame(&lane, 0);
        reasoner.observe(0, pose(0), rgb, &depth, 64, 64).unwrap();
        let (rgb, depth) = frame(&lane, 1);
        reasoner.observe(tick, at, rgb, &depth, 64, 64).unwrap()
    };
    assert_eq!(second_step(1, pose(1)), second_step(400, far));
}

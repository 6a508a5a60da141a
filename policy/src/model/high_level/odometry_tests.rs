//! A high level that takes odometry: it trains, records it, drives step by step as it was
//! trained on whole windows, and reads the pose it is given.
#![allow(clippy::unwrap_used)]

use crate::model::encoders::Frozen;
use crate::model::hcm::{Carried, HcmDims, HcmReasoner};
use crate::model::trainer::Trainer;
use crate::model::trainer::tests::{DIMS, SETTINGS, batch, drive, first_lane, frame, pose};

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
    let data = batch(3);
    let mut trainer = Trainer::new(dims, 7, SETTINGS).unwrap();
    let losses: Vec<_> = (0..30)
        .map(|_| {
            trainer
                .step(&data, &mut Carried::default())
                .unwrap()
                .subgoal
        })
        .collect();
    assert!(losses[29] < 0.95 * losses[0], "{losses:?}");

    let mut lane = first_lane(data);
    lane.starts = vec![true];
    let logits = trainer.predict(&lane).unwrap().logits.unwrap();
    let trained = candle_nn::ops::softmax_last_dim(&logits)
        .unwrap()
        .flatten_all()
        .unwrap()
        .to_vec1::<f32>()
        .unwrap();
    let file = trainer.export_high_level("hcm", "test").unwrap();
    let mut reasoner = HcmReasoner::from_file(&file, &Frozen::default()).unwrap();
    assert!(reasoner.dims().odometry, "the file records it");
    // The reasoner measures from the first pose it sees, as the lanes do from the episode's.
    for (k, decision) in drive(&mut reasoner, &lane).iter().enumerate() {
        for (i, p) in decision.probabilities.iter().enumerate() {
            assert!((trained[4 * k + i] - p).abs() < 1e-5, "step {k}");
        }
    }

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
    let plain = Trainer::new(DIMS, 7, SETTINGS)
        .unwrap()
        .export_high_level("hcm", "test")
        .unwrap();
    let reasoner = HcmReasoner::from_file(&plain, &Frozen::default()).unwrap();
    assert!(!reasoner.dims().odometry);
}

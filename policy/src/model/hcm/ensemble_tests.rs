//! High levels that vote: the mean of their probabilities, this one's features.
#![allow(clippy::unwrap_used)]

use crate::model::encoders::Frozen;
use crate::model::hcm::{HcmDims, HcmReasoner, choose};
use crate::model::high_level::HighLevelDims;
use crate::model::top_down::MapSpec;
use crate::model::trainer::Trainer;
use crate::model::trainer::tests::{DIMS, SETTINGS, batch, drive, first_lane};
use crate::rt::weights::TensorFile;

/// A high level with every per-episode state the reasoner keeps: odometry, a top-down memory.
const REMEMBERING: HcmDims = HcmDims {
    high: HighLevelDims {
        odometry: true,
        top_down: Some(MapSpec {
            hfov_deg: 90.0,
            height_m: 1.25,
            floor_colour: false,
        }),
        ..DIMS.high
    },
    ..DIMS
};

fn high_level(dims: HcmDims, seed: u64) -> TensorFile {
    let trainer = Trainer::new(dims, seed, SETTINGS).unwrap();
    trainer.export_high_level("hcm", "test").unwrap()
}

fn reasoner(file: &TensorFile) -> HcmReasoner {
    HcmReasoner::from_file(file, &Frozen::default()).unwrap()
}

#[test]
fn voters_choose_from_the_mean_of_their_probabilities_and_the_features_are_the_first_ones() {
    let dims = HcmDims {
        high: HighLevelDims {
            // Then a voter's input does not hang on the choices made, so each alone sees what
            // it sees in the ensemble.
            feeds_previous: false,
            ..REMEMBERING.high
        },
        ..REMEMBERING
    };
    let (a, b) = (high_level(dims, 11), high_level(dims, 12));
    let data = first_lane(batch(6));
    let alone_a = drive(&mut reasoner(&a), &data);
    let alone_b = drive(&mut reasoner(&b), &data);
    let mut both = reasoner(&a);
    both.add_voter(reasoner(&b)).unwrap();
    assert_eq!(both.voters(), 2);
    // Twice, so that a second episode starts every voter afresh.
    for _ in 0..2 {
        let voted = drive(&mut both, &data);
        for ((v, a), b) in voted.iter().zip(&alone_a).zip(&alone_b) {
            assert_ne!(a.probabilities, b.probabilities, "two draws, two opinions");
            for k in 0..4 {
                let mean = (a.probabilities[k] + b.probabilities[k]) / 2.0;
                assert!(
                    (v.probabilities[k] - mean).abs() < 1e-6,
                    "{v:?} {a:?} {b:?}"
                );
            }
            assert_eq!(v.subgoal, choose(&v.probabilities, 0.0));
            assert_eq!(v.features, a.features, "the low level reads the first's");
            assert_ne!(v.features, b.features);
        }
    }
}

#[test]
fn a_high_level_voting_with_its_own_copy_decides_as_it_does_alone() {
    // It feeds its previous sub-goal back: the voter must be given the ensemble's choice.
    const { assert!(REMEMBERING.high.feeds_previous) };
    let file = high_level(REMEMBERING, 11);
    let data = first_lane(batch(6));
    let alone = drive(&mut reasoner(&file), &data);
    let mut twice = reasoner(&file);
    twice.add_voter(reasoner(&file)).unwrap();
    let voted = drive(&mut twice, &data);
    for (v, a) in voted.iter().zip(&alone) {
        assert_eq!(v.subgoal, a.subgoal);
        assert_eq!(v.features, a.features);
        for k in 0..4 {
            assert!((v.probabilities[k] - a.probabilities[k]).abs() < 1e-6);
        }
    }
}

#[test]
fn a_voter_reading_another_vocabulary_is_refused() {
    let other = HcmDims {
        high: HighLevelDims {
            vocabulary: DIMS.high.vocabulary + 3,
            ..DIMS.high
        },
        ..DIMS
    };
    let mut first = reasoner(&high_level(DIMS, 11));
    let err = first
        .add_voter(reasoner(&high_level(other, 12)))
        .unwrap_err()
        .to_string();
    assert!(err.contains("13 words") && err.contains("10"), "{err}");
    assert_eq!(first.voters(), 1);
}

//! The reasoner's own rules over its high level's probabilities.
#![allow(clippy::unwrap_used)]

use crate::model::encoders::Frozen;
use crate::model::hcm::{HcmDims, HcmReasoner};
use crate::model::high_level::HighLevelDims;
use crate::model::trainer::Trainer;
use crate::model::trainer::tests::{DIMS, SETTINGS, batch, drive, first_lane};
use crate::rt::low_level::STOP_PHASE;

#[test]
fn before_the_earliest_tick_a_sure_stop_phase_gives_way_to_the_likeliest_move() {
    let dims = HcmDims {
        high: HighLevelDims {
            // Its choices are then not fed back, so that both runs see the same inputs.
            feeds_previous: false,
            ..DIMS.high
        },
        ..DIMS
    };
    let trainer = Trainer::new(dims, 11, SETTINGS).unwrap();
    let mut file = trainer.export_high_level("hcm", "test").unwrap();
    // A head biased to the stop phase, however the frames look, and to *right* among the moves.
    let bias = file.tensors.get_mut("high.head.bias").unwrap();
    bias.values = vec![0.0, 1.0, 2.0, 30.0];
    let data = first_lane(batch(4));
    let decide = |earliest: u64| {
        let mut reasoner = HcmReasoner::from_file(&file, &Frozen::default()).unwrap();
        reasoner.set_stop_phase_probability(0.9);
        reasoner.set_stop_phase_earliest_tick(earliest);
        drive(&mut reasoner, &data)
    };
    let free = decide(0);
    assert!(free.iter().all(|d| d.subgoal == STOP_PHASE), "{free:?}");
    let held = decide(3);
    let chosen: Vec<usize> = held.iter().map(|d| d.subgoal).collect();
    assert_eq!(
        chosen[..3],
        [2, 2, 2],
        "the likeliest move, not the stop phase"
    );
    assert!(chosen[3..].iter().all(|&c| c == STOP_PHASE), "{chosen:?}");
    // The rule picks among the probabilities; it does not change them.
    for (a, b) in free.iter().zip(&held) {
        assert_eq!(a.probabilities, b.probabilities);
        assert!(a.probabilities[STOP_PHASE] > 0.99);
    }
}

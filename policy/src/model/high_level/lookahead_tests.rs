//! The high level's look-ahead head: trained toward where the expert will be, recorded in
//! the weights, and read by nothing that drives.
#![allow(clippy::unwrap_used)]

use super::{HighLevelDims, LOOKAHEAD_HEAD};
use crate::model::encoders::Frozen;
use crate::model::hcm::{Carried, HcmDims, HcmReasoner};
use crate::model::lookahead::LOOKAHEAD;
use crate::model::trainer::tests::{DIMS, SETTINGS, batch, drive, first_lane};
use crate::model::trainer::{TrainSettings, Trainer};

#[test]
fn the_high_level_learns_where_the_expert_goes_and_driving_does_not_read_it() {
    let data = batch(1);
    let mut without = Trainer::new(DIMS, 7, SETTINGS).unwrap();
    let plain = without.step(&data, &mut Carried::default()).unwrap();
    assert_eq!(plain.lookahead, 0.0, "no head, no term");

    let dims = HcmDims {
        high: HighLevelDims {
            lookahead_head: true,
            feeds_previous: false,
            ..DIMS.high
        },
        ..DIMS
    };
    // The term weighs more than by default, so that a few steps teach it.
    let settings = TrainSettings {
        lookahead_loss_weight: 10.0,
        ..SETTINGS
    };
    let mut trainer = Trainer::new(dims, 7, settings).unwrap();
    let losses: Vec<_> = (0..60)
        .map(|_| trainer.step(&data, &mut Carried::default()).unwrap())
        .collect();
    let first = losses[0].lookahead;
    assert!(first > 0.0, "{losses:?}");
    assert!(losses[59].lookahead < 0.5 * first, "{losses:?}");
    let out = trainer.predict(&data).unwrap().lookahead.unwrap();
    assert_eq!(out.dims(), [data.lanes, data.steps, LOOKAHEAD]);

    // The weights record the head; without its tensors and its flag they drive the same.
    let mut lane = first_lane(data);
    lane.starts = vec![true];
    let file = trainer.export_high_level("hcm", "test").unwrap();
    let mut reasoner = HcmReasoner::from_file(&file, &Frozen::default()).unwrap();
    assert!(reasoner.dims().lookahead_head, "the file records the head");
    let with_head = drive(&mut reasoner, &lane);
    let mut headless = file.clone();
    let head = format!("high.{LOOKAHEAD_HEAD}.");
    let before = headless.tensors.len();
    headless.tensors.retain(|name, _| !name.starts_with(&head));
    assert_eq!(headless.tensors.len(), before - 2, "a weight and a bias");
    headless.metadata.remove("lookahead_head");
    let mut reasoner = HcmReasoner::from_file(&headless, &Frozen::default()).unwrap();
    assert!(!reasoner.dims().lookahead_head);
    let without_head = drive(&mut reasoner, &lane);
    for (k, (a, b)) in with_head.iter().zip(&without_head).enumerate() {
        assert_eq!(a.probabilities, b.probabilities, "step {k}");
        assert_eq!(a.subgoal, b.subgoal, "step {k}");
    }
}

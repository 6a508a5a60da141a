//! The LSTM state's attention over the instruction: its weights, and a high level with it
//! that trains, records it, and drives step by step as it was trained on whole windows.
#![allow(clippy::unwrap_used)]

use candle_core::{Device, Tensor};

use super::{HighLevelDims, attention_weights};
use crate::model::encoders::Frozen;
use crate::model::hcm::{Carried, HcmDims, HcmReasoner};
use crate::model::trainer::Trainer;
use crate::model::trainer::tests::{DIMS, SETTINGS, batch, drive, first_lane};

#[test]
fn the_weights_skip_padding_and_follow_the_query() {
    let d = &Device::Cpu;
    // Two sequences of three tokens; the second's last is padding.
    let keys = Tensor::from_slice(
        &[1f32, 0., 0., 1., 1., 1., /**/ 1., 0., 0., 1., 9., 9.],
        (2, 3, 2),
        d,
    )
    .unwrap();
    let mask = Tensor::from_slice(&[1f32, 1., 1., 1., 1., 0.], (2, 3), d).unwrap();
    let weights = |q: [f32; 4]| {
        let q = Tensor::from_slice(&q, (2, 2), d).unwrap();
        attention_weights(&q, &keys, &mask)
            .unwrap()
            .flatten_all()
            .unwrap()
            .to_vec1::<f32>()
            .unwrap()
    };
    // A query that prefers nothing weighs the tokens evenly, padding not at all.
    let even = weights([0.0; 4]);
    for (w, e) in even.iter().zip([1. / 3., 1. / 3., 1. / 3., 0.5, 0.5, 0.0]) {
        assert!((w - e).abs() < 1e-6, "{even:?}");
    }
    // One along the first axis weighs the tokens that lie along it most; the padding,
    // however much it lies along the query, still gets nothing.
    let first = weights([4.0, 0.0, 4.0, 4.0]);
    assert!(first[0] > first[1] && first[2] > first[1], "{first:?}");
    assert!(
        first[5] == 0.0 && (first[3] + first[4] - 1.0).abs() < 1e-6,
        "{first:?}"
    );
}

#[test]
fn with_attention_the_high_level_trains_and_drives_as_trained() {
    let dims = HcmDims {
        high: HighLevelDims {
            instruction_attention: true,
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
    assert!(file.tensors.contains_key("high.instruction_query.weight"));
    let mut reasoner = HcmReasoner::from_file(&file, &Frozen::default()).unwrap();
    assert!(reasoner.dims().instruction_attention, "the file records it");
    for (k, decision) in drive(&mut reasoner, &lane).iter().enumerate() {
        for (i, p) in decision.probabilities.iter().enumerate() {
            assert!((trained[4 * k + i] - p).abs() < 1e-5, "step {k}");
        }
    }

    // Weights without it read as without it.
    let plain = Trainer::new(DIMS, 7, SETTINGS)
        .unwrap()
        .export_high_level("hcm", "test")
        .unwrap();
    let reasoner = HcmReasoner::from_file(&plain, &Frozen::default()).unwrap();
    assert!(!reasoner.dims().instruction_attention);
}

//! The LSTM state's attention over the instruction: its weights, and a high level with it
//! that trains, records it, and drives step by step as it was trained on whole windows.
#![allow(clippy::unwrap_used)]

use candle_core::{Device, Tensor};

use super::{HighLevelDims, attention_weights};
use crate::model::encoders::Frozen;
use crate::model::hcm::{HcmDims, HcmReasoner};
use crate::model::trainer::tests::{
    DIMS, Driven, trains_and_drives_as_trained, untrained_high_level,
};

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
    let Driven { file, reasoner, .. } = trains_and_drives_as_trained(dims);
    assert!(file.tensors.contains_key("high.instruction_query.weight"));
    assert!(reasoner.dims().instruction_attention, "the file records it");

    // Weights without it read as without it.
    let plain = untrained_high_level(DIMS);
    let reasoner = HcmReasoner::from_file(&plain, &Frozen::default()).unwrap();
    assert!(!reasoner.dims().instruction_attention);
}

//! A high level with a goal query of its own: it trains, records it, takes the goal-pooled
//! contexts as further LSTM inputs, drives step by step as trained, and is refused where
//! there is no attention over the instruction for it to stand beside.
#![allow(clippy::unwrap_used)]

use candle_core::{DType, Device};
use candle_nn::{VarBuilder, VarMap};

use crate::model::encoders::Frozen;
use crate::model::hcm::{HcmDims, HcmReasoner};
use crate::model::trainer::tests::{
    DIMS, Driven, high_lstm_inputs, trains_and_drives_as_trained, untrained_high_level,
};

use super::{HighLevel, HighLevelDims};

#[test]
fn with_a_goal_query_the_high_level_trains_records_it_and_drives_as_trained() {
    let high = HighLevelDims {
        instruction_attention: true,
        // The reasoner then feeds back nothing a teacher-forced window would not see.
        feeds_previous: false,
        ..DIMS.high
    };
    let goal = HcmDims {
        high: HighLevelDims {
            goal_query: true,
            ..high
        },
        ..DIMS
    };
    let Driven { file, reasoner, .. } = trains_and_drives_as_trained(goal);
    assert!(reasoner.dims().goal_query, "the file records it");
    assert_eq!(
        file.tensors["high.goal_query"].shape,
        [1, DIMS.high.d_model]
    );
    let plain = untrained_high_level(HcmDims { high, ..DIMS });
    // The RGB and the depth contexts, each pooled a second time.
    assert_eq!(
        high_lstm_inputs(&file),
        high_lstm_inputs(&plain) + 2 * DIMS.high.d_model
    );
    // Weights without it read as without it.
    let reasoner = HcmReasoner::from_file(&plain, &Frozen::default()).unwrap();
    assert!(!reasoner.dims().goal_query);
}

#[test]
fn a_goal_query_without_attention_over_the_instruction_is_refused() {
    for (instruction_attention, vision) in [(false, true), (true, false)] {
        let dims = HighLevelDims {
            goal_query: true,
            instruction_attention,
            vision,
            ..DIMS.high
        };
        let vars = VarMap::new();
        let vb = VarBuilder::from_varmap(&vars, DType::F32, &Device::Cpu);
        let err = HighLevel::new(dims, None, vb).unwrap_err().to_string();
        assert!(err.contains("goal query"), "{err}");
    }
}

//! A high level whose contexts carry each token's match: it trains, records it, takes the
//! match as a further LSTM input a head and a context, and drives step by step as trained.
#![allow(clippy::unwrap_used)]

use crate::model::encoders::Frozen;
use crate::model::hcm::{HcmDims, HcmReasoner};
use crate::model::trainer::tests::{
    DIMS, Driven, high_lstm_inputs, trains_and_drives_as_trained, untrained_high_level,
};

use super::HighLevelDims;

#[test]
fn with_the_match_the_high_level_trains_records_it_and_drives_as_trained() {
    // Pooled by the mean over the tokens, and by the LSTM state's attention.
    for instruction_attention in [false, true] {
        let high = HighLevelDims {
            instruction_attention,
            // The reasoner then feeds back nothing a teacher-forced window would not see.
            feeds_previous: false,
            ..DIMS.high
        };
        let matched = HcmDims {
            high: HighLevelDims {
                attention_match: true,
                ..high
            },
            ..DIMS
        };
        let Driven { file, reasoner, .. } = trains_and_drives_as_trained(matched);
        assert!(reasoner.dims().attention_match, "the file records it");
        let plain = untrained_high_level(HcmDims { high, ..DIMS });
        // The RGB and the depth contexts each carry a value a head.
        assert_eq!(
            high_lstm_inputs(&file),
            high_lstm_inputs(&plain) + 2 * DIMS.high.heads,
            "with instruction attention {instruction_attention}"
        );
        // Weights without it read as without it.
        let reasoner = HcmReasoner::from_file(&plain, &Frozen::default()).unwrap();
        assert!(!reasoner.dims().attention_match);
    }
}

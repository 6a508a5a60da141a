//! A low level that reads a range scan of the depth frame: the weights record it, the
//! reasoner measures it and sends it after the global features, and `rt` driven with what the
//! reasoner sends reproduces what trained, at a reasoner period.
#![allow(clippy::unwrap_used)]

use super::{Carried, HcmDims, HcmReasoner};
use crate::model::encoders::Frozen;
use crate::model::high_level::HighLevelDims;
use crate::model::low_level::LowLevelDims;
use crate::model::trainer::tests::{DIMS, SETTINGS, batch, first_lane, frame, pose};
use crate::model::trainer::{TrainSettings, Trainer};
use crate::rt::depth_scan::{self, ScanSpec};
use crate::rt::low_level::LowLevelPolicy;

const PERIOD: usize = 2;
const SCAN: ScanSpec = ScanSpec {
    bins: 5,
    hfov_deg: 90.0,
    camera_height_m: 1.25,
    top_m: 1.5,
};

fn dims() -> HcmDims {
    HcmDims {
        high: HighLevelDims {
            feeds_previous: false,
            depth_scan: Some(SCAN),
            ..DIMS.high
        },
        low: LowLevelDims {
            depth_scan_bins: SCAN.bins,
            ..DIMS.low
        },
    }
}

fn flat(t: &candle_core::Tensor) -> Vec<f32> {
    t.flatten_all().unwrap().to_vec1::<f32>().unwrap()
}

#[test]
fn the_weights_record_the_scan_and_rt_reads_it_after_the_depth_features() {
    let trainer = Trainer::new(dims(), 3, SETTINGS).unwrap();
    let high = trainer.export_high_level("hcm", "test").unwrap();
    let reasoner = HcmReasoner::from_file(&high, &Frozen::default()).unwrap();
    assert_eq!(reasoner.dims().depth_scan, Some(SCAN));
    let low =
        LowLevelPolicy::from_tensors(&trainer.export_low_level("test").unwrap().unwrap()).unwrap();
    let spec = low.spec();
    assert_eq!(spec.depth_scan_bins, SCAN.bins);
    assert_eq!(spec.depth_inputs(), DIMS.low.depth + SCAN.bins);
    assert_eq!(
        spec.lstm_inputs(),
        DIMS.low.rgb + DIMS.low.depth + SCAN.bins + DIMS.low.embedding
    );
    // Without the scan the depth input is the features alone.
    let plain = Trainer::new(DIMS, 3, SETTINGS).unwrap();
    let plain =
        LowLevelPolicy::from_tensors(&plain.export_low_level("test").unwrap().unwrap()).unwrap();
    assert_eq!(plain.spec().depth_inputs(), DIMS.low.depth);
    // A file whose scan is no scan is refused by name.
    let mut bad = high.clone();
    bad.metadata
        .insert(super::DEPTH_SCAN_HFOV_KEY.into(), "180".into());
    let err = HcmReasoner::from_file(&bad, &Frozen::default()).unwrap_err();
    assert!(err.to_string().contains("depth_scan_hfov_deg"), "{err}");
}

#[test]
fn the_reasoner_sends_the_scan_and_rt_drives_with_it_as_it_trained() {
    let settings = TrainSettings {
        reasoner_period: PERIOD,
        ..SETTINGS
    };
    let mut trainer = Trainer::new(dims(), 5, settings).unwrap();
    let data = batch(3);
    for _ in 0..10 {
        trainer.step(&data, &mut Carried::default()).unwrap();
    }
    let mut lane = first_lane(data);
    lane.starts = vec![true];
    let out = trainer.predict(&lane).unwrap();
    let (action, stop) = (
        flat(&out.action),
        flat(&candle_nn::ops::sigmoid(&out.stop).unwrap()),
    );
    let rt =
        LowLevelPolicy::from_tensors(&trainer.export_low_level("test").unwrap().unwrap()).unwrap();
    let high = trainer.export_high_level("hcm", "test").unwrap();
    let mut reasoner = HcmReasoner::from_file(&high, &Frozen::default()).unwrap();
    reasoner.start_episode(&lane.tokens).unwrap();
    let mut state = rt.zero_state();
    let mut features = Vec::new();
    for k in 0..lane.steps {
        let answer = k - k % PERIOD;
        if k == answer {
            let (rgb, depth) = frame(&lane, k);
            features = reasoner
                .observe(k as u64, pose(k), rgb, &depth, 64, 64)
                .unwrap()
                .features;
            let mut expected = [0.0; SCAN.bins];
            depth_scan::scan(&SCAN, |i| depth[i], 64, 64, &mut expected);
            assert_eq!(features.len(), DIMS.low.rgb + DIMS.low.depth + SCAN.bins);
            assert_eq!(features[features.len() - SCAN.bins..], expected, "step {k}");
            assert!(
                expected.iter().any(|&r| r < 1.0),
                "the frames have near hits"
            );
        }
        let (rgb, depth) = features.split_at(DIMS.low.rgb);
        let goal = lane.subgoal[answer] as usize;
        let r = rt
            .step(&mut state, rgb, depth, goal, lane.previous_action[k])
            .unwrap();
        let trained = [action[2 * k] * DIMS.low.v_max, action[2 * k + 1], stop[k]];
        for (i, (a, b)) in [r.linear, r.angular, r.stop_prob]
            .iter()
            .zip(trained)
            .enumerate()
        {
            assert!(
                (a - b).abs() <= 1e-5,
                "step {k} output {i}: rt {a}, trained {b}"
            );
        }
    }
}

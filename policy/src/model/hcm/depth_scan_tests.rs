//! A low level that reads a range scan of the depth frame: the weights record it, the
//! reasoner measures it and sends it after the global features, and `rt` driven with what the
//! reasoner sends reproduces what trained, at a reasoner period.
#![allow(clippy::unwrap_used)]

use super::period_tests::rt_drives_as_trained;
use super::{Carried, HcmDims, HcmReasoner};
use crate::model::encoders::Frozen;
use crate::model::high_level::HighLevelDims;
use crate::model::low_level::LowLevelDims;
use crate::model::trainer::tests::{DIMS, SETTINGS, batch, first_lane};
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
    let mut answers = 0;
    rt_drives_as_trained(&mut trainer, &lane, PERIOD, |k, features, depth| {
        let mut expected = [0.0; SCAN.bins];
        depth_scan::scan(&SCAN, |i| depth[i], 64, 64, &mut expected);
        assert_eq!(features.len(), DIMS.low.rgb + DIMS.low.depth + SCAN.bins);
        assert_eq!(features[features.len() - SCAN.bins..], expected, "step {k}");
        assert!(
            expected.iter().any(|&r| r < 1.0),
            "the frames have near hits"
        );
        answers += 1;
    });
    assert_eq!(answers, lane.steps.div_ceil(PERIOD));
}

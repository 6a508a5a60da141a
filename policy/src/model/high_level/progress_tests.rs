//! The high level's progress head: trained, read by the reasoner, leaned on to stop, and
//! added on top of weights that lack it.
#![allow(clippy::unwrap_used)]

use super::{HighLevelDims, PROGRESS_HEAD};
use crate::model::encoders::Frozen;
use crate::model::hcm::{Carried, HcmDims, HcmReasoner, choose};
use crate::model::trainer::tests::{DIMS, SETTINGS, batch, drive, first_lane};
use crate::model::trainer::{Batch, TrainSettings, Trainer};
use crate::rt::low_level::STOP_PHASE;

fn with_head() -> HcmDims {
    HcmDims {
        high: HighLevelDims {
            progress_head: true,
            // The reasoner then feeds back nothing a teacher-forced window would not see.
            feeds_previous: false,
            ..DIMS.high
        },
        ..DIMS
    }
}

/// The trainer's estimate of the share done at each step of a one-lane window.
fn trained_progress(trainer: &mut Trainer, data: &Batch) -> Vec<f32> {
    let out = trainer.predict(data).unwrap();
    out.progress
        .unwrap()
        .flatten_all()
        .unwrap()
        .to_vec1()
        .unwrap()
}

#[test]
fn the_high_level_learns_the_share_done_and_the_reasoner_reads_it_as_trained() {
    let data = batch(1);
    let mut without = Trainer::new(DIMS, 7, SETTINGS).unwrap();
    assert_eq!(
        without
            .step(&data, &mut Carried::default())
            .unwrap()
            .progress,
        0.0,
        "no head, no term"
    );
    // The term weighs more than by default, so that a few steps teach the LSTM to count.
    let settings = TrainSettings {
        progress_loss_weight: 10.0,
        ..SETTINGS
    };
    let mut trainer = Trainer::new(with_head(), 7, settings).unwrap();
    let losses: Vec<_> = (0..60)
        .map(|_| trainer.step(&data, &mut Carried::default()).unwrap())
        .collect();
    assert!(losses[0].progress > 0.0, "{losses:?}");
    assert!(losses[59].progress < 0.6 * losses[0].progress, "{losses:?}");

    let mut lane = first_lane(data);
    lane.starts = vec![true];
    let trained = trained_progress(&mut trainer, &lane);
    let file = trainer.export_high_level("hcm", "test").unwrap();
    let mut reasoner = HcmReasoner::from_file(&file, &Frozen::default()).unwrap();
    assert!(reasoner.dims().progress_head, "the file records the head");
    let decisions = drive(&mut reasoner, &lane);
    for (k, d) in decisions.iter().enumerate() {
        let p = d.progress.unwrap();
        assert!(
            (p - trained[k]).abs() < 1e-5,
            "step {k}: {p} vs {}",
            trained[k]
        );
        // By default the estimate decides nothing.
        assert_eq!(d.subgoal, choose(&d.probabilities, 0.0), "step {k}");
    }
    // The estimate rises along the episode, as taught; past a share the stop phase is
    // chosen whatever its probability, and only there.
    assert!(trained[lane.steps - 1] > trained[0] + 0.3, "{trained:?}");
    let share = 0.5 * (trained[0] + trained[lane.steps - 1]);
    reasoner.set_stop_phase_progress(share);
    for (k, d) in drive(&mut reasoner, &lane).iter().enumerate() {
        let expected = if trained[k] > share {
            STOP_PHASE
        } else {
            decisions[k].subgoal
        };
        assert_eq!(d.subgoal, expected, "step {k}: {trained:?}");
    }

    let plain = without.export_high_level("hcm", "test").unwrap();
    let mut reasoner = HcmReasoner::from_file(&plain, &Frozen::default()).unwrap();
    assert!(
        drive(&mut reasoner, &lane)
            .iter()
            .all(|d| d.progress.is_none())
    );
}

#[test]
fn a_progress_head_the_weights_lack_starts_seeded_and_all_else_from_them() {
    let mut earlier = Trainer::new(DIMS, 3, SETTINGS).unwrap();
    earlier.step(&batch(2), &mut Carried::default()).unwrap();
    let high = earlier.export_high_level("hcm", "test").unwrap();
    let low = earlier.export_low_level("test").unwrap().unwrap();

    let dims = HcmDims {
        high: HighLevelDims {
            progress_head: true,
            ..DIMS.high
        },
        ..DIMS
    };
    let mut trainer = Trainer::new(dims, 5, SETTINGS).unwrap();
    let seeded = trainer.start_from(&[&high, &low]).unwrap();
    let head = format!("high.{PROGRESS_HEAD}.");
    assert_eq!(
        seeded,
        [format!("{head}bias"), format!("{head}weight")],
        "only the head is missing"
    );
    let started = trainer.export_high_level("hcm", "test").unwrap();
    let fresh = Trainer::new(dims, 5, SETTINGS)
        .unwrap()
        .export_high_level("hcm", "test")
        .unwrap();
    for (name, t) in &started.tensors {
        let expected = match high.tensors.get(name) {
            Some(from_file) => from_file,
            None => &fresh.tensors[name],
        };
        assert_eq!(t.values, expected.values, "{name}");
    }

    // Any other parameter the weights lack is still refused, by name.
    let mut lacking = high.clone();
    lacking.tensors.remove("high.head.weight");
    let err = Trainer::new(dims, 5, SETTINGS)
        .unwrap()
        .start_from(&[&lacking, &low])
        .unwrap_err()
        .to_string();
    assert!(err.contains("high.head.weight"), "{err}");
}

#[test]
fn a_head_fitted_alone_learns_and_leaves_every_other_parameter_as_it_was() {
    let data = batch(1);
    let settings = TrainSettings {
        progress_loss_weight: 10.0,
        learning_rate: 3e-2,
        ..SETTINGS
    };
    let mut trainer = Trainer::new(with_head(), 7, settings).unwrap();
    let head = format!("high.{PROGRESS_HEAD}.");
    assert_eq!(
        trainer.train_only(std::slice::from_ref(&head)).unwrap(),
        [format!("{head}bias"), format!("{head}weight")]
    );
    let before = trainer.export_high_level("hcm", "test").unwrap();
    let low = trainer.export_low_level("test").unwrap().unwrap();
    let losses: Vec<_> = (0..30)
        .map(|_| trainer.step(&data, &mut Carried::default()).unwrap())
        .collect();
    assert!(
        losses[29].progress < losses[0].progress,
        "{:?}",
        losses.iter().map(|l| l.progress).collect::<Vec<_>>()
    );
    let after = trainer.export_high_level("hcm", "test").unwrap();
    for (name, t) in &after.tensors {
        let same = t.values == before.tensors[name].values;
        assert_eq!(same, !name.starts_with(&head), "{name}");
    }
    assert_eq!(trainer.export_low_level("test").unwrap().unwrap(), low);

    let err = trainer
        .train_only(&["high.nothing.".to_owned()])
        .unwrap_err()
        .to_string();
    assert!(err.contains("high.nothing."), "{err}");
}

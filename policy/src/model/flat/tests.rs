#![allow(clippy::unwrap_used)]

use super::*;
use crate::model::trainer::tests::{DIMS, SETTINGS, batch, first_lane, frame};
use crate::model::trainer::{Batch, TrainSettings, Trainer};

const KINDS: [FlatKind; 4] = [
    FlatKind::Seq2Seq,
    FlatKind::ProgressMonitor,
    FlatKind::CrossModal,
    FlatKind::HcmFlat,
];

fn dims(kind: FlatKind) -> FlatDims {
    FlatDims {
        kind,
        high: DIMS.high,
        v_max: DIMS.low.v_max,
        w_max: DIMS.low.w_max,
        feeds_previous_command: true,
    }
}

#[test]
fn without_feeding_the_previous_command_the_outputs_do_not_depend_on_it() {
    let data = batch(5);
    let mut shifted = batch(5);
    for a in &mut shifted.previous_action {
        *a = [a[0] + 0.5, a[1] - 0.5];
    }
    for kind in KINDS {
        for feeds in [true, false] {
            let d = FlatDims {
                feeds_previous_command: feeds,
                ..dims(kind)
            };
            let mut trainer = Trainer::new(d, 11, SETTINGS).unwrap();
            let mut outputs = |b: &Batch| {
                let o = trainer.predict(b).unwrap();
                let mut v = o.action.flatten_all().unwrap().to_vec1::<f32>().unwrap();
                v.extend(o.stop.flatten_all().unwrap().to_vec1::<f32>().unwrap());
                v
            };
            let (a, b) = (outputs(&data), outputs(&shifted));
            let differ = a.iter().zip(&b).any(|(x, y)| (x - y).abs() > 1e-6);
            assert_eq!(
                differ, feeds,
                "{kind:?}, feeding the previous command: {feeds}"
            );
        }
    }
}

#[test]
fn names_round_trip() {
    for k in KINDS {
        assert_eq!(FlatKind::from_name(k.name()), Some(k));
    }
    assert_eq!(FlatKind::from_name("hcm"), None);
}

#[test]
fn each_flat_agent_learns_its_own_terms() {
    let data = batch(1);
    for kind in KINDS {
        let run = || {
            let mut trainer = Trainer::new(dims(kind), 7, SETTINGS).unwrap();
            (0..20)
                .map(|_| trainer.step(&data, &mut Carried::default()).unwrap())
                .collect::<Vec<_>>()
        };
        let l = run();
        assert!(l[19].total < 0.8 * l[0].total, "{kind:?}: {l:?}");
        // Only hcm_flat chooses sub-goals, and only the Progress Monitor tracks progress.
        assert_eq!(l[0].subgoal > 0.0, kind == FlatKind::HcmFlat, "{kind:?}");
        assert_eq!(
            l[0].progress > 0.0,
            kind == FlatKind::ProgressMonitor,
            "{kind:?}"
        );
        if kind == FlatKind::ProgressMonitor {
            assert!(l[19].progress < l[0].progress, "{l:?}");
        }
        if kind == FlatKind::CrossModal {
            assert_eq!(l, run(), "the same seed trains the same way");
        }
    }
}

#[test]
fn the_reasoner_drives_as_the_flat_agent_trained() {
    for (kind, feeds) in KINDS.iter().flat_map(|&k| [(k, true), (k, false)]) {
        let dims = |kind| FlatDims {
            feeds_previous_command: feeds,
            ..dims(kind)
        };
        let mut trainer = Trainer::new(dims(kind), 3, SETTINGS).unwrap();
        trainer.step(&batch(2), &mut Carried::default()).unwrap();
        let mut data = first_lane(batch(4));
        let t = data.steps;
        let file = trainer.export_high_level(kind.name(), "test").unwrap();
        let mut reasoner = FlatReasoner::from_file(&file).unwrap();
        assert_eq!(reasoner.dims(), dims(kind));
        reasoner.start_episode(&data.tokens.clone()).unwrap();
        let mut decided = Vec::new();
        for k in 0..t {
            let (rgb, depth) = frame(&data, k);
            decided.push(reasoner.observe(rgb, &depth, 64, 64).unwrap());
        }
        // The training path, fed what the reasoner fed itself.
        for k in 1..t {
            let c = decided[k - 1].command;
            data.previous_action[k] = [c[0], c[1]];
            data.previous_subgoal[k] = decided[k - 1].subgoal.map_or(4, |g| g as u32);
        }
        data.previous_action[0] = [0.0; 2];
        data.previous_subgoal[0] = 4;
        let out = trainer.predict(&data).unwrap();
        let action = out.action.flatten_all().unwrap().to_vec1::<f32>().unwrap();
        let stop = candle_nn::ops::sigmoid(&out.stop)
            .unwrap()
            .flatten_all()
            .unwrap()
            .to_vec1::<f32>()
            .unwrap();
        for (k, d) in decided.iter().enumerate() {
            let trained = [
                action[2 * k] * DIMS.low.v_max,
                action[2 * k + 1] * DIMS.low.w_max,
                stop[k],
            ];
            for (i, (a, b)) in d.command.iter().zip(trained).enumerate() {
                assert!(
                    (a - b).abs() <= 1e-5,
                    "{kind:?} step {k} output {i}: reasoner {a}, trained {b}"
                );
            }
            assert_eq!(d.subgoal.is_some(), kind == FlatKind::HcmFlat);
        }
    }
}

#[test]
fn reversing_keeps_the_padding_in_place() {
    let tokens = Tensor::from_vec(vec![5u32, 6, 7, 0, 8, 9, 0, 0], (2, 4), &Device::Cpu).unwrap();
    let r = reverse_words(&tokens).unwrap().to_vec2::<u32>().unwrap();
    assert_eq!(r, [[2, 1, 0, 3], [1, 0, 2, 3]]);
}

#[test]
fn a_flat_agent_refuses_to_train_at_a_reasoner_period() {
    let settings = TrainSettings {
        reasoner_period: 2,
        ..SETTINGS
    };
    for kind in KINDS {
        let err = Trainer::new(dims(kind), 1, settings)
            .unwrap_err()
            .to_string();
        assert!(err.contains("every tick, not one in 2"), "{kind:?}: {err}");
    }
}

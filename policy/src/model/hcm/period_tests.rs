//! Training at a reasoner period: the high level answers one step in n, only its answers are
//! taught, the low level holds them, and the reasoner answering one tick in n (with the
//! controller holding its answer) reproduces what trained.
#![allow(clippy::unwrap_used)]

use super::{Carried, HcmDims, HcmReasoner, REASONER_PERIOD_KEY};
use crate::model::encoders::Frozen;
use crate::model::high_level::HighLevelDims;
use crate::model::trainer::tests::{DIMS, SETTINGS, batch, first_lane, frame, pose};
use crate::model::trainer::{Batch, TrainSettings, Trainer};
use crate::rt::low_level::LowLevelPolicy;

const PERIOD: usize = 2;

fn dims() -> HcmDims {
    HcmDims {
        high: HighLevelDims {
            // The reasoner then feeds back nothing a teacher-forced window would not see.
            feeds_previous: false,
            odometry: true,
            ..DIMS.high
        },
        ..DIMS
    }
}

fn trained(seed: u64) -> (Trainer, Batch) {
    let settings = TrainSettings {
        reasoner_period: PERIOD,
        ..SETTINGS
    };
    let mut trainer = Trainer::new(dims(), seed, settings).unwrap();
    let data = batch(3);
    for _ in 0..10 {
        trainer.step(&data, &mut Carried::default()).unwrap();
    }
    let mut lane = first_lane(data);
    lane.starts = vec![true];
    (trainer, lane)
}

fn flat(t: &candle_core::Tensor) -> Vec<f32> {
    t.flatten_all().unwrap().to_vec1::<f32>().unwrap()
}

#[test]
fn the_reasoner_answering_one_tick_in_the_period_decides_as_the_high_level_trained() {
    let (mut trainer, lane) = trained(4);
    let out = trainer.predict(&lane).unwrap();
    let p = flat(&candle_nn::ops::softmax_last_dim(out.logits.as_ref().unwrap()).unwrap());
    let file = trainer.export_high_level("hcm", "test").unwrap();
    assert_eq!(file.metadata[REASONER_PERIOD_KEY], PERIOD.to_string());
    assert_eq!(file.trained_period().unwrap(), PERIOD as u32);
    let mut reasoner = HcmReasoner::from_file(&file, &Frozen::default()).unwrap();
    reasoner.start_episode(&lane.tokens).unwrap();
    for k in 0..lane.steps {
        let answer = k - k % PERIOD;
        // Between answers the window holds the last one.
        assert_eq!(
            p[4 * k..4 * k + 4],
            p[4 * answer..4 * answer + 4],
            "step {k}"
        );
        if k != answer {
            continue;
        }
        let (rgb, depth) = frame(&lane, k);
        let d = reasoner
            .observe(k as u64, pose(k), rgb, &depth, 64, 64)
            .unwrap();
        for (i, q) in d.probabilities.iter().enumerate() {
            assert!((p[4 * k + i] - q).abs() < 1e-5, "step {k}");
        }
    }
    // The answers differ from one to the next, or holding them would prove nothing.
    assert_ne!(p[..4], p[4 * PERIOD..4 * PERIOD + 4]);
}

#[test]
fn only_the_answered_steps_teach_the_sub_goal() {
    let (mut trainer, lane) = trained(5);
    let loss = |trainer: &mut Trainer, data: &Batch| {
        trainer
            .evaluate(data, &mut Carried::default())
            .unwrap()
            .subgoal
    };
    let base = loss(&mut trainer, &lane);
    let relabel = |data: &Batch, answered: bool| {
        let mut other = data.clone();
        for (k, g) in other.subgoal.iter_mut().enumerate() {
            if k.is_multiple_of(PERIOD) == answered {
                *g = (*g + 1) % 4;
            }
        }
        other
    };
    // The low level reads the answered steps' labels too, held; the sub-goal term alone is
    // compared.
    assert_eq!(loss(&mut trainer, &relabel(&lane, false)), base);
    assert_ne!(loss(&mut trainer, &relabel(&lane, true)), base);
}

#[test]
fn the_low_level_holds_the_answer_and_runs_in_rt_as_it_trained() {
    let (mut trainer, lane) = trained(6);
    rt_drives_as_trained(&mut trainer, &lane, PERIOD, |_, _, _| {});
}

/// Drives `lane` step by step through the exported reasoner, answering one step in `period`,
/// and `rt`'s low level fed what it sends, and checks every command against the trained
/// window's within 1e-5. `on_answer(step, features, depth)` sees each answer's features
/// and frame.
pub(super) fn rt_drives_as_trained(
    trainer: &mut Trainer,
    lane: &Batch,
    period: usize,
    mut on_answer: impl FnMut(usize, &[f32], &[f32]),
) {
    let out = trainer.predict(lane).unwrap();
    let (action, stop) = (
        flat(&out.action),
        flat(&candle_nn::ops::sigmoid(&out.stop).unwrap()),
    );
    let rt =
        LowLevelPolicy::from_tensors(&trainer.export_low_level("test").unwrap().unwrap()).unwrap();
    let file = trainer.export_high_level("hcm", "test").unwrap();
    let mut reasoner = HcmReasoner::from_file(&file, &Frozen::default()).unwrap();
    reasoner.start_episode(&lane.tokens).unwrap();
    let mut state = rt.zero_state();
    let mut features = Vec::new();
    let v_max = DIMS.low.v_max;
    for k in 0..lane.steps {
        let answer = k - k % period;
        if k == answer {
            let (rgb, depth) = frame(lane, k);
            features = reasoner
                .observe(k as u64, pose(k), rgb, &depth, 64, 64)
                .unwrap()
                .features;
            on_answer(k, &features, &depth);
        }
        let (rgb, depth) = features.split_at(DIMS.low.rgb);
        // Taught with the oracle's sub-goal at the answer it holds.
        let goal = lane.subgoal[answer] as usize;
        let r = rt
            .step(&mut state, rgb, depth, goal, lane.previous_action[k])
            .unwrap();
        let trained = [action[2 * k] * v_max, action[2 * k + 1], stop[k]];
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

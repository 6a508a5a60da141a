//! A high level that attends to a top-down memory: it trains, records its camera, drives step
//! by step as it was trained on the memory the lanes build, and reads the memory.
#![allow(clippy::unwrap_used)]

use crate::model::encoders::Frozen;
use crate::model::hcm::{Decision, HcmDims, HcmReasoner};
use crate::model::top_down::{MAP_CELLS, MAP_CHANNELS, MapSpec, TopDownMap};
use crate::model::trainer::Batch;
use crate::model::trainer::tests::{DIMS, Driven, batch, drive, frame, pose, trains_and_drives_on};
use crate::rt::weights::TensorFile;

use super::HighLevelDims;

const CAMERA: MapSpec = MapSpec {
    hfov_deg: 90.0,
    height_m: 1.25,
    floor_colour: false,
};

/// `data` with each lane's memory built along its steps from `pose`, as the lanes build it
/// (every step answered).
fn with_memory(mut data: Batch, spec: MapSpec) -> Batch {
    let per = MAP_CELLS * spec.channels();
    data.map = vec![0.0; data.lanes * data.steps * per];
    for lane in 0..data.lanes {
        let mut map = TopDownMap::new(spec);
        for k in 0..data.steps {
            let i = lane * data.steps + k;
            let (rgb, depth) = frame(&data, i);
            map.observe(pose(k), rgb, |p| f64::from(depth[p]), 64, 64);
            map.egocentric(pose(k), &mut data.map[i * per..(i + 1) * per]);
        }
    }
    data
}

#[test]
fn with_a_top_down_memory_the_high_level_trains_and_drives_as_trained() {
    trains_drives_and_reads(CAMERA);
}

#[test]
fn with_the_floor_colour_in_its_memory_the_high_level_trains_and_drives_as_trained() {
    let spec = MapSpec {
        floor_colour: true,
        ..CAMERA
    };
    let file = trains_drives_and_reads(spec);
    let keys = &file.tensors["high.map_cells.weight"];
    assert_eq!(keys.shape[1], MAP_CHANNELS + 3, "{:?}", keys.shape);
}

/// Trains a high level with a memory of `spec` and checks that it drives as trained, that
/// the file records `spec`, and that the memory reaches its decisions; returns the file.
fn trains_drives_and_reads(spec: MapSpec) -> TensorFile {
    let dims = HcmDims {
        high: HighLevelDims {
            top_down: Some(spec),
            // The reasoner then feeds back nothing a teacher-forced window would not see.
            feeds_previous: false,
            ..DIMS.high
        },
        ..DIMS
    };
    let mut data = batch(3);
    // Depth the memory keeps: 1.5–4 m, so the frames leave hits on the floor and walls.
    for mm in &mut data.depth_mm {
        *mm = 1500 + *mm % 2500;
    }
    let data = with_memory(data, spec);
    assert!(data.map.iter().any(|&v| v > 0.0));
    let Driven {
        file,
        reasoner,
        lane,
        trained,
    } = trains_and_drives_on(dims, data);
    assert_eq!(reasoner.dims().top_down, Some(spec), "the file records it");
    assert!(file.tensors.contains_key("high.map_code"));

    // Louder memory keys: the decisions move, so the memory reaches them (zero keys would
    // give the bias alone, whatever the weight)…
    let mut loud = file.clone();
    let weight = loud.tensors.get_mut("high.map_cells.weight").unwrap();
    weight.values.iter_mut().for_each(|v| *v *= 10.0);
    let mut loud = HcmReasoner::from_file(&loud, &Frozen::default()).unwrap();
    let along = probabilities(&drive(&mut loud, &lane));
    assert!(
        gap(&along, &trained) > 1e-3,
        "{along:?} against {trained:?}"
    );
    // … and the same frames seen from elsewhere make another memory: other decisions.
    loud.start_episode(&lane.tokens).unwrap();
    let away = |k: usize| [pose(k)[0] - 1.0, pose(k)[1] + 1.0, pose(k)[2] - 1.0];
    let elsewhere: Vec<Decision> = (0..lane.steps)
        .map(|k| {
            let (rgb, depth) = frame(&lane, k);
            loud.observe(k as u64, away(k), rgb, &depth, 64, 64)
                .unwrap()
        })
        .collect();
    let elsewhere = probabilities(&elsewhere);
    assert!(
        gap(&elsewhere, &along) > 1e-3,
        "{elsewhere:?} against {along:?}"
    );
    // A reasoner still starts each episode from an empty memory.
    assert_eq!(probabilities(&drive(&mut loud, &lane)), along);
    file
}

fn probabilities(decisions: &[Decision]) -> Vec<f32> {
    decisions.iter().flat_map(|d| d.probabilities).collect()
}

fn gap(a: &[f32], b: &[f32]) -> f32 {
    a.iter().zip(b).map(|(x, y)| (x - y).abs()).sum()
}

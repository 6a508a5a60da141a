//! Low-level policy weights: safetensors round trips, and every kind of bad file named.

#![allow(clippy::unwrap_used)] // a test that cannot unwrap has failed

mod common;

use robovln_policy::rt::low_level::{InputError, LowLevelPolicy};
use robovln_policy::rt::weights::{Storage, TensorFile, WeightsError};
use safetensors::{Dtype, tensor::TensorView};

fn run(policy: &LowLevelPolicy, steps: usize) -> Vec<[f32; 3]> {
    let s = policy.spec();
    let mut state = policy.zero_state();
    (0..steps)
        .map(|t| {
            let rgb = common::values(s.rgb_features, 100 + t as u64, 1.0);
            let depth = common::values(s.depth_features, 200 + t as u64, 1.0);
            let o = policy
                .step(&mut state, &rgb, &depth, t % 5, [0.3, -0.2])
                .unwrap();
            [o.linear, o.angular, o.stop_prob]
        })
        .collect()
}

#[test]
fn saved_weights_load_back_to_the_same_outputs() {
    let dir = tempfile::tempdir().unwrap();
    let policy = LowLevelPolicy::from_tensors(&common::policy_file(20, 10, 6, 16, 2)).unwrap();
    let path = dir.path().join("low.safetensors");
    policy.to_tensors().write(&path).unwrap();
    let back = LowLevelPolicy::load(&path).unwrap();
    assert_eq!(back.spec(), policy.spec());
    assert_eq!(back.spec().layers, 2);
    let (a, b) = (run(&policy, 30), run(&back, 30));
    for (x, y) in a.iter().zip(&b) {
        for k in 0..3 {
            assert!((x[k] - y[k]).abs() < 1e-6, "{x:?} vs {y:?}");
        }
        assert!(x[0].abs() <= 1.0 && x[1].abs() <= 1.0 && (0.0..=1.0).contains(&x[2]));
    }
}

#[test]
fn inputs_of_the_wrong_width_are_refused_without_computing() {
    let policy = LowLevelPolicy::from_tensors(&common::policy_file(20, 10, 6, 16, 1)).unwrap();
    let mut state = policy.zero_state();
    let e = policy
        .step(&mut state, &[0.0; 19], &[0.0; 10], 0, [0.0; 2])
        .unwrap_err();
    assert_eq!(
        e,
        InputError {
            input: "rgb",
            found: 19,
            expected: 20
        }
    );
    let e = policy
        .step(&mut state, &[0.0; 20], &[0.0; 10], 5, [0.0; 2])
        .unwrap_err();
    assert_eq!(e.input, "subgoal");
}

#[test]
fn weights_stored_in_f16_load_as_their_rounded_values_at_half_the_size() {
    let dir = tempfile::tempdir().unwrap();
    let mut file = common::policy_file(20, 10, 6, 16, 2);
    file.metadata.insert("note".into(), "kept".into());
    let (f32_path, f16_path) = (dir.path().join("f32"), dir.path().join("f16"));
    file.write(&f32_path).unwrap();
    file.write_as(&f16_path, Storage::F16).unwrap();
    let size = |p: &std::path::Path| std::fs::metadata(p).unwrap().len() as f64;
    let ratio = size(&f16_path) / size(&f32_path);
    assert!((0.5..0.55).contains(&ratio), "f16 / f32 size {ratio}");

    // Each value read back is the nearest f16 to the original, widened, and the metadata
    // and shapes are as written.
    let back = TensorFile::read(&f16_path).unwrap();
    assert_eq!(back.metadata, file.metadata);
    let mut rounded = 0;
    for (name, t) in &file.tensors {
        let b = &back.tensors[name];
        assert_eq!(b.shape, t.shape, "{name}");
        for (x, y) in t.values.iter().zip(&b.values) {
            assert_eq!(*y, half::f16::from_f32(*x).to_f32(), "{name}: {x}");
            rounded += usize::from(x != y);
        }
    }
    assert!(
        rounded > 0,
        "the random weights should not all be f16 already"
    );

    // The policy loaded from the f16 file is the policy of the rounded values, exactly.
    let mut pre_rounded = file.clone();
    for t in pre_rounded.tensors.values_mut() {
        for v in &mut t.values {
            *v = half::f16::from_f32(*v).to_f32();
        }
    }
    let from_f16 = LowLevelPolicy::load(&f16_path).unwrap();
    let from_rounded = LowLevelPolicy::from_tensors(&pre_rounded).unwrap();
    assert_eq!(run(&from_f16, 20), run(&from_rounded, 20));
    let exact = LowLevelPolicy::load(&f32_path).unwrap();
    assert_ne!(run(&from_f16, 20), run(&exact, 20));
}

#[test]
fn bf16_tensors_are_widened_and_values_past_f16_are_refused_by_name() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("bf16.safetensors");
    let values = [1.5_f32, -2.0e5, 0.0];
    let bytes: Vec<u8> = values
        .iter()
        .flat_map(|v| half::bf16::from_f32(*v).to_le_bytes())
        .collect();
    let view = TensorView::new(Dtype::BF16, vec![3], &bytes).unwrap();
    std::fs::write(
        &path,
        safetensors::serialize([("scale", view)], None).unwrap(),
    )
    .unwrap();
    let file = TensorFile::read(&path).unwrap();
    let read = &file.tensors["scale"].values;
    for (r, v) in read.iter().zip(values) {
        assert_eq!(*r, half::bf16::from_f32(v).to_f32());
    }
    // -2e5 is within bf16's range and past f16's.
    let out = dir.path().join("f16.safetensors");
    let msg = file.write_as(&out, Storage::F16).unwrap_err().to_string();
    assert!(
        msg.contains("f16.safetensors: tensor scale:")
            && msg.contains("at flat index 1 is past f16's range"),
        "{msg}"
    );
}

fn load_err(file: &TensorFile) -> String {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("w.safetensors");
    file.write(&path).unwrap();
    LowLevelPolicy::load(&path).unwrap_err().to_string()
}

#[test]
fn bad_weights_name_the_tensor() {
    let good = common::policy_file(20, 10, 6, 16, 1);

    let mut missing = good.clone();
    missing.tensors.remove("stop_head.bias");
    assert!(
        load_err(&missing).contains("tensor stop_head.bias is missing"),
        "{}",
        load_err(&missing)
    );

    let mut shape = good.clone();
    shape.insert("lstm.weight_hh_l0", &[64, 15], vec![0.0; 64 * 15]);
    let msg = load_err(&shape);
    assert!(
        msg.contains("lstm.weight_hh_l0") && msg.contains("[64, 15]"),
        "{msg}"
    );

    let mut head = good.clone();
    head.insert("action_head.weight", &[2, 17], vec![0.0; 34]);
    let msg = load_err(&head);
    assert!(
        msg.contains("action_head.weight has shape [2, 17], expected [2, 18]"),
        "{msg}"
    );

    let mut nan = good.clone();
    nan.tensors.get_mut("lstm.bias_ih_l0").unwrap().values[7] = f32::NAN;
    let msg = load_err(&nan);
    assert!(
        msg.contains("lstm.bias_ih_l0 holds a non-finite value at flat index 7"),
        "{msg}"
    );

    let mut meta = good.clone();
    meta.metadata.remove("w_max");
    assert!(load_err(&meta).contains("metadata w_max: missing"));

    // A dtype other than f32.
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("f64.safetensors");
    let bytes = vec![0u8; 8 * 4];
    let view = TensorView::new(Dtype::F64, vec![4], &bytes).unwrap();
    std::fs::write(
        &path,
        safetensors::serialize([("stop_head.bias", view)], None).unwrap(),
    )
    .unwrap();
    let msg = LowLevelPolicy::load(&path).unwrap_err().to_string();
    assert!(
        msg.contains("stop_head.bias is F64, expected F32, F16 or BF16"),
        "{msg}"
    );

    // A truncated file.
    let whole = dir.path().join("whole.safetensors");
    good.write(&whole).unwrap();
    let bytes = std::fs::read(&whole).unwrap();
    let cut = dir.path().join("cut.safetensors");
    std::fs::write(&cut, &bytes[..bytes.len() - 100]).unwrap();
    let e = LowLevelPolicy::load(&cut).unwrap_err();
    assert!(matches!(e, WeightsError::Format { .. }), "{e}");
    assert!(
        e.to_string()
            .contains("cut.safetensors: not a complete safetensors file"),
        "{e}"
    );
}

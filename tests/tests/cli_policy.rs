//! `robovln policy verify`: weights checked against a reference sequence candle produced.

#![allow(clippy::unwrap_used)] // a test that cannot unwrap has failed

use candle_core::Device;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use robovln_policy::model::low_level::CandleLowLevel;
use robovln_policy::rt::weights::TensorFile;
use robovln_tests::robovln;

fn random(rng: &mut ChaCha8Rng, n: usize, scale: f32) -> Vec<f32> {
    (0..n).map(|_| rng.random_range(-scale..scale)).collect()
}

/// A two-layer low-level policy: RGB 24, depth 12, embedding 8, H 32.
fn weights(rng: &mut ChaCha8Rng) -> TensorFile {
    let (rgb, depth, e, h) = (24, 12, 8, 32);
    let s = 1.0 / (h as f32).sqrt();
    let mut f = TensorFile::default();
    f.insert("subgoal_embedding.weight", &[5, e], random(rng, 5 * e, 1.0));
    for k in 0..2 {
        let width = if k == 0 { rgb + depth + e } else { h };
        f.insert(
            &format!("lstm.weight_ih_l{k}"),
            &[4 * h, width],
            random(rng, 4 * h * width, s),
        );
        f.insert(
            &format!("lstm.weight_hh_l{k}"),
            &[4 * h, h],
            random(rng, 4 * h * h, s),
        );
        f.insert(
            &format!("lstm.bias_ih_l{k}"),
            &[4 * h],
            random(rng, 4 * h, s),
        );
        f.insert(
            &format!("lstm.bias_hh_l{k}"),
            &[4 * h],
            random(rng, 4 * h, s),
        );
    }
    f.insert(
        "action_head.weight",
        &[2, h + 2],
        random(rng, 2 * (h + 2), s),
    );
    f.insert("action_head.bias", &[2], random(rng, 2, s));
    f.insert("stop_head.weight", &[1, h + 2], random(rng, h + 2, s));
    f.insert("stop_head.bias", &[1], random(rng, 1, s));
    for (k, v) in [
        ("profile", "test"),
        ("v_max", "1"),
        ("w_max", "1"),
        ("rgb_features", "24"),
        ("depth_features", "12"),
    ] {
        f.metadata.insert(k.into(), v.into());
    }
    f
}

/// What candle computes for a random sequence of `t` steps from the weights.
fn reference(w: &TensorFile, rng: &mut ChaCha8Rng, t: usize) -> TensorFile {
    let candle = CandleLowLevel::from_tensors(w, &Device::Cpu).unwrap();
    let mut state = candle.zero_state().unwrap();
    let (rgb, depth) = (random(rng, t * 24, 1.0), random(rng, t * 12, 1.0));
    let subgoals: Vec<i64> = (0..t).map(|_| rng.random_range(0..5)).collect();
    let prev = random(rng, t * 2, 1.0);
    let (mut actions, mut stops) = (Vec::new(), Vec::new());
    for i in 0..t {
        let out = candle
            .step(
                &mut state,
                &rgb[i * 24..(i + 1) * 24],
                &depth[i * 12..(i + 1) * 12],
                subgoals[i] as usize,
                [prev[2 * i], prev[2 * i + 1]],
            )
            .unwrap();
        actions.extend_from_slice(&out[..2]);
        stops.push(out[2]);
    }
    let mut r = TensorFile::default();
    r.insert("inputs_rgb", &[t, 24], rgb);
    r.insert("inputs_depth", &[t, 12], depth);
    r.insert("prev_actions", &[t, 2], prev);
    r.insert("actions", &[t, 2], actions);
    r.insert("stop_probs", &[t], stops);
    r.integers.insert("subgoals".into(), (vec![t], subgoals));
    r
}

#[test]
fn verify_passes_on_candles_outputs_and_fails_when_a_weight_moves() {
    let dir = tempfile::tempdir().unwrap();
    let p = |n: &str| dir.path().join(n).display().to_string();
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let w = weights(&mut rng);
    let r = reference(&w, &mut rng, 60);
    w.write(std::path::Path::new(&p("w.safetensors"))).unwrap();
    r.write(std::path::Path::new(&p("ref.safetensors")))
        .unwrap();

    let o = robovln(&[
        "policy",
        "verify",
        &p("w.safetensors"),
        &p("ref.safetensors"),
    ]);
    let out = String::from_utf8_lossy(&o.stdout);
    assert_eq!(
        o.status.code(),
        Some(0),
        "{out}{}",
        String::from_utf8_lossy(&o.stderr)
    );
    assert!(
        out.starts_with("max abs error ") && out.contains("over 60 steps"),
        "{out}"
    );

    let mut moved = w.clone();
    moved.tensors.get_mut("lstm.weight_hh_l1").unwrap().values[17] += 0.05;
    moved
        .write(std::path::Path::new(&p("moved.safetensors")))
        .unwrap();
    let o = robovln(&[
        "policy",
        "verify",
        &p("moved.safetensors"),
        &p("ref.safetensors"),
    ]);
    assert_eq!(
        o.status.code(),
        Some(1),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    assert!(String::from_utf8_lossy(&o.stderr).contains("above 1e-5"));
}

#[test]
fn verify_names_the_tensor_at_fault() {
    let dir = tempfile::tempdir().unwrap();
    let p = |n: &str| dir.path().join(n).display().to_string();
    let mut rng = ChaCha8Rng::seed_from_u64(4);
    let mut w = weights(&mut rng);
    let r = reference(&w, &mut rng, 5);
    r.write(std::path::Path::new(&p("ref.safetensors")))
        .unwrap();
    w.tensors.remove("lstm.bias_hh_l1");
    w.write(std::path::Path::new(&p("w.safetensors"))).unwrap();
    let o = robovln(&[
        "policy",
        "verify",
        &p("w.safetensors"),
        &p("ref.safetensors"),
    ]);
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("w.safetensors: tensor lstm.bias_hh_l1 is missing"),
        "{err}"
    );
}

#[test]
fn bench_policy_reports_both_profiles_against_candle() {
    let o = robovln(&["bench", "policy", "--json", "--steps", "50"]);
    assert_eq!(
        o.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let profiles = v["profiles"].as_array().unwrap();
    let names: Vec<_> = profiles
        .iter()
        .map(|p| p["profile"].as_str().unwrap())
        .collect();
    assert_eq!(names, ["small", "paper"]);
    assert_eq!(
        (
            profiles[0]["hidden"].as_u64(),
            profiles[1]["hidden"].as_u64()
        ),
        (Some(256), Some(512))
    );
    for p in profiles {
        assert_eq!(p["compared_with"], "candle", "{p}");
        assert!(p["speedup_vs_candle_p50"].as_f64().unwrap() > 0.0, "{p}");
        for key in ["rt", "candle", "naive", "rt_half_precision"] {
            assert!(
                p[key]["p50_us"].as_f64().unwrap() > 0.0
                    && p[key]["p99_us"].as_f64().unwrap() >= p[key]["p50_us"].as_f64().unwrap(),
                "{key}: {p}"
            );
        }
        // rt and candle compute the same function.
        assert!(p["max_output_difference"].as_f64().unwrap() < 1e-5, "{p}");
        assert!(
            p["half_precision_max_error_vs_f32"].as_f64().unwrap() < 1e-2,
            "{p}"
        );
    }
}

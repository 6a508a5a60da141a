//! One low-level policy step at batch 1 on one thread: `policy::rt` against candle (same
//! weights, same inputs) and against a naive loop, with the largest output difference.

use std::time::Instant;

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use robovln_policy::rt::low_level::{LowLevelPolicy, SUBGOALS};
use robovln_policy::rt::weights::TensorFile;

use super::Percentiles;

/// A profile's sizes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Profile {
    /// Name.
    pub name: &'static str,
    /// F_rgb, F_depth, E, H.
    pub rgb: usize,
    pub depth: usize,
    pub embedding: usize,
    pub hidden: usize,
}

/// The two profiles of `DESIGN.md` §4: small (LSTM 256) and the paper's (RGB 256 + depth 128 +
/// embedding 32, LSTM 512).
pub const PROFILES: [Profile; 2] = [
    Profile {
        name: "small",
        rgb: 128,
        depth: 64,
        embedding: 32,
        hidden: 256,
    },
    Profile {
        name: "paper",
        rgb: 256,
        depth: 128,
        embedding: 32,
        hidden: 512,
    },
];

/// What one profile measured.
#[derive(Debug, Clone)]
pub struct PolicyReport {
    /// The profile.
    pub profile: Profile,
    /// f32 weights touched per step [bytes].
    pub weight_bytes: usize,
    /// `policy::rt`.
    pub rt: Percentiles,
    /// `policy::rt` with the LSTM's matrices in half precision.
    pub rt_half: Percentiles,
    /// Largest |Δ| of any output between the half and the f32 rt.
    pub half_error: f32,
    /// candle 0.11 on the CPU, when built with the `model` feature.
    pub candle: Option<Percentiles>,
    /// A plain scalar loop over the unfused PyTorch tensors.
    pub naive: Percentiles,
    /// Largest |Δ| of any output between rt and candle (or the naive loop without candle).
    pub max_difference: f32,
}

/// Random weights of a profile with a fixed seed, in PyTorch's names and layout.
pub fn weights(p: &Profile) -> TensorFile {
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let mut random = |n: usize, scale: f32| -> Vec<f32> {
        (0..n).map(|_| rng.random_range(-scale..scale)).collect()
    };
    let (h, inputs) = (p.hidden, p.rgb + p.depth + p.embedding);
    let s = 1.0 / (h as f32).sqrt();
    let mut f = TensorFile::default();
    f.insert(
        "subgoal_embedding.weight",
        &[SUBGOALS, p.embedding],
        random(SUBGOALS * p.embedding, 1.0),
    );
    f.insert(
        "lstm.weight_ih_l0",
        &[4 * h, inputs],
        random(4 * h * inputs, s),
    );
    f.insert("lstm.weight_hh_l0", &[4 * h, h], random(4 * h * h, s));
    f.insert("lstm.bias_ih_l0", &[4 * h], random(4 * h, s));
    f.insert("lstm.bias_hh_l0", &[4 * h], random(4 * h, s));
    f.insert("action_head.weight", &[2, h + 2], random(2 * (h + 2), s));
    f.insert("action_head.bias", &[2], random(2, s));
    f.insert("stop_head.weight", &[1, h + 2], random(h + 2, s));
    f.insert("stop_head.bias", &[1], random(1, s));
    for (k, v) in [
        ("profile", p.name.to_string()),
        ("v_max", "1".into()),
        ("w_max", "1".into()),
        ("rgb_features", p.rgb.to_string()),
        ("depth_features", p.depth.to_string()),
    ] {
        f.metadata.insert(k.into(), v);
    }
    f
}

/// Inputs of one step: features, sub-goal, previous command.
struct Inputs {
    rgb: Vec<Vec<f32>>,
    depth: Vec<Vec<f32>>,
    subgoal: Vec<usize>,
    previous: Vec<[f32; 2]>,
}

fn inputs(p: &Profile, steps: usize) -> Inputs {
    let mut rng = ChaCha8Rng::seed_from_u64(2);
    let mut vec = |n: usize| -> Vec<f32> { (0..n).map(|_| rng.random_range(-1.0..1.0)).collect() };
    let rgb = (0..steps).map(|_| vec(p.rgb)).collect();
    let depth = (0..steps).map(|_| vec(p.depth)).collect();
    let previous = (0..steps)
        .map(|_| {
            let v = vec(2);
            [v[0], v[1]]
        })
        .collect();
    let subgoal = (0..steps).map(|i| i % SUBGOALS).collect();
    Inputs {
        rgb,
        depth,
        subgoal,
        previous,
    }
}

fn timed(steps: usize, mut step: impl FnMut(usize) -> [f32; 3]) -> (Percentiles, Vec<[f32; 3]>) {
    for i in 0..steps.min(50) {
        std::hint::black_box(step(i));
    }
    let (mut us, mut outs) = (Vec::with_capacity(steps), Vec::with_capacity(steps));
    for i in 0..steps {
        let t = Instant::now();
        let out = std::hint::black_box(step(i));
        us.push(t.elapsed().as_secs_f64() * 1e6);
        outs.push(out);
    }
    let p = Percentiles::of(&mut us).unwrap_or(Percentiles {
        p50: 0.0,
        p99: 0.0,
        max: 0.0,
        count: 0,
    });
    (p, outs)
}

fn max_difference(a: &[[f32; 3]], b: &[[f32; 3]]) -> f32 {
    a.iter()
        .zip(b)
        .flat_map(|(x, y)| (0..3).map(move |k| (x[k] - y[k]).abs()))
        .fold(0.0, f32::max)
}

/// Times an rt policy from a zero state over the inputs.
fn time_rt(policy: &LowLevelPolicy, steps: usize, x: &Inputs) -> (Percentiles, Vec<[f32; 3]>) {
    let mut state = policy.zero_state();
    timed(steps, |i| {
        if i == 0 {
            state.reset();
        }
        policy
            .step(
                &mut state,
                &x.rgb[i],
                &x.depth[i],
                x.subgoal[i],
                x.previous[i],
            )
            .map(|o| [o.linear, o.angular, o.stop_prob])
            .unwrap_or([f32::NAN; 3])
    })
}

/// Measures `steps` steps of one profile, each implementation from a zero state on the same
/// inputs (so their outputs are comparable step by step).
pub fn measure(p: &Profile, steps: usize) -> Result<PolicyReport, String> {
    let file = weights(p);
    let policy = LowLevelPolicy::from_tensors(&file).map_err(|e| e.to_string())?;
    let x = inputs(p, steps);

    let (rt, rt_out) = time_rt(&policy, steps, &x);
    let (rt_half, half_out) = time_rt(&policy.to_half_precision(), steps, &x);

    let naive_policy = Naive::new(&file, p);
    let (mut h, mut c) = (vec![0.0; p.hidden], vec![0.0; p.hidden]);
    let (naive, naive_out) = timed(steps, |i| {
        if i == 0 {
            h.fill(0.0);
            c.fill(0.0);
        }
        naive_policy.step(
            &mut h,
            &mut c,
            &x.rgb[i],
            &x.depth[i],
            x.subgoal[i],
            x.previous[i],
        )
    });

    #[cfg(feature = "model")]
    let (candle, max_diff) = {
        use robovln_policy::model::low_level::CandleLowLevel;
        let device = candle_core::Device::Cpu;
        let model = CandleLowLevel::from_tensors(&file, &device).map_err(|e| e.to_string())?;
        let mut cs = model.zero_state().map_err(|e| e.to_string())?;
        let zero = model.zero_state().map_err(|e| e.to_string())?;
        let (candle, candle_out) = timed(steps, |i| {
            if i == 0 {
                cs.clone_from(&zero);
            }
            model
                .step(&mut cs, &x.rgb[i], &x.depth[i], x.subgoal[i], x.previous[i])
                .unwrap_or([f32::NAN; 3])
        });
        (Some(candle), max_difference(&rt_out, &candle_out))
    };
    #[cfg(not(feature = "model"))]
    let (candle, max_diff) = (None, max_difference(&rt_out, &naive_out));
    let _ = &naive_out;

    let inputs_0 = p.rgb + p.depth + p.embedding;
    Ok(PolicyReport {
        profile: *p,
        weight_bytes: 4 * (4 * p.hidden * (inputs_0 + p.hidden) + 3 * (p.hidden + 2)),
        rt,
        rt_half,
        half_error: max_difference(&rt_out, &half_out),
        candle,
        naive,
        max_difference: max_diff,
    })
}

/// The baseline: PyTorch's equations as plain loops over the unfused tensors.
struct Naive {
    embedding: Vec<f32>,
    w_ih: Vec<f32>,
    w_hh: Vec<f32>,
    b_ih: Vec<f32>,
    b_hh: Vec<f32>,
    action_w: Vec<f32>,
    action_b: Vec<f32>,
    stop_w: Vec<f32>,
    stop_b: Vec<f32>,
    p: Profile,
}

impl Naive {
    fn new(f: &TensorFile, p: &Profile) -> Self {
        let t = |n: &str| {
            f.tensors
                .get(n)
                .map(|t| t.values.clone())
                .unwrap_or_default()
        };
        Self {
            embedding: t("subgoal_embedding.weight"),
            w_ih: t("lstm.weight_ih_l0"),
            w_hh: t("lstm.weight_hh_l0"),
            b_ih: t("lstm.bias_ih_l0"),
            b_hh: t("lstm.bias_hh_l0"),
            action_w: t("action_head.weight"),
            action_b: t("action_head.bias"),
            stop_w: t("stop_head.weight"),
            stop_b: t("stop_head.bias"),
            p: *p,
        }
    }

    // Index loops on purpose: this is the plain implementation the kernels are measured against.
    #[allow(clippy::needless_range_loop)]
    fn step(
        &self,
        h: &mut [f32],
        c: &mut [f32],
        rgb: &[f32],
        depth: &[f32],
        subgoal: usize,
        prev: [f32; 2],
    ) -> [f32; 3] {
        let (hd, e) = (self.p.hidden, self.p.embedding);
        let x: Vec<f32> = rgb
            .iter()
            .chain(depth)
            .chain(&self.embedding[subgoal * e..(subgoal + 1) * e])
            .copied()
            .collect();
        let n = x.len();
        let mut g = vec![0.0f32; 4 * hd];
        for r in 0..4 * hd {
            let mut acc = self.b_ih[r] + self.b_hh[r];
            for j in 0..n {
                acc += self.w_ih[r * n + j] * x[j];
            }
            for j in 0..hd {
                acc += self.w_hh[r * hd + j] * h[j];
            }
            g[r] = acc;
        }
        let sig = |v: f32| 1.0 / (1.0 + (-v).exp());
        for j in 0..hd {
            c[j] = sig(g[hd + j]) * c[j] + sig(g[j]) * g[2 * hd + j].tanh();
            h[j] = sig(g[3 * hd + j]) * c[j].tanh();
        }
        let head_in: Vec<f32> = h.iter().copied().chain(prev).collect();
        let dense = |w: &[f32], b: f32, row: usize| {
            b + (0..hd + 2)
                .map(|j| w[row * (hd + 2) + j] * head_in[j])
                .sum::<f32>()
        };
        [
            dense(&self.action_w, self.action_b[0], 0).tanh(),
            dense(&self.action_w, self.action_b[1], 1).tanh(),
            sig(dense(&self.stop_w, self.stop_b[0], 0)),
        ]
    }
}

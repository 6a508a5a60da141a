//! A stacked LSTM with PyTorch's equations and gate order (i, f, g, o):
//!
//! ```text
//! gates = W_ih·x + b_ih + W_hh·h + b_hh        (4H: i, f, g, o)
//! c' = σ(f)·c + σ(i)·tanh(g)        h' = σ(o)·tanh(c')
//! ```
//!
//! Each layer's two matrices are fused into one row-major `4H × (IN + H)` matrix over the
//! concatenated `[x, h]`, and the two biases into one, so a layer is one contiguous
//! matrix-vector product.

use super::kernels::{half_value, matvec_bias, matvec_bias_half, sigmoid, tanh, to_half};

/// One layer's PyTorch tensors, row-major: `weight_ih [4H, IN]`, `weight_hh [4H, H]`,
/// `bias_ih [4H]`, `bias_hh [4H]`.
#[derive(Debug, Clone, Copy)]
pub struct PytorchLayer<'a> {
    /// `weight_ih_l{k}`.
    pub weight_ih: &'a [f32],
    /// `weight_hh_l{k}`.
    pub weight_hh: &'a [f32],
    /// `bias_ih_l{k}`.
    pub bias_ih: &'a [f32],
    /// `bias_hh_l{k}`.
    pub bias_hh: &'a [f32],
}

/// A fused matrix in the precision it is stored in.
#[derive(Debug, Clone, PartialEq)]
enum Fused {
    F32(Vec<f32>),
    /// bfloat16 in the layout of [`to_half`]; products accumulate in f32.
    Half(Vec<u16>),
}

impl Fused {
    /// The value at `(row, col)` of a matrix of `cols` columns.
    fn value(&self, cols: usize, row: usize, col: usize) -> f32 {
        match self {
            Self::F32(v) => v[row * cols + col],
            Self::Half(v) => half_value(v, cols, row, col),
        }
    }
}

#[derive(Debug, Clone, PartialEq)]
struct Layer {
    inputs: usize,
    /// `4H × (inputs + H)`, each row `[w_ih row | w_hh row]`.
    fused: Fused,
    /// `b_ih + b_hh`.
    bias: Vec<f32>,
}

/// The static weights of a stacked LSTM.
#[derive(Debug, Clone, PartialEq)]
pub struct Lstm {
    hidden: usize,
    layers: Vec<Layer>,
}

/// Why PyTorch tensors do not make an LSTM: which layer and tensor, and the sizes.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("layer {layer}: {tensor} has {found} values, expected {expected}")]
pub struct LstmShapeError {
    /// Layer index.
    pub layer: usize,
    /// The tensor, as PyTorch names it without the layer suffix.
    pub tensor: &'static str,
    /// Values found.
    pub found: usize,
    /// Values the other tensors imply.
    pub expected: usize,
}

impl Lstm {
    /// Fuses PyTorch's per-layer tensors; layer 0 reads `inputs` values, later layers `hidden`.
    pub fn from_pytorch(
        inputs: usize,
        hidden: usize,
        layers: &[PytorchLayer<'_>],
    ) -> Result<Self, LstmShapeError> {
        let mut fused_layers = Vec::with_capacity(layers.len());
        for (k, l) in layers.iter().enumerate() {
            let inputs = if k == 0 { inputs } else { hidden };
            let check = |tensor, found: usize, expected| {
                if found == expected {
                    Ok(())
                } else {
                    Err(LstmShapeError {
                        layer: k,
                        tensor,
                        found,
                        expected,
                    })
                }
            };
            check("weight_ih", l.weight_ih.len(), 4 * hidden * inputs)?;
            check("weight_hh", l.weight_hh.len(), 4 * hidden * hidden)?;
            check("bias_ih", l.bias_ih.len(), 4 * hidden)?;
            check("bias_hh", l.bias_hh.len(), 4 * hidden)?;
            let mut fused = Vec::with_capacity(4 * hidden * (inputs + hidden));
            for r in 0..4 * hidden {
                fused.extend_from_slice(&l.weight_ih[r * inputs..(r + 1) * inputs]);
                fused.extend_from_slice(&l.weight_hh[r * hidden..(r + 1) * hidden]);
            }
            let bias = l
                .bias_ih
                .iter()
                .zip(l.bias_hh)
                .map(|(a, b)| a + b)
                .collect();
            fused_layers.push(Layer {
                inputs,
                fused: Fused::F32(fused),
                bias,
            });
        }
        Ok(Self {
            hidden,
            layers: fused_layers,
        })
    }

    /// The same LSTM with its matrices stored in half precision (biases, state and
    /// accumulation stay f32): half the bytes a step reads.
    pub fn to_half_precision(&self) -> Self {
        let layers = self
            .layers
            .iter()
            .map(|l| Layer {
                inputs: l.inputs,
                fused: match &l.fused {
                    Fused::F32(v) => Fused::Half(to_half(v, l.inputs + self.hidden)),
                    half @ Fused::Half(_) => half.clone(),
                },
                bias: l.bias.clone(),
            })
            .collect();
        Self {
            hidden: self.hidden,
            layers,
        }
    }

    /// Whether the matrices are stored in half precision.
    pub fn is_half_precision(&self) -> bool {
        self.layers
            .iter()
            .any(|l| matches!(l.fused, Fused::Half(_)))
    }

    /// Hidden width H.
    pub fn hidden(&self) -> usize {
        self.hidden
    }

    /// Input width of layer 0.
    pub fn inputs(&self) -> usize {
        self.layers.first().map_or(0, |l| l.inputs)
    }

    /// Number of stacked layers.
    pub fn layers(&self) -> usize {
        self.layers.len()
    }

    /// Layer `k`'s PyTorch tensors, unfused: `(weight_ih, weight_hh, bias)` where the bias is
    /// `b_ih + b_hh`.
    pub fn unfused(&self, k: usize) -> (Vec<f32>, Vec<f32>, &[f32]) {
        let l = &self.layers[k];
        let cols = l.inputs + self.hidden;
        let (mut ih, mut hh) = (Vec::new(), Vec::new());
        for row in 0..4 * self.hidden {
            for col in 0..cols {
                let v = l.fused.value(cols, row, col);
                if col < l.inputs {
                    ih.push(v)
                } else {
                    hh.push(v)
                }
            }
        }
        (ih, hh, &l.bias)
    }

    /// A zero state for these weights: h = c = 0, scratch sized once.
    pub fn zero_state(&self) -> LstmState {
        let widest = self.layers.iter().map(|l| l.inputs).max().unwrap_or(0) + self.hidden;
        LstmState {
            h: vec![0.0; self.layers.len() * self.hidden],
            c: vec![0.0; self.layers.len() * self.hidden],
            xh: vec![0.0; widest],
            gates: vec![0.0; 4 * self.hidden],
        }
    }

    /// One time step on input `x` (layer 0's width); returns the top layer's new `h`.
    ///
    /// # Panics
    /// When `x` or `state` was not made for these weights.
    pub fn step<'s>(&self, state: &'s mut LstmState, x: &[f32]) -> &'s [f32] {
        let hd = self.hidden;
        assert!(
            x.len() == self.inputs() && state.gates.len() == 4 * hd,
            "Lstm::step: input or state of the wrong size"
        );
        for (k, layer) in self.layers.iter().enumerate() {
            let n = layer.inputs;
            let (below, this) = state.h.split_at_mut(k * hd);
            let h = &mut this[..hd];
            if k == 0 {
                state.xh[..n].copy_from_slice(x);
            } else {
                state.xh[..n].copy_from_slice(&below[(k - 1) * hd..]);
            }
            state.xh[n..n + hd].copy_from_slice(h);
            let xh = &state.xh[..n + hd];
            match &layer.fused {
                Fused::F32(w) => matvec_bias(w, xh, &layer.bias, &mut state.gates),
                Fused::Half(w) => matvec_bias_half(w, xh, &layer.bias, &mut state.gates),
            }
            let c = &mut state.c[k * hd..(k + 1) * hd];
            let (gi, rest) = state.gates.split_at(hd);
            let (gf, rest) = rest.split_at(hd);
            let (gg, go) = rest.split_at(hd);
            for j in 0..hd {
                let cj = sigmoid(gf[j]) * c[j] + sigmoid(gi[j]) * tanh(gg[j]);
                c[j] = cj;
                h[j] = sigmoid(go[j]) * tanh(cj);
            }
        }
        let top = (self.layers.len() - 1) * hd;
        &state.h[top..top + hd]
    }
}

/// The dynamic state of a stacked LSTM: `h` and `c` of every layer and the step's scratch.
#[derive(Debug, Clone, PartialEq)]
pub struct LstmState {
    h: Vec<f32>,
    c: Vec<f32>,
    xh: Vec<f32>,
    gates: Vec<f32>,
}

impl LstmState {
    /// Back to h = c = 0, as at an episode's start.
    pub fn reset(&mut self) {
        self.h.fill(0.0);
        self.c.fill(0.0);
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]

    use super::*;

    /// The textbook LSTM, unfused, in f64.
    fn reference_step(
        ih: &[f32],
        hh: &[f32],
        bih: &[f32],
        bhh: &[f32],
        x: &[f32],
        h: &mut [f64],
        c: &mut [f64],
    ) {
        let hd = h.len();
        let n = x.len();
        let mut g = vec![0.0f64; 4 * hd];
        for r in 0..4 * hd {
            g[r] = f64::from(bih[r]) + f64::from(bhh[r]);
            for j in 0..n {
                g[r] += f64::from(ih[r * n + j]) * f64::from(x[j]);
            }
            for j in 0..hd {
                g[r] += f64::from(hh[r * hd + j]) * h[j];
            }
        }
        let s = |v: f64| 1.0 / (1.0 + (-v).exp());
        for j in 0..hd {
            c[j] = s(g[hd + j]) * c[j] + s(g[j]) * g[2 * hd + j].tanh();
            h[j] = s(g[3 * hd + j]) * c[j].tanh();
        }
    }

    #[test]
    fn one_layer_matches_the_textbook_equations_over_many_steps() {
        let (n, hd) = (11, 9);
        let val = |i: usize, k: usize| (((i * 2654435761 + k) % 1000) as f32 / 1000.0 - 0.5) * 0.6;
        let ih: Vec<f32> = (0..4 * hd * n).map(|i| val(i, 1)).collect();
        let hh: Vec<f32> = (0..4 * hd * hd).map(|i| val(i, 2)).collect();
        let bih: Vec<f32> = (0..4 * hd).map(|i| val(i, 3)).collect();
        let bhh: Vec<f32> = (0..4 * hd).map(|i| val(i, 4)).collect();
        let lstm = Lstm::from_pytorch(
            n,
            hd,
            &[PytorchLayer {
                weight_ih: &ih,
                weight_hh: &hh,
                bias_ih: &bih,
                bias_hh: &bhh,
            }],
        )
        .unwrap();
        let mut state = lstm.zero_state();
        let (mut h, mut c) = (vec![0.0f64; hd], vec![0.0f64; hd]);
        for t in 0..50 {
            let x: Vec<f32> = (0..n).map(|j| val(t * n + j, 5) * 3.0).collect();
            let out = lstm.step(&mut state, &x).to_vec();
            reference_step(&ih, &hh, &bih, &bhh, &x, &mut h, &mut c);
            for j in 0..hd {
                assert!(
                    (f64::from(out[j]) - h[j]).abs() < 1e-5,
                    "t {t} j {j}: {} vs {}",
                    out[j],
                    h[j]
                );
            }
        }
        let (uih, uhh, _) = lstm.unfused(0);
        assert_eq!((uih, uhh), (ih, hh));
    }

    #[test]
    fn shapes_that_disagree_name_the_layer_and_tensor() {
        let z = vec![0.0; 4 * 3 * 3];
        let e = Lstm::from_pytorch(
            3,
            3,
            &[PytorchLayer {
                weight_ih: &z,
                weight_hh: &z[..30],
                bias_ih: &z[..12],
                bias_hh: &z[..12],
            }],
        )
        .unwrap_err();
        assert_eq!(
            (e.layer, e.tensor, e.found, e.expected),
            (0, "weight_hh", 30, 36)
        );
    }
}

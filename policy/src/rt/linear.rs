//! A dense layer, `y = W·x + b`, as PyTorch's `nn.Linear` stores it.

use super::kernels::matvec_bias;

/// Weights of a dense layer: `out × in`, row-major, and `out` biases.
#[derive(Debug, Clone, PartialEq)]
pub struct Linear {
    weight: Vec<f32>,
    bias: Vec<f32>,
    inputs: usize,
}

impl Linear {
    /// From PyTorch's `weight [out, in]` (row-major) and `bias [out]`; `None` when they disagree.
    pub fn new(weight: Vec<f32>, bias: Vec<f32>, inputs: usize) -> Option<Self> {
        (inputs > 0 && !bias.is_empty() && weight.len() == bias.len() * inputs).then_some(Self {
            weight,
            bias,
            inputs,
        })
    }

    /// Input width.
    pub fn inputs(&self) -> usize {
        self.inputs
    }

    /// Output width.
    pub fn outputs(&self) -> usize {
        self.bias.len()
    }

    /// `out = W·x + b`; `x` and `out` must have the layer's widths.
    pub fn forward(&self, x: &[f32], out: &mut [f32]) {
        matvec_bias(&self.weight, x, &self.bias, out);
    }

    /// The weight matrix, row-major.
    pub fn weight(&self) -> &[f32] {
        &self.weight
    }

    /// The biases.
    pub fn bias(&self) -> &[f32] {
        &self.bias
    }
}

//! Feature maps cached in half precision: what `robovln collect` stores of a frozen encoder's
//! output per step, and what the trainer reads back instead of running the encoder again.

/// `[N, C, H, W]` feature maps, row-major.
#[derive(Debug, Clone, PartialEq)]
pub struct FeatureMaps {
    pub channels: usize,
    pub height: usize,
    pub width: usize,
    pub values: Vec<half::f16>,
}

impl FeatureMaps {
    /// No maps yet, of `channels × height × width` each.
    pub fn new(channels: usize, height: usize, width: usize) -> Self {
        Self {
            channels,
            height,
            width,
            values: Vec::new(),
        }
    }

    /// Values per map.
    pub fn per_map(&self) -> usize {
        self.channels * self.height * self.width
    }

    /// Maps held.
    pub fn len(&self) -> usize {
        self.values.len().checked_div(self.per_map()).unwrap_or(0)
    }

    pub fn is_empty(&self) -> bool {
        self.values.is_empty()
    }

    /// Map `k`.
    pub fn map(&self, k: usize) -> &[half::f16] {
        let per = self.per_map();
        &self.values[k * per..(k + 1) * per]
    }

    /// The maps as an f32 tensor `[N, C, H, W]`.
    #[cfg(feature = "model")]
    pub fn tensor(&self, device: &candle_core::Device) -> candle_core::Result<candle_core::Tensor> {
        let per = self.per_map();
        if per == 0 || !self.values.len().is_multiple_of(per) {
            return Err(candle_core::Error::Msg(format!(
                "{} feature values are not whole {}×{}×{} maps",
                self.values.len(),
                self.channels,
                self.height,
                self.width
            )));
        }
        let shape = (self.len(), self.channels, self.height, self.width);
        candle_core::Tensor::from_slice(&self.values, shape, device)?
            .to_dtype(candle_core::DType::F32)
    }
}

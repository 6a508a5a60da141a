//! Frozen MobileNetV2's feature maps as `robovln collect` caches them in the demos, so that
//! training reads each frame's map instead of running the network on it every epoch (at 64²
//! the network costs more than the rest of the agent's training step).

use candle_core::{DType, Device};
use robovln_policy::feature_maps::FeatureMaps;
use robovln_policy::model::encoders::FrozenRgb;
use robovln_policy::model::hcm::{RGB_ENCODER_MOBILENET, rgb_tensor};
use robovln_policy::model::pretrained::mobilenet;

use crate::demos::{CachedRgb, FrameEncoder};

/// MobileNetV2 halves the frame five times, each rounding up.
const STRIDE: u32 = 32;

/// What MobileNetV2 caches for frames resized to `input_px`².
pub fn describe(input_px: u32) -> CachedRgb {
    let side = input_px.div_ceil(STRIDE);
    CachedRgb {
        encoder: RGB_ENCODER_MOBILENET.to_owned(),
        input_px,
        channels: mobilenet::FEATURES as u32,
        height: side,
        width: side,
    }
}

/// Frozen MobileNetV2, computing the maps `robovln collect` caches.
#[derive(Debug, Clone)]
pub struct MobileNetMaps(pub FrozenRgb);

impl FrameEncoder for MobileNetMaps {
    fn cached(&self) -> CachedRgb {
        describe(self.0.input_px as u32)
    }

    fn maps(&self, rgb: &[u8], n: usize, h: usize, w: usize) -> Result<FeatureMaps, String> {
        let run = || -> candle_core::Result<FeatureMaps> {
            let frames = rgb_tensor(rgb, n, h, w, &Device::Cpu)?;
            let map = self.0.net.feature_map(&frames, self.0.input_px)?;
            let (_, channels, height, width) = map.dims4()?;
            Ok(FeatureMaps {
                channels,
                height,
                width,
                values: map.to_dtype(DType::F16)?.flatten_all()?.to_vec1()?,
            })
        };
        run().map_err(|e| e.to_string())
    }
}

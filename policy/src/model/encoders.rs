//! The small visual encoders of the `small` profile: a CNN each for RGB and depth, from a
//! 64² frame to a 4×4 grid of features (for the high level's cross-attention) and a global
//! feature vector (for the low level).
//!
//! The frame is averaged down to 32² before the first convolution. On 64² the CNN cost 6 ms
//! per frame to train on two cores (candle's CPU convolution backward is about 6× its
//! forward), which put one epoch of the default benchmark at three hours; at 32² it costs
//! 0.9 ms, and a 4×4 grid cannot use the detail it loses.
//!
//! With `agent.rgb_encoder = "mobilenet_v2"` the RGB encoder is frozen MobileNetV2 instead
//! (see [`RgbEncoder`]); depth keeps its CNN. With `agent.text_encoder = "minilm"` the high
//! level reads the instruction through frozen MiniLM (see [`Frozen`]).

use std::sync::Arc;

use candle_core::{Module, Result, Tensor};
use candle_nn::{Conv2d, Conv2dConfig, Linear, VarBuilder, conv2d, linear};

use super::pretrained::minilm::MiniLm;
use super::pretrained::mobilenet::{self, MobileNetV2};

/// The side of the frames the small encoders take [px].
pub const FRAME_PX: usize = 64;
/// Channels of the grid cells.
pub const GRID_CHANNELS: usize = 32;
/// Cells per side of the grid.
pub const GRID_SIDE: usize = 4;

/// One modality's CNN.
#[derive(Debug, Clone)]
pub struct SmallCnn {
    convs: [Conv2d; 3],
    global: Linear,
}

/// What a CNN gives for a batch of frames.
#[derive(Debug, Clone)]
pub struct Encoded {
    /// `[N, GRID_CHANNELS, GRID_SIDE, GRID_SIDE]`.
    pub grid: Tensor,
    /// `[N, features]`.
    pub global: Tensor,
}

impl SmallCnn {
    /// A CNN over `channels`-channel 64² frames giving `features` global features.
    pub fn new(channels: usize, features: usize, vb: VarBuilder<'_>) -> Result<Self> {
        let cfg = |padding| Conv2dConfig {
            padding,
            stride: 2,
            ..Default::default()
        };
        Ok(Self {
            convs: [
                conv2d(channels, 16, 5, cfg(2), vb.pp("conv0"))?,
                conv2d(16, 32, 3, cfg(1), vb.pp("conv1"))?,
                conv2d(32, GRID_CHANNELS, 3, cfg(1), vb.pp("conv2"))?,
            ],
            global: linear(
                GRID_CHANNELS * GRID_SIDE * GRID_SIDE,
                features,
                vb.pp("global"),
            )?,
        })
    }

    /// Encodes `[N, channels, 64, 64]` frames.
    pub fn forward(&self, frames: &Tensor) -> Result<Encoded> {
        let mut x = frames.avg_pool2d(2)?;
        for c in &self.convs {
            x = c.forward(&x)?.relu()?;
        }
        // 32 → 16 → 8 → the 4×4 grid.
        let grid = x;
        let global = self.global.forward(&grid.flatten_from(1)?)?.relu()?;
        Ok(Encoded { grid, global })
    }
}

/// The frozen pretrained encoders an agent may take, loaded once and shared: MobileNetV2 for
/// RGB and MiniLM for the instruction. Neither is trained, and neither is in the agent's
/// weights files, which record only that they were used.
#[derive(Debug, Clone, Default)]
pub struct Frozen {
    pub rgb: Option<FrozenRgb>,
    pub text: Option<Arc<MiniLm>>,
}

/// Frozen MobileNetV2 as the RGB encoder, with the side it takes frames at.
#[derive(Debug, Clone)]
pub struct FrozenRgb {
    pub net: Arc<MobileNetV2>,
    pub input_px: usize,
}

/// The RGB encoder: the small CNN, trained with the agent; or frozen MobileNetV2, whose
/// pooled grid (1280 channels a cell) the cross-attention reads and whose global mean a
/// learned layer projects to the features the low level takes.
#[derive(Debug, Clone)]
pub enum RgbEncoder {
    Cnn(SmallCnn),
    Frozen { net: FrozenRgb, global: Linear },
}

impl RgbEncoder {
    /// Encodes `[N, 3, 64, 64]` frames in [0, 1].
    pub fn forward(&self, frames: &Tensor) -> Result<Encoded> {
        match self {
            Self::Cnn(cnn) => cnn.forward(frames),
            Self::Frozen { net, global } => {
                let f = net.net.encode_frames(frames, net.input_px, GRID_SIDE)?;
                Ok(Encoded {
                    grid: f.grid.detach(),
                    global: global.forward(&f.global.detach())?.relu()?,
                })
            }
        }
    }

    /// Encodes frames whose frozen MobileNetV2 feature maps `[N, 1280, h, w]` were cached at
    /// collection (see [`mobilenet::MobileNetV2::feature_map`]), as [`Self::forward`] would
    /// from the frames; the small CNN has no such maps and refuses them.
    pub fn forward_map(&self, map: &Tensor) -> Result<Encoded> {
        match self {
            Self::Cnn(_) => Err(candle_core::Error::Msg(
                "cached MobileNetV2 feature maps given to an agent whose RGB encoder is the \
                 small CNN"
                    .into(),
            )),
            Self::Frozen { global, .. } => {
                let f = mobilenet::MobileNetFeatures::from_map(&map.detach(), GRID_SIDE)?;
                Ok(Encoded {
                    grid: f.grid,
                    global: global.forward(&f.global)?.relu()?,
                })
            }
        }
    }

    /// Channels of its grid's cells.
    pub fn cell_channels(pretrained: bool) -> usize {
        if pretrained {
            mobilenet::FEATURES
        } else {
            GRID_CHANNELS
        }
    }
}

/// RGB and depth encoders.
#[derive(Debug, Clone)]
pub struct VisualEncoder {
    pub rgb: RgbEncoder,
    pub depth: SmallCnn,
}

impl VisualEncoder {
    /// Encoders giving `rgb_features` and `depth_features` global features; RGB through
    /// `frozen` when given, else through a small CNN. The parameters are `rgb_encoder.*` and
    /// `depth_encoder.*` (frozen MobileNetV2's own are not among them).
    pub fn new(
        rgb_features: usize,
        depth_features: usize,
        frozen: Option<&FrozenRgb>,
        vb: VarBuilder<'_>,
    ) -> Result<Self> {
        let rgb = match frozen {
            None => RgbEncoder::Cnn(SmallCnn::new(3, rgb_features, vb.pp("rgb_encoder"))?),
            Some(net) => RgbEncoder::Frozen {
                net: net.clone(),
                global: linear(
                    mobilenet::FEATURES,
                    rgb_features,
                    vb.pp("rgb_encoder").pp("global"),
                )?,
            },
        };
        Ok(Self {
            rgb,
            depth: SmallCnn::new(1, depth_features, vb.pp("depth_encoder"))?,
        })
    }
}

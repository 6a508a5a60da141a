use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

use crate::capacity::{SENSOR_MAX_HEIGHT, SENSOR_MAX_WIDTH};
use crate::validate::{Rule, ensure, non_negative, within_int};

/// The RGB-D camera: a pinhole model and the renderer that produces its frames.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(default, deny_unknown_fields)]
pub struct SensorConfig {
    /// Image width, at most the message capacity of 256 [px].
    pub width: u32,
    /// Image height, at most the message capacity of 256 [px].
    pub height: u32,
    /// Horizontal field of view [deg].
    pub hfov_deg: f64,
    /// Depth below this reads as this value [m].
    pub depth_min_m: f64,
    /// Depth beyond this, and rays that hit nothing, read as this value [m].
    pub depth_max_m: f64,
    /// Which renderer draws the frames: `auto` (wgpu when an adapter exists, else the CPU ray
    /// caster), `cpu` or `wgpu` [choice].
    pub renderer: Renderer,
    /// Graphics API for the wgpu renderer; the `WGPU_BACKEND` environment variable overrides it
    /// [choice].
    pub wgpu_backend: WgpuBackend,
    /// Threads the CPU ray caster spreads a frame's rays over; 0 uses `run.threads` [threads].
    pub threads: u32,
}

/// The renderer choice.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum Renderer {
    /// wgpu when an adapter is found, otherwise the CPU ray caster.
    Auto,
    /// The CPU ray caster over the scene's BVH.
    Cpu,
    /// The wgpu rasteriser; an error when no adapter exists.
    Wgpu,
}

/// The graphics API wgpu may use.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum WgpuBackend {
    /// Let wgpu pick (Vulkan, then GL).
    Auto,
    /// Vulkan only (a GPU driver, or Mesa's lavapipe on a CPU).
    Vulkan,
    /// OpenGL / GLES only (a GPU driver, or Mesa's llvmpipe on a CPU).
    Gl,
}

impl Default for SensorConfig {
    fn default() -> Self {
        Self {
            width: 64,
            height: 64,
            hfov_deg: 90.0,
            depth_min_m: 0.0,
            depth_max_m: 10.0,
            renderer: Renderer::Auto,
            wgpu_backend: WgpuBackend::Auto,
            threads: 0,
        }
    }
}

impl SensorConfig {
    pub(crate) fn validate(&self) -> Rule {
        within_int("sensor.width", self.width, 1, SENSOR_MAX_WIDTH)?;
        within_int("sensor.height", self.height, 1, SENSOR_MAX_HEIGHT)?;
        ensure(
            self.hfov_deg.is_finite() && self.hfov_deg > 0.0 && self.hfov_deg < 180.0,
            "sensor.hfov_deg",
            self.hfov_deg,
            "must be greater than 0 and less than 180",
        )?;
        non_negative("sensor.depth_min_m", self.depth_min_m)?;
        ensure(
            self.depth_max_m.is_finite() && self.depth_max_m > self.depth_min_m,
            "sensor.depth_max_m",
            self.depth_max_m,
            format_args!(
                "must be finite and greater than sensor.depth_min_m ({})",
                self.depth_min_m
            ),
        )
    }
}

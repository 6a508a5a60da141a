use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

use crate::validate::{Rule, ensure, positive};

/// The robot body, its camera mount and its velocity limits. Defaults are the reference code's
/// cylinder robot.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(default, deny_unknown_fields)]
pub struct RobotConfig {
    /// Radius of the cylindrical body [m].
    pub radius_m: f64,
    /// Height of the body [m].
    pub height_m: f64,
    /// Height of the camera's optical centre above the floor [m].
    pub camera_height_m: f64,
    /// Largest linear speed, forward or back [m/s].
    pub max_linear_mps: f64,
    /// Largest angular speed, either way [rad/s].
    pub max_angular_radps: f64,
}

impl Default for RobotConfig {
    fn default() -> Self {
        Self {
            radius_m: 0.1,
            height_m: 1.5,
            camera_height_m: 1.25,
            max_linear_mps: 1.0,
            max_angular_radps: 1.0,
        }
    }
}

impl RobotConfig {
    pub(crate) fn validate(&self) -> Rule {
        positive("robot.radius_m", self.radius_m)?;
        positive("robot.height_m", self.height_m)?;
        positive("robot.camera_height_m", self.camera_height_m)?;
        ensure(
            self.camera_height_m <= self.height_m,
            "robot.camera_height_m",
            self.camera_height_m,
            format_args!("must not exceed robot.height_m ({})", self.height_m),
        )?;
        positive("robot.max_linear_mps", self.max_linear_mps)?;
        positive("robot.max_angular_radps", self.max_angular_radps)
    }
}

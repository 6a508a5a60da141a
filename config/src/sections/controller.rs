use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

use crate::validate::{Rule, ensure, positive, within};

/// The feedback controller (the reference code's carrot follower) and the safety stage every
/// command passes through.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(default, deny_unknown_fields)]
pub struct ControllerConfig {
    /// The carrot advances along the reference path while the robot is within this distance of
    /// it [m].
    pub carrot_reach_m: f64,
    /// Each advance of the carrot, as a share of the path's length [fraction].
    pub carrot_step: f64,
    /// Heading errors above `steer_saturation × robot.max_angular_radps × dt` steer at full
    /// angular speed [factor].
    pub steer_saturation: f64,
    /// Below saturation the angular command is this gain times the heading error [1/s].
    pub steer_gain: f64,
    /// Heading errors under this let the speed rise toward the limit; larger ones halve it [rad].
    pub slow_heading_rad: f64,
    /// Share of the gap to the speed limit closed on each tick [fraction].
    pub speed_smoothing: f64,
    /// Past this share of the path's progress the controller brakes to a stop [fraction].
    pub brake_progress: f64,
    /// The safety stage bounds the change of linear speed to this [m/s²].
    pub max_linear_accel_mps2: f64,
    /// The safety stage bounds the change of angular speed to this [rad/s²].
    pub max_angular_accel_radps2: f64,
    /// A learned policy's stop output above this ends the episode [probability].
    pub stop_threshold: f64,
}

impl Default for ControllerConfig {
    fn default() -> Self {
        Self {
            carrot_reach_m: 0.4,
            carrot_step: 0.01,
            steer_saturation: 10.0,
            steer_gain: 0.5,
            slow_heading_rad: 0.5,
            speed_smoothing: 0.1,
            brake_progress: 0.985,
            max_linear_accel_mps2: 3.0,
            max_angular_accel_radps2: 30.0,
            stop_threshold: 0.5,
        }
    }
}

impl ControllerConfig {
    pub(crate) fn validate(&self) -> Rule {
        positive("controller.carrot_reach_m", self.carrot_reach_m)?;
        ensure(
            self.carrot_step.is_finite() && self.carrot_step > 0.0 && self.carrot_step <= 1.0,
            "controller.carrot_step",
            self.carrot_step,
            "must be greater than 0 and at most 1",
        )?;
        positive("controller.steer_saturation", self.steer_saturation)?;
        positive("controller.steer_gain", self.steer_gain)?;
        positive("controller.slow_heading_rad", self.slow_heading_rad)?;
        within("controller.speed_smoothing", self.speed_smoothing, 0.0, 1.0)?;
        within("controller.brake_progress", self.brake_progress, 0.0, 1.0)?;
        positive(
            "controller.max_linear_accel_mps2",
            self.max_linear_accel_mps2,
        )?;
        positive(
            "controller.max_angular_accel_radps2",
            self.max_angular_accel_radps2,
        )?;
        within("controller.stop_threshold", self.stop_threshold, 0.0, 1.0)
    }
}

use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

use crate::validate::{Rule, positive, within_int};

/// Episode length and the metrics' thresholds.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(default, deny_unknown_fields)]
pub struct EvalConfig {
    /// An episode ends after this many control steps [steps].
    pub max_steps: u32,
    /// Success when the final geodesic distance to the goal is under this (SR, SPL) [m].
    pub success_distance_m: f64,
    /// Distance scale of nDTW, `exp(-DTW / (|R| × this))` [m].
    pub ndtw_distance_m: f64,
}

impl Default for EvalConfig {
    fn default() -> Self {
        Self {
            max_steps: 1000,
            success_distance_m: 3.0,
            ndtw_distance_m: 3.0,
        }
    }
}

impl EvalConfig {
    pub(crate) fn validate(&self) -> Rule {
        within_int("eval.max_steps", self.max_steps, 1, 1_000_000)?;
        positive("eval.success_distance_m", self.success_distance_m)?;
        positive("eval.ndtw_distance_m", self.ndtw_distance_m)
    }
}

//! Checking a policy against a reference sequence another implementation (PyTorch, candle)
//! produced from the same weights: the way a user makes sure weights trained elsewhere behave
//! the same here.
//!
//! A reference file is safetensors with `inputs_rgb [T, F_rgb]`, `inputs_depth [T, F_depth]`,
//! `subgoals [T]` (int64), `prev_actions [T, 2]`, and the expected `actions [T, 2]` and
//! `stop_probs [T]`, from a zero initial state.

use super::low_level::{LowLevelPolicy, SUBGOALS};
use super::weights::{TensorFile, WeightsError};

/// What a check found.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ReferenceCheck {
    /// Steps compared.
    pub steps: usize,
    /// Largest |Δ| over both action components [m/s or rad/s].
    pub max_action_error: f32,
    /// Largest |Δ| of the stop probability.
    pub max_stop_error: f32,
}

impl ReferenceCheck {
    /// The larger of the two.
    pub fn max_error(&self) -> f32 {
        self.max_action_error.max(self.max_stop_error)
    }
}

/// Runs the reference's inputs through `policy` from a zero state and compares.
pub fn check(
    policy: &LowLevelPolicy,
    reference: &TensorFile,
) -> Result<ReferenceCheck, WeightsError> {
    let s = policy.spec();
    let [steps, _] = reference.matrix_shape("inputs_rgb")?;
    let rgb = reference.get_shaped("inputs_rgb", &[steps, s.rgb_features])?;
    let depth = reference.get_shaped("inputs_depth", &[steps, s.depth_inputs()])?;
    let prev = reference.get_shaped("prev_actions", &[steps, 2])?;
    let actions = reference.get_shaped("actions", &[steps, 2])?;
    let stops = reference.get_shaped("stop_probs", &[steps])?;
    let (shape, subgoals) =
        reference
            .integers
            .get("subgoals")
            .ok_or_else(|| WeightsError::Missing {
                path: reference.path.clone(),
                name: "subgoals (int64)".into(),
            })?;
    if shape[..] != [steps] {
        return Err(WeightsError::Shape {
            path: reference.path.clone(),
            name: "subgoals".into(),
            found: shape.clone(),
            expected: format!("[{steps}]"),
        });
    }
    let mut state = policy.zero_state();
    let mut result = ReferenceCheck {
        steps,
        max_action_error: 0.0,
        max_stop_error: 0.0,
    };
    for (t, &goal) in subgoals.iter().enumerate() {
        let g = usize::try_from(goal)
            .ok()
            .filter(|&g| g < SUBGOALS)
            .ok_or_else(|| WeightsError::Value {
                path: reference.path.clone(),
                name: "subgoals".into(),
                message: format!("step {t} holds {goal}, expected 0 to {}", SUBGOALS - 1),
            })?;
        let out = policy
            .step(
                &mut state,
                &rgb.values[t * s.rgb_features..(t + 1) * s.rgb_features],
                &depth.values[t * s.depth_inputs()..(t + 1) * s.depth_inputs()],
                g,
                [prev.values[2 * t], prev.values[2 * t + 1]],
            )
            .map_err(|e| WeightsError::Value {
                path: reference.path.clone(),
                name: e.input.into(),
                message: e.to_string(),
            })?;
        result.max_action_error = result
            .max_action_error
            .max((out.linear - actions.values[2 * t]).abs())
            .max((out.angular - actions.values[2 * t + 1]).abs());
        result.max_stop_error = result
            .max_stop_error
            .max((out.stop_prob - stops.values[t]).abs());
    }
    Ok(result)
}

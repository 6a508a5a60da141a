//! What the controller computes each tick, apart from its inputs and outputs: the low-level
//! policy and the safety stage. `robovln replay` runs the same code on recorded inputs.

use nalgebra::Point2;
use robovln_policy::rt::controller::{
    ControlOutput, ControllerSpec, FeedbackController, PATH_CAPACITY, ReferencePath,
};
use robovln_policy::rt::safety::{Interventions, Safety, SafetyLimits};

use crate::roles::RoleError;

/// The low-level policy (the feedback controller, for the expert) and the safety stage.
#[derive(Debug)]
pub struct ControlStage {
    controller: FeedbackController,
    safety: Safety,
    path: [Point2<f64>; PATH_CAPACITY],
}

/// One tick's command.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StageOutput {
    /// Linear and angular velocity after the safety stage [m/s, rad/s].
    pub linear: f64,
    pub angular: f64,
    /// The agent stops: the episode ends.
    pub stop: bool,
    /// What the safety stage did.
    pub safety_flags: u8,
}

impl ControlStage {
    /// Built once, before the first tick.
    pub fn new(cfg: &robovln_config::Config) -> Result<Self, RoleError> {
        let origin = [Point2::new(0.0, 0.0)];
        Ok(Self {
            controller: FeedbackController::new(
                ControllerSpec::from_config(cfg),
                ReferencePath::new(&origin).map_err(|e| RoleError::Runtime(e.to_string()))?,
            ),
            safety: Safety::new(SafetyLimits::from_config(cfg)),
            path: [Point2::new(0.0, 0.0); PATH_CAPACITY],
        })
    }

    /// Starts an episode on the expert's path, without allocating.
    pub fn start_episode(&mut self, episode_id: u64, path: &[[f64; 2]]) -> Result<(), RoleError> {
        let n = path.len().min(PATH_CAPACITY);
        for (slot, p) in self.path.iter_mut().zip(&path[..n]) {
            *slot = Point2::new(p[0], p[1]);
        }
        self.controller
            .restart(&self.path[..n.max(1)])
            .map_err(|e| RoleError::BadInput(format!("episode {episode_id}: {e}")))
    }

    /// The low-level policy's command for the robot at `pose` (`[x, y, yaw]`).
    pub fn policy(&mut self, pose: [f64; 3]) -> ControlOutput {
        self.controller
            .step(&Point2::new(pose[0], pose[1]), pose[2])
    }

    /// The policy's command through the safety stage. `fresh` is false when the inputs behind
    /// it were stale: the command becomes a stop, and it declares nothing done.
    pub fn safety(&mut self, out: ControlOutput, fresh: bool) -> StageOutput {
        let safe = self.safety.filter(out.linear, out.angular, fresh);
        StageOutput {
            linear: safe.linear,
            angular: safe.angular,
            stop: fresh && out.done,
            safety_flags: safe.flags,
        }
    }

    /// Both, on fresh inputs: the command for the robot at `pose`.
    pub fn tick(&mut self, pose: [f64; 3]) -> StageOutput {
        let raw = self.policy(pose);
        self.safety(raw, true)
    }

    /// What the safety stage has done so far.
    pub fn interventions(&self) -> Interventions {
        self.safety.interventions()
    }
}

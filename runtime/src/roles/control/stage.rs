//! What the controller computes each tick, apart from its inputs and outputs: the low-level
//! policy and the safety stage. `robovln replay` runs the same code on recorded inputs.

use nalgebra::Point2;
use robovln_config::AgentKind;
use robovln_policy::rt::controller::{
    ControlOutput, ControllerSpec, FeedbackController, PATH_CAPACITY, ReferencePath,
};
use robovln_policy::rt::low_level::{LowLevelPolicy, LowLevelState};
use robovln_policy::rt::safety::{Interventions, Safety, SafetyLimits};

use super::Goal;

const STOP_PHASE: u32 = robovln_policy::rt::low_level::STOP_PHASE as u32;
use crate::msg::CommandSource;
use crate::roles::RoleError;

/// The low-level policy (the feedback controller for the expert, the learned LSTM for HCM) and
/// the safety stage.
#[derive(Debug)]
pub struct ControlStage {
    controller: FeedbackController,
    learned: Option<(LowLevelPolicy, LowLevelState)>,
    /// A flat agent: the sub-goal carries the command.
    passthrough: bool,
    /// The last command sent, which the learned low level reads [m/s, rad/s].
    previous: [f32; 2],
    /// `agent.stop_probability`, `agent.stop_phase_ticks` and `agent.earliest_stop_tick`.
    stop_probability: f32,
    stop_phase_ticks: u32,
    earliest_stop_tick: u64,
    /// Ticks in a row the high level has chosen the stop phase.
    in_stop_phase: u32,
    safety: Safety,
    path: [Point2<f64>; PATH_CAPACITY],
}

/// The learned low level of `cfg`'s agent, from its weights directory, checked against the
/// config: its profile and the feature sizes the reasoner sends.
pub fn load_low_level(cfg: &robovln_config::Config) -> Result<LowLevelPolicy, RoleError> {
    let file = cfg.agent.weights_dir.join(crate::roles::LOW_LEVEL_FILE);
    let bad = |why: String| RoleError::BadInput(format!("{}: {why}", file.display()));
    // The read error names the file already.
    let policy = LowLevelPolicy::load(&file).map_err(|e| RoleError::BadInput(e.to_string()))?;
    let spec = policy.spec();
    if let Some(why) = crate::roles::profile_mismatch(&spec.profile, cfg) {
        return Err(bad(why));
    }
    let a = &cfg.agent;
    if spec.rgb_features != a.rgb_feature_dim as usize
        || spec.depth_features != a.depth_feature_dim as usize
    {
        return Err(bad(format!(
            "takes {} RGB and {} depth features; agent.rgb_feature_dim and \
             agent.depth_feature_dim say {} and {}",
            spec.rgb_features, spec.depth_features, a.rgb_feature_dim, a.depth_feature_dim
        )));
    }
    Ok(policy)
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
        let kind = cfg.agent.kind;
        let learned = match kind {
            AgentKind::Expert => None,
            k if k.is_flat() => None,
            _ => {
                let policy = load_low_level(cfg)?;
                let state = policy.zero_state();
                Some((policy, state))
            }
        };
        Ok(Self {
            controller: FeedbackController::new(
                ControllerSpec::from_config(cfg),
                ReferencePath::new(&origin).map_err(|e| RoleError::Runtime(e.to_string()))?,
            ),
            learned,
            passthrough: kind.is_flat(),
            previous: [0.0; 2],
            stop_probability: cfg.agent.stop_probability as f32,
            stop_phase_ticks: cfg.agent.stop_phase_ticks,
            earliest_stop_tick: u64::from(cfg.agent.earliest_stop_tick),
            in_stop_phase: 0,
            safety: Safety::new(SafetyLimits::from_config(cfg)),
            path: [Point2::new(0.0, 0.0); PATH_CAPACITY],
        })
    }

    /// Where this stage's commands come from when its inputs are fresh.
    pub fn source(&self) -> CommandSource {
        if self.passthrough {
            CommandSource::Passthrough
        } else if self.learned.is_some() {
            CommandSource::Policy
        } else {
            CommandSource::Expert
        }
    }

    /// Starts an episode on the expert's path, without allocating.
    pub fn start_episode(&mut self, episode_id: u64, path: &[[f64; 2]]) -> Result<(), RoleError> {
        let n = path.len().min(PATH_CAPACITY);
        for (slot, p) in self.path.iter_mut().zip(&path[..n]) {
            *slot = Point2::new(p[0], p[1]);
        }
        // The sim starts each episode at rest, so each episode's commands depend on it alone
        // (a shard of an evaluation gives each episode what the whole run would).
        self.previous = [0.0; 2];
        self.in_stop_phase = 0;
        self.safety.at_rest();
        if let Some((_, state)) = &mut self.learned {
            state.reset();
        }
        self.controller
            .restart(&self.path[..n.max(1)])
            .map_err(|e| RoleError::BadInput(format!("episode {episode_id}: {e}")))
    }

    /// The low-level policy's command for the robot at `pose` (`[x, y, yaw]`) under the
    /// sub-goal `goal`. The learned low level reads the goal's features, and a flat agent's
    /// goal carries its command; with no goal yet, or one of the wrong kind or size, the robot
    /// is held still.
    pub fn policy(&mut self, pose: [f64; 3], goal: Option<&Goal>) -> ControlOutput {
        let still = ControlOutput {
            linear: 0.0,
            angular: 0.0,
            done: false,
        };
        // A stop is judged on the observation the sub-goal answered.
        let may_stop = goal.is_some_and(|g| g.tick >= self.earliest_stop_tick);
        if self.passthrough {
            return match goal {
                Some(g) if g.has_direct != 0 => ControlOutput {
                    linear: g.direct[0],
                    angular: g.direct[1],
                    done: may_stop && g.direct[2] >= f64::from(self.stop_probability),
                },
                _ => still,
            };
        }
        let Some((policy, state)) = &mut self.learned else {
            return self
                .controller
                .step(&Point2::new(pose[0], pose[1]), pose[2]);
        };
        let Some(g) = goal else { return still };
        let spec = policy.spec();
        let n = (g.feature_len as usize).min(g.features.len());
        if n != spec.rgb_features + spec.depth_inputs() {
            return still;
        }
        let (rgb, depth) = g.features[..n].split_at(spec.rgb_features);
        // The stop phase is held for its ticks after the earliest stop, not before.
        self.in_stop_phase = if g.subgoal == STOP_PHASE && may_stop {
            self.in_stop_phase.saturating_add(1)
        } else {
            0
        };
        let phase_done = self.stop_phase_ticks > 0 && self.in_stop_phase >= self.stop_phase_ticks;
        match policy.step(state, rgb, depth, g.subgoal as usize, self.previous) {
            Ok(out) => ControlOutput {
                linear: f64::from(out.linear),
                angular: f64::from(out.angular),
                done: may_stop && (out.stop_prob >= self.stop_probability || phase_done),
            },
            Err(_) => still,
        }
    }

    /// The policy's command through the safety stage. `fresh` is false when the inputs behind
    /// it were stale: the command becomes a stop, and it declares nothing done.
    pub fn safety(&mut self, out: ControlOutput, fresh: bool) -> StageOutput {
        let safe = self.safety.filter(out.linear, out.angular, fresh);
        self.previous = [safe.linear as f32, safe.angular as f32];
        StageOutput {
            linear: safe.linear,
            angular: safe.angular,
            stop: fresh && out.done,
            safety_flags: safe.flags,
        }
    }

    /// Both, on fresh inputs: the expert's command for the robot at `pose`.
    pub fn tick(&mut self, pose: [f64; 3]) -> StageOutput {
        let raw = self.policy(pose, None);
        self.safety(raw, true)
    }

    /// What the safety stage has done so far.
    pub fn interventions(&self) -> Interventions {
        self.safety.interventions()
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]

    use robovln_policy::rt::weights::TensorFile;

    use super::*;
    use crate::msg::MAX_FEATURES;

    /// The label a flat agent's sub-goal carries.
    const NO_SUBGOAL_LABEL: u32 = robovln_policy::rt::low_level::NO_SUBGOAL as u32;

    /// A stage whose learned low level never wants to stop (its stop head's bias is −20), over
    /// the default config's feature sizes.
    fn stage(dir: &std::path::Path, phase_ticks: u32) -> ControlStage {
        stage_with(dir, phase_ticks, 0, AgentKind::Hcm)
    }

    /// As [`stage`], for `kind`, with `agent.earliest_stop_tick = earliest`.
    fn stage_with(
        dir: &std::path::Path,
        phase_ticks: u32,
        earliest: u32,
        kind: AgentKind,
    ) -> ControlStage {
        let mut cfg = robovln_config::Config::default();
        cfg.agent.kind = kind;
        cfg.agent.earliest_stop_tick = earliest;
        cfg.agent.weights_dir = dir.to_owned();
        cfg.agent.stop_phase_ticks = phase_ticks;
        let (f, e, h) = (
            (cfg.agent.rgb_feature_dim + cfg.agent.depth_feature_dim) as usize,
            2,
            4,
        );
        let mut file = TensorFile::default();
        file.insert("subgoal_embedding.weight", &[5, e], vec![0.1; 5 * e]);
        file.insert(
            "lstm.weight_ih_l0",
            &[4 * h, f + e],
            vec![0.01; 4 * h * (f + e)],
        );
        file.insert("lstm.weight_hh_l0", &[4 * h, h], vec![0.0; 4 * h * h]);
        file.insert("lstm.bias_ih_l0", &[4 * h], vec![0.0; 4 * h]);
        file.insert("lstm.bias_hh_l0", &[4 * h], vec![0.0; 4 * h]);
        file.insert("action_head.weight", &[2, h + 2], vec![0.1; 2 * (h + 2)]);
        file.insert("action_head.bias", &[2], vec![0.0; 2]);
        file.insert("stop_head.weight", &[1, h + 2], vec![0.0; h + 2]);
        file.insert("stop_head.bias", &[1], vec![-20.0]);
        for (k, v) in [
            ("profile", "small".to_owned()),
            ("v_max", "1".to_owned()),
            ("w_max", "1".to_owned()),
            ("rgb_features", cfg.agent.rgb_feature_dim.to_string()),
            ("depth_features", cfg.agent.depth_feature_dim.to_string()),
        ] {
            file.metadata.insert(k.to_owned(), v);
        }
        file.write(&dir.join(crate::roles::LOW_LEVEL_FILE)).unwrap();
        let mut stage = ControlStage::new(&cfg).unwrap();
        stage.start_episode(1, &[[0.0, 0.0], [1.0, 0.0]]).unwrap();
        stage
    }

    fn goal(subgoal: u32) -> Goal {
        Goal {
            episode_id: 1,
            tick: 0,
            stamp_ns: 0,
            subgoal,
            probabilities: [0.25; 4],
            has_direct: 0,
            direct: [0.0; 3],
            feature_len: 192,
            features: [0.5; MAX_FEATURES],
        }
    }

    #[test]
    fn a_held_stop_phase_ends_the_episode_and_any_other_sub_goal_restarts_the_count() {
        let tmp = tempfile::tempdir().unwrap();
        let mut s = stage(tmp.path(), 3);
        let done = |s: &mut ControlStage, g: u32| s.policy([0.0; 3], Some(&goal(g))).done;
        assert!(!done(&mut s, 3) && !done(&mut s, 3));
        assert!(!done(&mut s, 0), "a forward sub-goal breaks the run");
        assert!(!done(&mut s, 3) && !done(&mut s, 3));
        assert!(done(&mut s, 3), "the third stop phase in a row");
        s.start_episode(2, &[[0.0, 0.0], [1.0, 0.0]]).unwrap();
        assert!(!done(&mut s, 3), "a new episode counts afresh");

        let mut never = stage(tmp.path(), 0);
        assert!(
            (0..50).all(|_| !done(&mut never, 3)),
            "0 leaves it to the stop head"
        );
    }

    #[test]
    fn features_of_the_wrong_size_hold_the_robot_still() {
        let tmp = tempfile::tempdir().unwrap();
        let mut s = stage(tmp.path(), 0);
        let mut g = goal(0);
        let moving = s.policy([0.0; 3], Some(&g));
        assert!(moving.linear != 0.0 || moving.angular != 0.0);
        g.feature_len = 10;
        let held = s.policy([0.0; 3], Some(&g));
        assert_eq!((held.linear, held.angular, held.done), (0.0, 0.0, false));
        let none = s.policy([0.0; 3], None);
        assert_eq!((none.linear, none.angular), (0.0, 0.0));
    }

    #[test]
    fn before_the_earliest_stop_tick_no_agent_ends_the_episode() {
        let tmp = tempfile::tempdir().unwrap();
        let at = |subgoal: u32, tick: u64| Goal {
            tick,
            ..goal(subgoal)
        };
        // A stop phase from tick 0, held for 2 ticks, counts from tick 5: it ends the episode
        // at the second tick it is held from there.
        let mut hcm = stage_with(tmp.path(), 2, 5, AgentKind::Hcm);
        let ended: Vec<bool> = (0..8)
            .map(|k| hcm.policy([0.0; 3], Some(&at(3, k))).done)
            .collect();
        assert_eq!(
            ended,
            [false, false, false, false, false, false, true, true]
        );
        // A flat agent's stop flag likewise.
        let mut flat = stage_with(tmp.path(), 0, 5, AgentKind::Seq2seq);
        let mut stop = |tick: u64| {
            let g = Goal {
                has_direct: 1,
                direct: [0.2, 0.0, 1.0],
                ..at(NO_SUBGOAL_LABEL, tick)
            };
            flat.policy([0.0; 3], Some(&g)).done
        };
        assert!(!stop(4) && stop(5));
    }
}

//! The controller role: per tick, the newest observation and sub-goal, the low-level policy
//! (the feedback controller for the expert), the safety stage, the command. Everything the loop
//! needs is made before the first tick; each stage is timed into fixed-bucket histograms, and
//! the allocations the loop makes after warm-up are counted (and fatal with
//! `timing.strict_alloc`).

use std::time::Duration;

use nalgebra::Point2;
use robovln_config::AgentKind;
use robovln_policy::rt::controller::{
    ControlOutput, ControllerSpec, FeedbackController, PATH_CAPACITY, ReferencePath,
};
use robovln_policy::rt::safety::{Safety, SafetyLimits};
use serde_json::json;

use super::{RoleContext, RoleError, WAIT_SLICE_MS, await_answer, topic, write_summary};
use crate::alloc_count;
use crate::clock::{Clock, MonotonicClock};
use crate::ipc::{Domain, IpcError};
use crate::latency::Histogram;
use crate::msg::{
    self, Command, CommandSource, EpisodeEnd, EpisodeStart, Observation, SubGoal, TickRecord,
};

/// The stages each tick is timed in.
pub const STAGES: [&str; 5] = ["input", "policy", "safety", "publish", "obs_to_cmd"];

/// What the loop measured.
#[derive(Debug, Default)]
pub struct LoopStats {
    /// Ticks run.
    pub ticks: u64,
    /// Per stage, as [`STAGES`] names them.
    pub stages: [Histogram; 5],
    /// Allocations inside ticks after warm-up.
    pub allocations: u64,
    /// Whether allocations could be counted (the counting allocator is installed).
    pub allocations_counted: bool,
}

/// What the controller computes each tick, apart from its inputs and outputs: the low-level
/// policy and the safety stage. `robovln replay` runs the same code on recorded inputs.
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

    /// The policy's command through the safety stage.
    pub fn safety(&mut self, out: ControlOutput) -> StageOutput {
        let safe = self.safety.filter(out.linear, out.angular, true);
        StageOutput {
            linear: safe.linear,
            angular: safe.angular,
            stop: out.done,
            safety_flags: safe.flags,
        }
    }

    /// Both: the command for the robot at `pose`.
    pub fn tick(&mut self, pose: [f64; 3]) -> StageOutput {
        let raw = self.policy(pose);
        self.safety(raw)
    }

    /// What the safety stage has done so far.
    pub fn interventions(&self) -> robovln_policy::rt::safety::Interventions {
        self.safety.interventions()
    }
}

/// Runs the controller until the sim's last episode ends.
pub fn run(ctx: &RoleContext) -> Result<LoopStats, RoleError> {
    let cfg = &ctx.cfg;
    if cfg.agent.kind != AgentKind::Expert {
        return Err(RoleError::BadInput(format!(
            "agent.kind = {:?}: only the expert agent runs today (use --agent expert)",
            cfg.agent.kind
        )));
    }
    let domain = Domain::join(&ctx.domain, &cfg.ipc, "controller")?;
    let cmd_tx = domain.latest_writer::<Command>(topic::COMMAND, Command::NONE)?;
    let subgoal_rx = domain.receiver::<SubGoal>(topic::SUBGOAL)?;
    let start_rx = domain.receiver::<EpisodeStart>(topic::EPISODE_START)?;
    let end_rx = domain.receiver::<EpisodeEnd>(topic::EPISODE_END)?;
    // Subscribed last: the sim starts once every role is subscribed here.
    let obs_rx = domain.receiver::<Observation>(topic::OBSERVATION)?;

    let mut ring = domain.ring_writer::<TickRecord>(topic::TICKS, TickRecord::EMPTY)?;
    let mut stage = ControlStage::new(cfg)?;
    let mut subgoal = (0u32, [0.0f32; 4]);
    let period = u64::from(cfg.agent.reasoner_period.max(1));
    let warmup = u64::from(cfg.timing.warmup_ticks);
    let clock = MonotonicClock;
    let mut stats = LoopStats {
        allocations_counted: alloc_count::installed(),
        ..LoopStats::default()
    };
    let mut episode: Option<u64> = None;
    let mut last: Option<(u64, u64)> = None;
    let mut silent_ms = 0u64;
    loop {
        let got = obs_rx.wait_for(Duration::from_millis(WAIT_SLICE_MS), |o| {
            last != Some((o.episode_id, o.tick))
        });
        let obs = match got {
            Ok(obs) => obs,
            Err(IpcError::Timeout { .. }) => {
                if end_rx.latest()?.is_some_and(|e| e.payload().last != 0) {
                    break;
                }
                if ctx.cancelled() {
                    return Err(RoleError::Cancelled);
                }
                silent_ms += WAIT_SLICE_MS;
                if silent_ms >= ctx.startup_timeout().as_millis() as u64 {
                    return Err(IpcError::Timeout {
                        service: domain.service_name(topic::OBSERVATION),
                        timeout_ms: silent_ms,
                    }
                    .into());
                }
                continue;
            }
            Err(e) => return Err(e.into()),
        };
        silent_ms = 0;
        let t_wake = clock.now_ns();
        let allocs_before = alloc_count::thread_allocations();
        let o = obs.payload();
        last = Some((o.episode_id, o.tick));
        if episode != Some(o.episode_id) {
            let start = await_answer(ctx, &start_rx, |s| s.episode_id == o.episode_id)?;
            let s = start.payload();
            let n = (s.path_len as usize).min(msg::MAX_PATH);
            stage.start_episode(s.episode_id, &s.path[..n])?;
            episode = Some(o.episode_id);
        }
        let fresh = o.tick % period == 0;
        if fresh {
            // Lockstep: the reasoner answers this tick before the controller does.
            let g = await_answer(ctx, &subgoal_rx, |g| {
                g.episode_id == o.episode_id && g.tick == o.tick
            })?;
            subgoal = (g.payload().subgoal, g.payload().probabilities);
        }
        let t_input = clock.now_ns();
        let raw = stage.policy(o.pose);
        let t_policy = clock.now_ns();
        let out = stage.safety(raw);
        let t_safety = clock.now_ns();
        let mut record = TickRecord {
            subgoal: subgoal.0,
            episode_id: o.episode_id,
            tick: o.tick,
            sim_time_ns: o.sim_time_ns,
            pose: o.pose,
            velocity: o.velocity,
            geodesic_m: o.geodesic_m,
            command: [out.linear, out.angular],
            probabilities: subgoal.1,
            oracle: o.oracle,
            collided: o.collided,
            stop: u8::from(out.stop),
            source: CommandSource::Expert as u8,
            safety_flags: out.safety_flags,
            fresh_subgoal: u8::from(fresh),
            ..TickRecord::EMPTY
        };
        let (episode_id, tick, stamp) = (o.episode_id, o.tick, o.stamp_ns);
        drop(obs);
        cmd_tx.write(Command {
            version: msg::VERSION,
            stop: u8::from(out.stop),
            source: CommandSource::Expert as u8,
            safety_flags: out.safety_flags,
            _pad: 0,
            episode_id,
            tick,
            stamp_ns: clock.now_ns(),
            linear: out.linear,
            angular: out.angular,
        })?;
        let t_publish = clock.now_ns();
        let stages = [
            0,
            t_input - t_wake,
            t_policy - t_input,
            t_safety - t_policy,
            t_publish - t_safety,
            t_publish.saturating_sub(stamp),
        ];
        record.stages_ns = stages;
        ring.push(record)?;
        stats.ticks += 1;
        if stats.ticks > warmup {
            let allocs = alloc_count::thread_allocations() - allocs_before;
            if allocs > 0 && cfg.timing.strict_alloc {
                return Err(RoleError::Runtime(format!(
                    "the control loop allocated {allocs} times on tick {tick} of episode \
                     {episode_id} after warm-up (timing.strict_alloc = true)"
                )));
            }
            stats.allocations += allocs;
            for (h, &ns) in stats.stages.iter_mut().zip(&stages[1..]) {
                h.record(ns);
            }
        }
    }
    let latency: serde_json::Map<String, serde_json::Value> = STAGES
        .iter()
        .zip(&stats.stages)
        .map(|(name, h)| (name.to_string(), json!(h.summary())))
        .collect();
    let i = stage.interventions();
    write_summary(
        ctx,
        "controller.json",
        &json!({
            "ticks": stats.ticks,
            "warmup_ticks": warmup,
            "allocations_after_warmup": stats.allocations,
            "allocations_counted": stats.allocations_counted,
            "latency_us": latency,
            "safety": {
                "clamped": i.clamped,
                "accel_limited": i.accel_limited,
                "non_finite": i.non_finite,
                "stale": i.stale,
            },
        }),
    )?;
    Ok(stats)
}

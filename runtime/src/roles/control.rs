//! The controller role: per tick, the newest observation and sub-goal, the low-level policy
//! (the feedback controller for the expert), the safety stage, the command. Everything the loop
//! needs is made before the first tick; each stage is timed into fixed-bucket histograms, and
//! the allocations the loop makes after warm-up are counted (and fatal with
//! `timing.strict_alloc`).

use std::time::Duration;

use nalgebra::Point2;
use robovln_config::AgentKind;
use robovln_policy::rt::controller::{
    ControllerSpec, FeedbackController, PATH_CAPACITY, ReferencePath,
};
use robovln_policy::rt::safety::{Safety, SafetyLimits};
use serde_json::json;

use super::{RoleContext, RoleError, WAIT_SLICE_MS, await_answer, topic, write_summary};
use crate::alloc_count;
use crate::clock::{Clock, MonotonicClock};
use crate::ipc::{Domain, IpcError};
use crate::latency::Histogram;
use crate::msg::{self, Command, CommandSource, EpisodeEnd, EpisodeStart, Observation, SubGoal};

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

    let origin = [Point2::new(0.0, 0.0)];
    let mut controller = FeedbackController::new(
        ControllerSpec::from_config(cfg),
        ReferencePath::new(&origin).map_err(|e| RoleError::Runtime(e.to_string()))?,
    );
    let mut safety = Safety::new(SafetyLimits::from_config(cfg));
    let mut path_buf = [Point2::new(0.0, 0.0); PATH_CAPACITY];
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
            let n = (s.path_len as usize).min(PATH_CAPACITY).min(msg::MAX_PATH);
            for (slot, p) in path_buf.iter_mut().zip(&s.path[..n]) {
                *slot = Point2::new(p[0], p[1]);
            }
            controller
                .restart(&path_buf[..n.max(1)])
                .map_err(|e| RoleError::BadInput(format!("episode {}: {e}", s.episode_id)))?;
            episode = Some(o.episode_id);
        }
        if o.tick % period == 0 {
            // Lockstep: the reasoner answers this tick before the controller does.
            await_answer(ctx, &subgoal_rx, |g| {
                g.episode_id == o.episode_id && g.tick == o.tick
            })?;
        }
        let t_input = clock.now_ns();
        let out = controller.step(&Point2::new(o.pose[0], o.pose[1]), o.pose[2]);
        let t_policy = clock.now_ns();
        let safe = safety.filter(out.linear, out.angular, true);
        let t_safety = clock.now_ns();
        let (episode_id, tick, stamp) = (o.episode_id, o.tick, o.stamp_ns);
        drop(obs);
        cmd_tx.write(Command {
            version: msg::VERSION,
            stop: u8::from(out.done),
            source: CommandSource::Expert as u8,
            safety_flags: safe.flags,
            _pad: 0,
            episode_id,
            tick,
            stamp_ns: clock.now_ns(),
            linear: safe.linear,
            angular: safe.angular,
        })?;
        let t_publish = clock.now_ns();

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
            for (h, ns) in stats.stages.iter_mut().zip([
                t_input - t_wake,
                t_policy - t_input,
                t_safety - t_policy,
                t_publish - t_safety,
                t_publish.saturating_sub(stamp),
            ]) {
                h.record(ns);
            }
        }
    }
    let latency: serde_json::Map<String, serde_json::Value> = STAGES
        .iter()
        .zip(&stats.stages)
        .map(|(name, h)| (name.to_string(), json!(h.summary())))
        .collect();
    let i = safety.interventions();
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

//! The reasoner role: the high-level agent. For `--agent expert` it passes the sim's oracle
//! label through as the sub-goal, so the three-process path is the same one a learned agent
//! takes.

use std::time::Duration;

use robovln_config::AgentKind;

use super::{RoleContext, RoleError, WAIT_SLICE_MS, topic};
use crate::clock::{Clock, MonotonicClock};
use crate::ipc::{Domain, IpcError};
use crate::msg::{self, EpisodeEnd, Observation, SubGoal};

/// Runs the reasoner until the sim's last episode ends. Returns the sub-goals sent.
pub fn run(ctx: &RoleContext) -> Result<u64, RoleError> {
    let cfg = &ctx.cfg;
    if cfg.agent.kind != AgentKind::Expert {
        return Err(RoleError::BadInput(format!(
            "agent.kind = {:?}: only the expert agent runs today; the learned agents arrive with \
             training (use --agent expert)",
            cfg.agent.kind
        )));
    }
    let domain = Domain::join(&ctx.domain, &cfg.ipc, "reasoner")?;
    let subgoal_tx = domain.sender::<SubGoal>(topic::SUBGOAL)?;
    let end_rx = domain.receiver::<EpisodeEnd>(topic::EPISODE_END)?;
    // The expert needs no instruction, but the sim starts once every peer listens to episode
    // starts, and a learned high level reads them.
    let _start_rx = domain.receiver::<msg::EpisodeStart>(topic::EPISODE_START)?;
    // Subscribed last: the sim starts once every role is subscribed here.
    let obs_rx = domain.receiver::<Observation>(topic::OBSERVATION)?;

    let period = u64::from(cfg.agent.reasoner_period.max(1));
    let clock = MonotonicClock;
    let mut last: Option<(u64, u64)> = None;
    let mut silent_ms = 0u64;
    let mut sent = 0u64;
    loop {
        let got = obs_rx.wait_for(Duration::from_millis(WAIT_SLICE_MS), |o| {
            last != Some((o.episode_id, o.tick))
        });
        match got {
            Ok(obs) => {
                silent_ms = 0;
                let o = obs.payload();
                last = Some((o.episode_id, o.tick));
                if o.tick % period != 0 {
                    continue;
                }
                let mut probabilities = [0.0f32; 4];
                probabilities[usize::from(o.oracle.min(3))] = 1.0;
                subgoal_tx.send(SubGoal {
                    version: msg::VERSION,
                    subgoal: u32::from(o.oracle),
                    episode_id: o.episode_id,
                    tick: o.tick,
                    stamp_ns: clock.now_ns(),
                    probabilities,
                    has_direct: 0,
                    feature_len: 0,
                    direct: [0.0; 3],
                    features: [0.0; msg::MAX_FEATURES],
                })?;
                sent += 1;
            }
            Err(IpcError::Timeout { .. }) => {
                if end_rx.latest()?.is_some_and(|e| e.payload().last != 0) {
                    return Ok(sent);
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
            }
            Err(e) => return Err(e.into()),
        }
    }
}

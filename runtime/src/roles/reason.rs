//! The reasoner role: the high-level agent. For `--agent expert` it passes the sim's oracle
//! label through as the sub-goal, so the three-process path is the same one a learned agent
//! takes.

use robovln_config::AgentKind;

use super::{RoleContext, RoleError, next_observation, topic};
use crate::clock::{Clock, MonotonicClock};
use crate::ipc::Domain;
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
    let mut sent = 0u64;
    while let Some(obs) = next_observation(ctx, &obs_rx, &end_rx, last)? {
        let o = obs.payload();
        last = Some((o.episode_id, o.tick));
        if !o.tick.is_multiple_of(period) {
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
    Ok(sent)
}

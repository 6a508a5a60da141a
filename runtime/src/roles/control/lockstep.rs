//! The lockstep loop: each tick is woken by observation k and answers it with command k, after
//! the reasoner's sub-goal for k on the ticks it answers.

use super::{Books, ControlStage, Goal, Ports, Seen, Times};
use crate::alloc_count;
use crate::clock::Clock;
use crate::msg;
use crate::roles::{RoleContext, RoleError, await_answer, next_observation};

pub(super) fn run(
    ctx: &RoleContext,
    ports: &mut Ports,
    stage: &mut ControlStage,
    books: &mut Books<'_>,
) -> Result<(), RoleError> {
    let period = u64::from(ctx.cfg.agent.reasoner_period.max(1));
    let mut goal: Option<Goal> = None;
    let mut episode: Option<u64> = None;
    let mut last: Option<(u64, u64)> = None;
    while let Some(obs) = next_observation(ctx, &ports.observation, &ports.end, last)? {
        let wake = books.clock.now_ns();
        let allocations = alloc_count::thread_allocations();
        let o = Seen::of(obs.payload());
        drop(obs);
        last = Some((o.episode_id, o.tick));
        if episode != Some(o.episode_id) {
            let start = await_answer(ctx, &ports.start, |s| s.episode_id == o.episode_id)?;
            let s = start.payload();
            let n = (s.path_len as usize).min(msg::MAX_PATH);
            stage.start_episode(s.episode_id, &s.path[..n])?;
            episode = Some(o.episode_id);
        }
        let fresh_subgoal = o.tick.is_multiple_of(period);
        if fresh_subgoal {
            // The reasoner answers this tick before the controller does.
            let g = await_answer(ctx, &ports.subgoal, |g| {
                g.episode_id == o.episode_id && g.tick == o.tick
            })?;
            goal = Some(Goal::of(g.payload()));
        }
        let input = books.clock.now_ns();
        let raw = stage.policy(o.pose, goal.as_ref());
        let policy = books.clock.now_ns();
        let out = stage.safety(raw, true);
        let safety = books.clock.now_ns();
        let record = super::record(
            &o,
            goal.as_ref(),
            &out,
            stage.source(),
            fresh_subgoal,
            o.sim_time_ns,
        );
        books.close(
            ports,
            record,
            Times {
                late: None,
                wake,
                input,
                policy,
                safety,
                observation: Some(o.stamp_ns),
                allocations,
            },
        )?;
    }
    Ok(())
}

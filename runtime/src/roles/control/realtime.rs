//! The real-time loop: ticks on absolute deadlines of the monotonic clock, whatever its peers
//! do. Each tick takes the newest observation and sub-goal there are; when either is older than
//! its staleness limit (or belongs to another episode) the command is a safety stop. A silent
//! peer so leads to a stopped robot, not a crash.

use robovln_config::OverrunPolicy;
use robovln_policy::rt::controller::ControlOutput;

use super::{Books, ControlStage, Goal, Ports, Seen, Times};
use crate::alloc_count;
use crate::clock::Clock;
use crate::ipc::{Domain, IpcError};
use crate::msg::{self, Command, CommandSource};
use crate::roles::{RoleContext, RoleError, topic};
use crate::rt_setup::{self, SetupStep};
use crate::schedule::Schedule;

/// What a tick answers before any observation has arrived.
const NOTHING_SEEN: Seen = Seen {
    episode_id: u64::MAX,
    tick: u64::MAX,
    sim_time_ns: 0,
    stamp_ns: 0,
    pose: [0.0; 3],
    velocity: [0.0; 2],
    geodesic_m: 0.0,
    oracle: 0,
    collided: 0,
};

const AT_REST: ControlOutput = ControlOutput {
    linear: 0.0,
    angular: 0.0,
    done: false,
};

pub(super) fn run(
    ctx: &RoleContext,
    domain: &Domain,
    ports: &mut Ports,
    stage: &mut ControlStage,
    books: &mut Books<'_>,
) -> Result<Vec<SetupStep>, RoleError> {
    let t = &ctx.cfg.timing;
    let setup = rt_setup::apply(t).map_err(|e| RoleError::Runtime(e.to_string()))?;
    let ns = |ms: f64| (ms * 1e6) as u64;
    let (obs_stale, goal_stale) = (ns(t.observation_stale_ms), ns(t.subgoal_stale_ms));
    let silence_limit = ctx.startup_timeout().as_nanos() as u64;
    let mut schedule = Schedule::starting_now(t.period_ns(), u64::from(t.spin_us) * 1000);
    let mut seen: Option<Seen> = None;
    let mut goal: Option<Goal> = None;
    let mut episode: Option<u64> = None;
    let mut last_observation_ns = books.clock.now_ns();
    tracing::info!(
        "controller: real-time loop at {} Hz, stops on observations older than {} ms or \
         sub-goals older than {} ms",
        t.rate_hz,
        t.observation_stale_ms,
        t.subgoal_stale_ms
    );
    loop {
        let late = schedule.wait();
        let wake = books.clock.now_ns();
        let allocations = alloc_count::thread_allocations();
        if ctx.cancelled() {
            return Err(RoleError::Cancelled);
        }
        if ports.end.latest()?.is_some_and(|e| e.payload().last != 0) {
            return Ok(setup);
        }
        if let Some(start) = ports.start.latest()? {
            let s = start.payload();
            if episode != Some(s.episode_id) {
                let n = (s.path_len as usize).min(msg::MAX_PATH);
                stage.start_episode(s.episode_id, &s.path[..n])?;
                episode = Some(s.episode_id);
            }
        }
        let mut arrived = None;
        if let Some(obs) = ports.observation.latest()? {
            let o = Seen::of(obs.payload());
            arrived = Some(o.stamp_ns);
            seen = Some(o);
            last_observation_ns = wake;
        }
        let fresh_subgoal = match ports.subgoal.latest()? {
            Some(g) => {
                goal = Some(Goal::of(g.payload()));
                true
            }
            None => false,
        };
        let input = books.clock.now_ns();
        let current = seen.filter(|o| {
            episode == Some(o.episode_id) && input.saturating_sub(o.stamp_ns) <= obs_stale
        });
        let goal_fresh = goal.is_some_and(|g| {
            episode == Some(g.episode_id) && input.saturating_sub(g.stamp_ns) <= goal_stale
        });
        let fresh = current.is_some() && goal_fresh;
        let raw = match current {
            Some(o) if fresh => stage.policy(o.pose, goal.as_ref()),
            _ => AT_REST,
        };
        let policy = books.clock.now_ns();
        let out = stage.safety(raw, fresh);
        let safety = books.clock.now_ns();
        let source = if fresh {
            stage.source()
        } else {
            CommandSource::Safety
        };
        let o = seen.unwrap_or(NOTHING_SEEN);
        let record = super::record(&o, goal.as_ref(), &out, source, fresh_subgoal, wake);
        let sent = books.close(
            ports,
            record,
            Times {
                late: Some(late),
                wake,
                input,
                policy,
                safety,
                observation: arrived,
                allocations,
            },
        )?;
        let missed = schedule.advance();
        if missed > 0 {
            books.stats.overruns += missed;
            overrun(ports, t.overrun, sent, books.clock.now_ns())?;
        }
        if wake.saturating_sub(last_observation_ns) > silence_limit {
            return Err(IpcError::Timeout {
                service: domain.service_name(topic::OBSERVATION),
                timeout_ms: silence_limit / 1_000_000,
            }
            .into());
        }
    }
}

/// What the base is told after a tick that ran past the next deadline: the late command
/// held (sent again with a fresh stamp, so the base's watchdog keeps it), a stop, or nothing,
/// leaving the watchdog to judge.
fn overrun(
    ports: &Ports,
    policy: OverrunPolicy,
    sent: Command,
    now_ns: u64,
) -> Result<(), RoleError> {
    let command = match policy {
        OverrunPolicy::Hold => Command {
            stamp_ns: now_ns,
            ..sent
        },
        OverrunPolicy::Stop => Command {
            stamp_ns: now_ns,
            linear: 0.0,
            angular: 0.0,
            stop: 0,
            source: CommandSource::Safety as u8,
            ..sent
        },
        OverrunPolicy::Skip => return Ok(()),
    };
    ports.command.write(command)?;
    Ok(())
}

//! How the sim gets the command for each step. In lockstep it waits for command k (and, every
//! few ticks, for the recorder), so simulated time owes nothing to the wall clock. In real time
//! it steps on its own schedule with whatever command is newest, and its watchdog stops the
//! robot when that command is older than `timing.command_timeout_ms`, as a real base does.

use robovln_config::{Config, Mode};
use serde::Serialize;

use crate::clock::{Clock, MonotonicClock};
use crate::ipc::LatestReader;
use crate::msg::{Command, RecorderAck};
use crate::roles::{RoleContext, RoleError, await_latest, record};
use crate::schedule::Schedule;

/// The velocities applied for one step, and whether the agent stopped.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Applied {
    pub linear: f64,
    pub angular: f64,
    pub stop: bool,
}

const AT_REST: Applied = Applied {
    linear: 0.0,
    angular: 0.0,
    stop: false,
};

/// What the real-time watchdog did.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
pub struct WatchdogStats {
    /// Steps on which the newest command was too old, so the robot was stopped.
    pub stopped_steps: u64,
    /// Times the commands went silent after having flowed.
    pub trips: u64,
    /// Deadlines the sim itself missed.
    pub overruns: u64,
}

/// Lockstep or real-time stepping.
#[derive(Debug)]
pub enum Pacing {
    Lockstep {
        // Boxed: a blackboard reader is large beside the real-time variant.
        ack: Option<Box<LatestReader<RecorderAck>>>,
        ack_every: u64,
    },
    Realtime {
        schedule: Schedule,
        period_ns: u64,
        timeout_ns: u64,
        commands_flowing: bool,
        stats: WatchdogStats,
    },
}

impl Pacing {
    /// For the config's mode; `ack` is the recorder's progress when one records.
    pub fn new(cfg: &Config, ack: Option<LatestReader<RecorderAck>>) -> Self {
        match cfg.run.mode {
            Mode::Lockstep => Self::Lockstep {
                ack: ack.map(Box::new),
                ack_every: record::ack_every(cfg),
            },
            Mode::Realtime => Self::Realtime {
                schedule: Schedule::starting_now(cfg.timing.period_ns(), 0),
                period_ns: cfg.timing.period_ns(),
                timeout_ns: (cfg.timing.command_timeout_ms * 1e6) as u64,
                commands_flowing: false,
                stats: WatchdogStats::default(),
            },
        }
    }

    /// Starts an episode at `sim_time_ns` (lockstep). Returns the simulated time of its first
    /// observation: the lockstep clock carries on, the real-time one restarts its schedule now
    /// so that loading the scene counts as no overrun.
    pub fn start_episode(&mut self, sim_time_ns: u64) -> u64 {
        match self {
            Self::Lockstep { .. } => sim_time_ns,
            Self::Realtime {
                schedule,
                period_ns,
                ..
            } => {
                *schedule = Schedule::starting_now(*period_ns, 0);
                schedule.deadline_ns()
            }
        }
    }

    /// The command for step `tick` of `episode_id`, whose observation has just been sent.
    /// Returns it with the simulated time of the next observation.
    pub fn command(
        &mut self,
        ctx: &RoleContext,
        commands: &LatestReader<Command>,
        episode_id: u64,
        tick: u64,
        sim_time_ns: u64,
    ) -> Result<(Applied, u64), RoleError> {
        match self {
            Self::Lockstep { ack, ack_every } => {
                let c = await_latest(ctx, commands, |c| {
                    c.episode_id == episode_id && c.tick == tick
                })?;
                if let Some(ack) = ack
                    && tick.is_multiple_of(*ack_every)
                {
                    // The recorder has written this tick: it never falls so far behind that
                    // it drops what a second run would record.
                    await_latest(ctx, ack, |a| a.episode_id == episode_id && a.tick == tick)?;
                }
                let applied = Applied {
                    linear: c.linear,
                    angular: c.angular,
                    stop: c.stop != 0,
                };
                Ok((applied, sim_time_ns + ctx.cfg.timing.period_ns()))
            }
            Self::Realtime {
                schedule,
                timeout_ns,
                commands_flowing,
                stats,
                ..
            } => {
                if ctx.cancelled() {
                    return Err(RoleError::Cancelled);
                }
                stats.overruns += schedule.advance();
                schedule.wait();
                let c = commands.get();
                let age = MonotonicClock.now_ns().saturating_sub(c.stamp_ns);
                let applied = if age > *timeout_ns {
                    stats.stopped_steps += 1;
                    if *commands_flowing {
                        stats.trips += 1;
                        tracing::warn!(
                            "sim watchdog: the newest command is {:.0} ms old (limit {:.0} ms); \
                             the robot is stopped",
                            age as f64 / 1e6,
                            *timeout_ns as f64 / 1e6
                        );
                    }
                    *commands_flowing = false;
                    AT_REST
                } else {
                    *commands_flowing = true;
                    if c.episode_id == episode_id {
                        Applied {
                            linear: c.linear,
                            angular: c.angular,
                            stop: c.stop != 0,
                        }
                    } else {
                        // The controller has not yet seen this episode start.
                        AT_REST
                    }
                };
                Ok((applied, schedule.deadline_ns()))
            }
        }
    }

    /// The watchdog's record; `None` in lockstep.
    pub fn watchdog(&self) -> Option<WatchdogStats> {
        match self {
            Self::Lockstep { .. } => None,
            Self::Realtime { stats, .. } => Some(*stats),
        }
    }
}

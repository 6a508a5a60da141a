//! The controller role: per tick, the newest observation and sub-goal, the low-level policy
//! (the feedback controller for the expert), the safety stage, the command. In lockstep a tick
//! answers each observation; in real time the loop keeps its own schedule of absolute deadlines
//! and stops the robot when its inputs go stale. Everything the loop needs is made before the
//! first tick; each stage is timed into fixed-bucket histograms, and the allocations the loop
//! makes after warm-up are counted (and fatal with `timing.strict_alloc`).

mod lockstep;
mod realtime;
mod stage;

pub use stage::{ControlStage, StageOutput, load_low_level};

use robovln_config::Mode;
use serde_json::json;

use super::{RoleContext, RoleError, topic, write_summary};
use crate::alloc_count;
use crate::clock::{Clock, MonotonicClock};
use crate::ipc::{Domain, LatestWriter, Receiver, RingWriter};
use crate::latency::Histogram;
use crate::msg::{
    self, Command, CommandSource, Diagnostics, EpisodeEnd, EpisodeStart, Observation, SubGoal,
    TickRecord,
};
use crate::rt_setup::SetupStep;

/// The stages each tick is timed in.
pub const STAGES: [&str; 6] = ["wake", "input", "policy", "safety", "publish", "obs_to_cmd"];

/// What the loop measured.
#[derive(Debug, Default)]
pub struct LoopStats {
    /// Ticks run.
    pub ticks: u64,
    /// Per stage, as [`STAGES`] names them. Lockstep ticks are woken by their observation, so
    /// they have no wake lateness.
    pub stages: [Histogram; 6],
    /// Allocations inside ticks after warm-up.
    pub allocations: u64,
    /// Whether allocations could be counted (the counting allocator is installed).
    pub allocations_counted: bool,
    /// Deadlines missed (real time).
    pub overruns: u64,
    /// Ticks whose observation or sub-goal was stale, so the command was a safety stop.
    pub stale_ticks: u64,
}

/// The controller's ports, all opened before the first tick.
struct Ports {
    command: LatestWriter<Command>,
    subgoal: Receiver<SubGoal>,
    start: Receiver<EpisodeStart>,
    end: Receiver<EpisodeEnd>,
    observation: Receiver<Observation>,
    ticks: RingWriter<TickRecord>,
    diagnostics: LatestWriter<Diagnostics>,
}

impl Ports {
    fn open(domain: &Domain) -> Result<Self, RoleError> {
        let command = domain.latest_writer::<Command>(topic::COMMAND, Command::NONE)?;
        let diagnostics =
            domain.latest_writer::<Diagnostics>(topic::DIAGNOSTICS, Diagnostics::NONE)?;
        let subgoal = domain.receiver::<SubGoal>(topic::SUBGOAL)?;
        let start = domain.receiver::<EpisodeStart>(topic::EPISODE_START)?;
        let end = domain.receiver::<EpisodeEnd>(topic::EPISODE_END)?;
        // Subscribed last: the sim starts once every role is subscribed here.
        let observation = domain.receiver::<Observation>(topic::OBSERVATION)?;
        let ticks = domain.ring_writer::<TickRecord>(topic::TICKS, TickRecord::EMPTY)?;
        Ok(Self {
            command,
            subgoal,
            start,
            end,
            observation,
            ticks,
            diagnostics,
        })
    }
}

/// What a tick copies out of its observation, so that no sample is held across ticks.
#[derive(Debug, Clone, Copy)]
struct Seen {
    episode_id: u64,
    tick: u64,
    sim_time_ns: u64,
    stamp_ns: u64,
    pose: [f64; 3],
    velocity: [f64; 2],
    geodesic_m: f64,
    oracle: u8,
    collided: u8,
}

impl Seen {
    fn of(o: &Observation) -> Self {
        Self {
            episode_id: o.episode_id,
            tick: o.tick,
            sim_time_ns: o.sim_time_ns,
            stamp_ns: o.stamp_ns,
            pose: o.pose,
            velocity: o.velocity,
            geodesic_m: o.geodesic_m,
            oracle: o.oracle,
            collided: o.collided,
        }
    }
}

/// The sub-goal in use, copied out of its sample.
#[derive(Debug, Clone, Copy)]
pub struct Goal {
    episode_id: u64,
    /// Tick of the observation it answered.
    tick: u64,
    stamp_ns: u64,
    subgoal: u32,
    probabilities: [f32; 4],
    has_direct: u32,
    direct: [f64; 3],
    feature_len: u32,
    features: [f32; msg::MAX_FEATURES],
}

impl Goal {
    pub(crate) fn of(g: &SubGoal) -> Self {
        Self {
            episode_id: g.episode_id,
            tick: g.tick,
            stamp_ns: g.stamp_ns,
            subgoal: g.subgoal,
            probabilities: g.probabilities,
            has_direct: g.has_direct,
            direct: g.direct,
            feature_len: g.feature_len,
            features: g.features,
        }
    }
}

/// The clock readings of one tick [ns].
#[derive(Debug, Clone, Copy)]
struct Times {
    /// Wake lateness against the schedule; `None` in lockstep.
    late: Option<u64>,
    wake: u64,
    input: u64,
    policy: u64,
    safety: u64,
    /// The answered observation's stamp, when it arrived this tick.
    observation: Option<u64>,
    /// Allocations on this thread before the tick.
    allocations: u64,
}

/// The loop's books: its statistics and the end of every tick, the same in both modes.
struct Books<'a> {
    ctx: &'a RoleContext,
    clock: MonotonicClock,
    stats: LoopStats,
    warmup: u64,
    realtime: bool,
    diagnostics_every_ns: u64,
    next_diagnostics_ns: u64,
}

impl<'a> Books<'a> {
    fn new(ctx: &'a RoleContext) -> Self {
        let clock = MonotonicClock;
        let every = u64::from(ctx.cfg.timing.diagnostics_period_ms) * 1_000_000;
        Self {
            ctx,
            clock,
            stats: LoopStats {
                allocations_counted: alloc_count::installed(),
                ..LoopStats::default()
            },
            warmup: u64::from(ctx.cfg.timing.warmup_ticks),
            realtime: ctx.cfg.run.mode == Mode::Realtime,
            diagnostics_every_ns: every,
            next_diagnostics_ns: clock.now_ns() + every,
        }
    }

    /// Publishes the tick's command, hands its record to the recorder and books its timing.
    fn close(
        &mut self,
        ports: &mut Ports,
        mut record: TickRecord,
        t: Times,
    ) -> Result<Command, RoleError> {
        let command = Command {
            version: msg::VERSION,
            stop: record.stop,
            source: record.source,
            safety_flags: record.safety_flags,
            _pad: 0,
            episode_id: record.episode_id,
            tick: record.tick,
            stamp_ns: self.clock.now_ns(),
            linear: record.command[0],
            angular: record.command[1],
        };
        ports.command.write(command)?;
        let t_publish = self.clock.now_ns();
        let obs_to_cmd = t.observation.map(|stamp| t_publish.saturating_sub(stamp));
        record.loop_tick = self.stats.ticks;
        record.stages_ns = [
            t.late.unwrap_or(0),
            t.input - t.wake,
            t.policy - t.input,
            t.safety - t.policy,
            t_publish - t.safety,
            obs_to_cmd.unwrap_or(0),
        ];
        ports.ticks.push(record)?;
        self.stats.ticks += 1;
        self.stats.stale_ticks += u64::from(record.safety_flags & STALE != 0);
        if self.stats.ticks > self.warmup {
            let allocs = alloc_count::thread_allocations() - t.allocations;
            if allocs > 0 && self.ctx.cfg.timing.strict_alloc {
                return Err(RoleError::Runtime(format!(
                    "the control loop allocated {allocs} times on tick {} of episode {} after \
                     warm-up (timing.strict_alloc = true)",
                    record.tick, record.episode_id
                )));
            }
            self.stats.allocations += allocs;
            let s = &record.stages_ns;
            let [wake, input, policy, safety, publish, obs] = &mut self.stats.stages;
            if t.late.is_some() {
                wake.record(s[0]);
            }
            input.record(s[1]);
            policy.record(s[2]);
            safety.record(s[3]);
            publish.record(s[4]);
            if obs_to_cmd.is_some() {
                obs.record(s[5]);
            }
        }
        if t_publish >= self.next_diagnostics_ns {
            self.next_diagnostics_ns = t_publish + self.diagnostics_every_ns;
            ports.diagnostics.write(self.diagnostics(t_publish))?;
        }
        Ok(command)
    }

    fn diagnostics(&self, now_ns: u64) -> Diagnostics {
        let h = &self.stats.stages;
        Diagnostics {
            version: msg::VERSION,
            realtime: u32::from(self.realtime),
            stamp_ns: now_ns,
            ticks: self.stats.ticks,
            overruns: self.stats.overruns,
            stale_ticks: self.stats.stale_ticks,
            allocations: self.stats.allocations,
            p50_ns: std::array::from_fn(|i| h[i].quantile_ns(0.5)),
            p99_ns: std::array::from_fn(|i| h[i].quantile_ns(0.99)),
            max_ns: std::array::from_fn(|i| h[i].max_ns()),
        }
    }
}

/// The record of a tick that answered `o` with `out`, logged at `time_ns`.
fn record(
    o: &Seen,
    goal: Option<&Goal>,
    out: &StageOutput,
    source: CommandSource,
    fresh_subgoal: bool,
    time_ns: u64,
) -> TickRecord {
    TickRecord {
        subgoal: goal.map_or(0, |g| g.subgoal),
        episode_id: o.episode_id,
        tick: o.tick,
        sim_time_ns: o.sim_time_ns,
        time_ns,
        pose: o.pose,
        velocity: o.velocity,
        geodesic_m: o.geodesic_m,
        command: [out.linear, out.angular],
        probabilities: goal.map_or([0.0; 4], |g| g.probabilities),
        oracle: o.oracle,
        collided: o.collided,
        stop: u8::from(out.stop),
        source: source as u8,
        safety_flags: out.safety_flags,
        fresh_subgoal: u8::from(fresh_subgoal),
        has_direct: goal.map_or(0, |g| u8::from(g.has_direct != 0)),
        direct: goal.map_or([0.0; 3], |g| g.direct),
        feature_len: goal.map_or(0, |g| g.feature_len),
        features: match goal {
            Some(g) => g.features,
            None => [0.0; crate::msg::MAX_FEATURES],
        },
        ..TickRecord::EMPTY
    }
}

const STALE: u8 = robovln_policy::rt::safety::flags::STALE;

/// Runs the controller until the sim's last episode ends.
pub fn run(ctx: &RoleContext) -> Result<LoopStats, RoleError> {
    let cfg = &ctx.cfg;
    let domain = Domain::join(&ctx.domain, &cfg.ipc, "controller")?;
    let mut ports = Ports::open(&domain)?;
    let mut stage = ControlStage::new(cfg)?;
    let mut books = Books::new(ctx);
    let setup: Vec<SetupStep> = match cfg.run.mode {
        Mode::Lockstep => {
            lockstep::run(ctx, &mut ports, &mut stage, &mut books)?;
            Vec::new()
        }
        Mode::Realtime => realtime::run(ctx, &domain, &mut ports, &mut stage, &mut books)?,
    };
    let stats = books.stats;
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
            "warmup_ticks": cfg.timing.warmup_ticks,
            "allocations_after_warmup": stats.allocations,
            "allocations_counted": stats.allocations_counted,
            "overruns": stats.overruns,
            "stale_ticks": stats.stale_ticks,
            "realtime_setup": setup,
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

//! The messages the roles exchange over shared memory. Every one is `#[repr(C)]`, holds no
//! pointer, and has a stable `type_name` with its layout version, so processes built apart agree
//! on what a service carries or refuse to connect. Capacities come from
//! `robovln_config::capacity`, fixed at compile time: a config asking for more is refused at
//! load time, never reallocated mid-run.

use iceoryx2::prelude::ZeroCopySend;
use robovln_config::capacity::{
    INSTRUCTION_MAX_TOKENS, PATH_MAX_POINTS, SENSOR_MAX_HEIGHT, SENSOR_MAX_WIDTH,
};

/// Version of the message layouts below; part of every `type_name`.
pub const VERSION: u32 = 1;

/// Pixels an observation can carry.
pub const MAX_PIXELS: usize = (SENSOR_MAX_WIDTH * SENSOR_MAX_HEIGHT) as usize;
/// Points a path message can carry.
pub const MAX_PATH: usize = PATH_MAX_POINTS as usize;
/// Tokens an episode message can carry.
pub const MAX_TOKENS: usize = INSTRUCTION_MAX_TOKENS as usize;
/// Bytes of instruction text an episode message can carry.
pub const MAX_TEXT: usize = 2048;
/// Global visual features a sub-goal carries for the low level.
pub const MAX_FEATURES: usize = 512;

/// What the sim saw at one tick: the robot's state, the oracle's label and the RGB-D frame.
#[derive(Debug, ZeroCopySend)]
#[repr(C)]
#[type_name("robovln::Observation/v1")]
pub struct Observation {
    /// [`VERSION`].
    pub version: u32,
    /// Frame width and height actually used [px].
    pub width: u32,
    pub height: u32,
    /// Whether the robot touched an obstacle on the step that led here.
    pub collided: u8,
    /// The oracle's high-level label (0 forward, 1 left, 2 right, 3 stop).
    pub oracle: u8,
    pub _pad: [u8; 2],
    /// Episode this belongs to.
    pub episode_id: u64,
    /// Tick within the episode, from 0.
    pub tick: u64,
    /// Simulated time [ns].
    pub sim_time_ns: u64,
    /// When it was published, on the publisher's clock [ns].
    pub stamp_ns: u64,
    /// Pose `[x, y, yaw]` [m, m, rad].
    pub pose: [f64; 3],
    /// Velocity applied on the last step `[v, ω]` [m/s, rad/s].
    pub velocity: [f64; 2],
    /// Geodesic distance to the goal [m].
    pub geodesic_m: f64,
    /// RGB, 3 bytes a pixel, row by row from the top; the first `width × height × 3` are used.
    pub rgb: [u8; MAX_PIXELS * 3],
    /// Depth along the optical axis [m]; the first `width × height` are used.
    pub depth: [f32; MAX_PIXELS],
}

/// What the reasoner decided for the controller.
#[derive(Debug, Clone, Copy, ZeroCopySend)]
#[repr(C)]
#[type_name("robovln::SubGoal/v1")]
pub struct SubGoal {
    /// [`VERSION`].
    pub version: u32,
    /// The sub-goal (0 forward, 1 left, 2 right, 3 stop).
    pub subgoal: u32,
    /// Episode of the observation used.
    pub episode_id: u64,
    /// Tick of the observation used.
    pub tick: u64,
    /// When it was published [ns].
    pub stamp_ns: u64,
    /// Probabilities of the four sub-goals.
    pub probabilities: [f32; 4],
    /// 1 when a flat agent commands directly with `direct`.
    pub has_direct: u32,
    /// Global visual features actually used.
    pub feature_len: u32,
    /// A flat agent's `[v, ω, stop]`.
    pub direct: [f64; 3],
    /// Global visual features for the low level: RGB then depth.
    pub features: [f32; MAX_FEATURES],
}

/// Where a command came from; [`Command::source`] carries it as its `u8`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u8)]
pub enum CommandSource {
    /// The feedback controller, for the expert agent.
    Expert = 0,
    /// The low-level policy.
    Policy = 1,
    /// A flat agent's direct command, passed through.
    Passthrough = 2,
    /// The safety stage replaced it with a stop.
    Safety = 3,
}

impl CommandSource {
    /// The source a byte names, if any.
    pub fn from_u8(b: u8) -> Option<Self> {
        [Self::Expert, Self::Policy, Self::Passthrough, Self::Safety]
            .into_iter()
            .find(|s| *s as u8 == b)
    }

    /// The name the records use.
    pub fn name(self) -> &'static str {
        match self {
            Self::Expert => "expert",
            Self::Policy => "policy",
            Self::Passthrough => "passthrough",
            Self::Safety => "safety",
        }
    }
}

/// The controller's command for one tick.
#[derive(Debug, Clone, Copy, ZeroCopySend)]
#[repr(C)]
#[type_name("robovln::Command/v1")]
pub struct Command {
    /// [`VERSION`].
    pub version: u32,
    /// 1 when the agent stops: the episode ends.
    pub stop: u8,
    /// Where it came from, as a [`CommandSource`].
    pub source: u8,
    /// What the safety stage did, as `policy::rt::safety::flags` bits.
    pub safety_flags: u8,
    pub _pad: u8,
    /// Episode and tick of the observation it answers.
    pub episode_id: u64,
    pub tick: u64,
    /// When it was published [ns].
    pub stamp_ns: u64,
    /// Linear and angular velocity [m/s, rad/s].
    pub linear: f64,
    pub angular: f64,
}

impl Command {
    /// The slot's value before the first command: a stop for no episode.
    pub const NONE: Self = Self {
        version: VERSION,
        stop: 1,
        source: CommandSource::Safety as u8,
        safety_flags: 0,
        _pad: 0,
        episode_id: u64::MAX,
        tick: u64::MAX,
        stamp_ns: 0,
        linear: 0.0,
        angular: 0.0,
    };
}

/// The start of an episode: what the agent is told, and the expert's path.
#[derive(Debug, ZeroCopySend)]
#[repr(C)]
#[type_name("robovln::EpisodeStart/v1")]
pub struct EpisodeStart {
    /// [`VERSION`].
    pub version: u32,
    /// Bytes of `text` used.
    pub text_len: u32,
    /// Tokens used.
    pub token_len: u32,
    /// Expert path points used.
    pub path_len: u32,
    /// The episode.
    pub episode_id: u64,
    /// Its place in the run, from 0.
    pub index: u64,
    /// The goal `[x, y]` and its radius [m].
    pub goal: [f64; 2],
    pub goal_radius_m: f64,
    /// The instruction, UTF-8.
    pub text: [u8; MAX_TEXT],
    /// The instruction's tokens.
    pub tokens: [u32; MAX_TOKENS],
    /// The path the expert controller follows `[x, y]` [m].
    pub path: [[f64; 2]; MAX_PATH],
}

/// The end of an episode, with its task metrics.
#[derive(Debug, Clone, Copy, ZeroCopySend)]
#[repr(C)]
#[type_name("robovln::EpisodeEnd/v1")]
pub struct EpisodeEnd {
    /// [`VERSION`].
    pub version: u32,
    /// 1 when the agent stopped; 0 when the step limit ended it.
    pub stopped: u32,
    /// 1 on the run's last episode: the roles finish after it.
    pub last: u32,
    pub _pad: u32,
    /// The episode.
    pub episode_id: u64,
    /// Its place in the run, from 0.
    pub index: u64,
    /// Steps driven.
    pub steps: u64,
    /// NE, success (paper), success (strict), OS, SPL, SPL (paper), TL, nDTW, SDTW.
    pub metrics: [f64; 9],
    /// Steps on which the body touched an obstacle.
    pub collisions: u64,
}

impl EpisodeStart {
    /// The instruction text.
    pub fn text(&self) -> &str {
        let n = (self.text_len as usize).min(MAX_TEXT);
        std::str::from_utf8(&self.text[..n]).unwrap_or("")
    }
}

/// One controller tick as the recorder keeps it: the observation it answered, the sub-goal it
/// used, the command it sent and how long each stage took. The controller writes these into a
/// preallocated ring in shared memory, so recording never blocks the loop nor allocates.
#[derive(Debug, Clone, Copy, ZeroCopySend)]
#[repr(C)]
#[type_name("robovln::TickRecord/v3")]
pub struct TickRecord {
    /// [`VERSION`].
    pub version: u32,
    /// The sub-goal in use.
    pub subgoal: u32,
    /// Episode and tick of the observation answered.
    pub episode_id: u64,
    pub tick: u64,
    /// The controller's own tick count, from 0: in real time several ticks can answer one
    /// observation.
    pub loop_tick: u64,
    /// Simulated time of the observation [ns].
    pub sim_time_ns: u64,
    /// When the tick ran, the record's log time: the observation's simulated time in lockstep,
    /// the controller's wake on the monotonic clock in real time [ns].
    pub time_ns: u64,
    /// The observation: pose `[x, y, yaw]`, velocity `[v, ω]`, geodesic distance to the goal.
    pub pose: [f64; 3],
    pub velocity: [f64; 2],
    pub geodesic_m: f64,
    /// The command `[v, ω]`.
    pub command: [f64; 2],
    /// Sub-goal probabilities.
    pub probabilities: [f32; 4],
    /// Stage durations: wake, input, policy, safety, publish, observation to command [ns].
    pub stages_ns: [u64; 6],
    /// The oracle's label, whether the body touched something, the command's stop flag, its
    /// source and safety flags, whether the sub-goal was fresh this tick.
    pub oracle: u8,
    pub collided: u8,
    pub stop: u8,
    pub source: u8,
    pub safety_flags: u8,
    pub fresh_subgoal: u8,
    /// Whether `direct` holds a flat agent's command.
    pub has_direct: u8,
    pub _pad: u8,
    /// The sub-goal's inputs to the low level, kept so that `robovln replay` can recompute a
    /// learned agent's commands: a flat agent's raw `[v, ω, stop probability]`, and the
    /// first `feature_len` global visual features.
    pub direct: [f64; 3],
    pub feature_len: u32,
    pub features: [f32; MAX_FEATURES],
}

impl TickRecord {
    /// An empty slot.
    pub const EMPTY: Self = Self {
        version: VERSION,
        subgoal: 0,
        episode_id: u64::MAX,
        tick: u64::MAX,
        loop_tick: 0,
        sim_time_ns: 0,
        time_ns: 0,
        pose: [0.0; 3],
        velocity: [0.0; 2],
        geodesic_m: 0.0,
        command: [0.0; 2],
        probabilities: [0.0; 4],
        stages_ns: [0; 6],
        oracle: 0,
        collided: 0,
        stop: 0,
        source: 0,
        safety_flags: 0,
        fresh_subgoal: 0,
        has_direct: 0,
        _pad: 0,
        direct: [0.0; 3],
        feature_len: 0,
        features: [0.0; MAX_FEATURES],
    };
}

/// The recorder's acknowledgement in lockstep: it has written everything up to this tick.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ZeroCopySend)]
#[repr(C)]
#[type_name("robovln::RecorderAck/v1")]
pub struct RecorderAck {
    /// Episode and tick written.
    pub episode_id: u64,
    pub tick: u64,
}

/// The controller's running summary, published every `timing.diagnostics_period_ms` on a
/// latest-value slot for any monitor to read: counts since the start, and per stage (wake,
/// input, policy, safety, publish, observation to command) the p50, p99 and max so far.
#[derive(Debug, Clone, Copy, ZeroCopySend)]
#[repr(C)]
#[type_name("robovln::Diagnostics/v1")]
pub struct Diagnostics {
    /// [`VERSION`].
    pub version: u32,
    /// 1 in real-time mode, 0 in lockstep.
    pub realtime: u32,
    /// When it was published, on the monotonic clock [ns].
    pub stamp_ns: u64,
    /// Ticks run, deadlines missed, ticks whose inputs were stale, allocations after warm-up.
    pub ticks: u64,
    pub overruns: u64,
    pub stale_ticks: u64,
    pub allocations: u64,
    /// Per stage [ns].
    pub p50_ns: [u64; 6],
    pub p99_ns: [u64; 6],
    pub max_ns: [u64; 6],
}

impl Diagnostics {
    /// Before the first summary.
    pub const NONE: Self = Self {
        version: VERSION,
        realtime: 0,
        stamp_ns: 0,
        ticks: 0,
        overruns: 0,
        stale_ticks: 0,
        allocations: 0,
        p50_ns: [0; 6],
        p99_ns: [0; 6],
        max_ns: [0; 6],
    };
}

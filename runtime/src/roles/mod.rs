//! The roles of a run: the sim steps the world and renders, the reasoner runs the high-level
//! agent, the controller runs the fixed-rate loop. Each is a function over its own attachment
//! to the run's domain, so the same code runs as a process (`robovln sim|reason|control`) or as
//! a thread of `robovln run --in-process`.
//!
//! Today the roles run in lockstep: the sim publishes observation k and waits for command k;
//! the reasoner answers every `agent.reasoner_period` ticks; the controller answers every tick.

pub mod agreement;
pub mod control;
pub mod period;
pub mod reason;
pub mod record;
pub mod sim;

use std::fmt::Debug;
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use iceoryx2::prelude::ZeroCopySend;
use robovln_config::Config;

use crate::ipc::{IpcError, LatestReader, Received, Receiver};
use crate::msg::{EpisodeEnd, Observation};

/// In an agent's weights directory (`agent.weights_dir`): the high level with its encoders,
/// which the reasoner runs, and the low level in `rt`'s layout, which the controller runs.
pub const HIGH_LEVEL_FILE: &str = "high_level.safetensors";
pub const LOW_LEVEL_FILE: &str = "low_level.safetensors";

/// Why the `high_level.safetensors` tensors do not fit `cfg`: weights of another agent or
/// another profile. The reasoner and `robovln train --init` both refuse them for it.
pub fn weights_mismatch(
    tensors: &robovln_policy::rt::weights::TensorFile,
    cfg: &Config,
) -> Option<String> {
    let meta = |k: &str| tensors.metadata.get(k).cloned().unwrap_or_default();
    let kind = cfg.agent.kind.name();
    if meta("agent") != kind {
        return Some(format!(
            "weights of the {:?} agent; agent.kind is {kind:?}",
            meta("agent")
        ));
    }
    profile_mismatch(&meta("profile"), cfg)
}

/// Why weights of `profile` do not fit `cfg`'s agent; the low level's file, which names no
/// agent, is checked by this alone.
pub fn profile_mismatch(profile: &str, cfg: &Config) -> Option<String> {
    let expected = cfg.agent.profile.name();
    (profile != expected)
        .then(|| format!("weights of the {profile:?} profile; agent.profile is {expected:?}"))
}

/// How often a waiting role looks up from its wait: for the run's end, or to be cancelled [ms].
pub const WAIT_SLICE_MS: u64 = 100;

/// Service names under the domain.
pub mod topic {
    /// Observations, sim → reasoner, controller.
    pub const OBSERVATION: &str = "observation";
    /// Sub-goals, reasoner → controller.
    pub const SUBGOAL: &str = "subgoal";
    /// Commands, controller → sim.
    pub const COMMAND: &str = "command";
    /// Episode starts, sim → all.
    pub const EPISODE_START: &str = "episode_start";
    /// Episode ends, sim → all.
    pub const EPISODE_END: &str = "episode_end";
    /// The controller's tick records, controller → recorder.
    pub const TICKS: &str = "ticks";
    /// The recorder's progress, recorder → sim (lockstep).
    pub const RECORDER_ACK: &str = "recorder_ack";
    /// The controller's running summary, controller → any monitor.
    pub const DIAGNOSTICS: &str = "diagnostics";
}

/// What every role of a run is told.
#[derive(Debug, Clone)]
pub struct RoleContext {
    /// The effective config.
    pub cfg: Config,
    /// The domain prefix of the run's services.
    pub domain: String,
    /// Where the run's outputs go.
    pub run_dir: PathBuf,
    /// Set when another role of an in-process run failed: stop waiting for it.
    pub cancel: Arc<AtomicBool>,
}

impl RoleContext {
    /// How long a lockstep peer may take to answer.
    pub fn answer_timeout(&self) -> Duration {
        Duration::from_millis(u64::from(self.cfg.timing.lockstep_timeout_ms))
    }

    /// Whether the run was called off: another role failed, or Ctrl-C or SIGTERM arrived.
    pub fn cancelled(&self) -> bool {
        self.cancel.load(Ordering::Relaxed) || crate::signals::interrupted()
    }

    /// How long the roles may take to start and connect.
    pub fn startup_timeout(&self) -> Duration {
        self.answer_timeout().max(Duration::from_secs(60))
    }
}

/// Why a role stopped early.
#[derive(Debug, thiserror::Error)]
pub enum RoleError {
    /// Shared memory failed, or a peer went silent.
    #[error(transparent)]
    Ipc(#[from] IpcError),
    /// Bad input: a dataset, scene or config the role cannot use.
    #[error("{0}")]
    BadInput(String),
    /// Anything else.
    #[error("{0}")]
    Runtime(String),
    /// Another role failed first, or the run was interrupted.
    #[error("stopped because another role failed or the run was interrupted")]
    Cancelled,
}

/// Waits for the lockstep answer `wanted` accepts, at most `timing.lockstep_timeout_ms`, and
/// stops early when the run is called off.
pub fn await_answer<T: Debug + ZeroCopySend + 'static>(
    ctx: &RoleContext,
    rx: &Receiver<T>,
    mut wanted: impl FnMut(&T) -> bool,
) -> Result<Received<T>, RoleError> {
    await_in_slices(ctx, rx.name(), |slice| rx.wait_within(slice, &mut wanted))
}

/// Calls `wait` with slices of [`WAIT_SLICE_MS`] until it answers, the run is called off, or
/// `timing.lockstep_timeout_ms` has passed in all. A slice that runs out costs no allocation,
/// since a loaded machine can keep the control loop's answer waiting that long.
fn await_in_slices<V>(
    ctx: &RoleContext,
    service: &str,
    mut wait: impl FnMut(Duration) -> Result<Option<V>, IpcError>,
) -> Result<V, RoleError> {
    let slice = Duration::from_millis(WAIT_SLICE_MS);
    let mut waited = Duration::ZERO;
    loop {
        // Looked for before every wait, not only when a slice runs out: in lockstep each
        // answer comes within the slice, and a run would go on to its last episode.
        if ctx.cancelled() {
            return Err(RoleError::Cancelled);
        }
        if let Some(v) = wait(slice)? {
            return Ok(v);
        }
        waited += slice;
        if waited >= ctx.answer_timeout() {
            return Err(IpcError::Timeout {
                service: service.to_owned(),
                timeout_ms: waited.as_millis() as u64,
            }
            .into());
        }
    }
}

impl From<crate::dataset::DatasetError> for RoleError {
    fn from(e: crate::dataset::DatasetError) -> Self {
        match e {
            crate::dataset::DatasetError::BadInput(m) => Self::BadInput(m),
            crate::dataset::DatasetError::Runtime(m) => Self::Runtime(m),
        }
    }
}

impl From<robovln_sim::SimError> for RoleError {
    fn from(e: robovln_sim::SimError) -> Self {
        Self::BadInput(e.to_string())
    }
}

/// Waits for the next observation other than `last` (episode, tick). Returns `None` once the
/// sim's last episode has ended; fails when the run is called off, or when the sim stays silent
/// longer than the start-up timeout.
pub fn next_observation(
    ctx: &RoleContext,
    observations: &Receiver<Observation>,
    ends: &Receiver<EpisodeEnd>,
    last: Option<(u64, u64)>,
) -> Result<Option<Received<Observation>>, RoleError> {
    let slice = Duration::from_millis(WAIT_SLICE_MS);
    let mut silent = Duration::ZERO;
    loop {
        // A slice that runs out allocates nothing, as in `await_in_slices`.
        if let Some(obs) =
            observations.wait_within(slice, |o| last != Some((o.episode_id, o.tick)))?
        {
            return Ok(Some(obs));
        }
        if ends.latest()?.is_some_and(|e| e.payload().last != 0) {
            return Ok(None);
        }
        if ctx.cancelled() {
            return Err(RoleError::Cancelled);
        }
        silent += slice;
        if silent >= ctx.startup_timeout() {
            return Err(IpcError::Timeout {
                service: observations.name().to_owned(),
                timeout_ms: silent.as_millis() as u64,
            }
            .into());
        }
    }
}

/// [`await_answer`] for a latest-value slot.
pub fn await_latest<T: Debug + ZeroCopySend + Copy + 'static>(
    ctx: &RoleContext,
    rx: &LatestReader<T>,
    mut wanted: impl FnMut(&T) -> bool,
) -> Result<T, RoleError> {
    await_in_slices(ctx, rx.name(), |slice| rx.wait_within(slice, &mut wanted))
}

/// Writes a role's summary as pretty JSON into the run directory.
pub fn write_summary(
    ctx: &RoleContext,
    file: &str,
    value: &serde_json::Value,
) -> Result<(), RoleError> {
    let path = ctx.run_dir.join(file);
    let text = serde_json::to_string_pretty(value)
        .map_err(|e| RoleError::Runtime(format!("cannot encode {file}: {e}")))?;
    std::fs::write(&path, text + "\n")
        .map_err(|e| RoleError::Runtime(format!("{}: cannot write: {e}", path.display())))
}

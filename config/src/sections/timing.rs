use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

use crate::validate::{Rule, ensure, within_int};

/// The control loop's clock, its staleness limits, its real-time set-up and its latency budgets.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(default, deny_unknown_fields)]
pub struct TimingConfig {
    /// Control rate of the loop; the simulator integrates at `1 / rate_hz` [Hz].
    pub rate_hz: f64,
    /// Busy-wait this long before each deadline instead of sleeping, to cut wake lateness; 0
    /// sleeps all the way [µs].
    pub spin_us: u32,
    /// What the base is told after a tick ran past the next deadline: `hold` the late command
    /// (sent again, freshly stamped), `stop`, or `skip` (nothing; the base's watchdog judges).
    /// Either way the missed periods are dropped, never caught up in a burst, and counted
    /// [choice].
    pub overrun: OverrunPolicy,
    /// An observation older than this makes the controller stop; at least one period [ms].
    pub observation_stale_ms: f64,
    /// A sub-goal older than this makes the controller stop; at least `agent.reasoner_period`
    /// periods [ms].
    pub subgoal_stale_ms: f64,
    /// The sim's watchdog stops the robot when the newest command is older than this, as a real
    /// base does; at least one period [ms].
    pub command_timeout_ms: f64,
    /// In lockstep mode a role waiting longer than this for its peer fails the run [ms].
    pub lockstep_timeout_ms: u32,
    /// Ticks before allocation counting and latency statistics begin [ticks].
    pub warmup_ticks: u32,
    /// Period of the diagnostics summary published by the controller [ms].
    pub diagnostics_period_ms: u32,
    /// Any allocation in the loop after warm-up fails the run [bool].
    pub strict_alloc: bool,
    /// A real-time set-up step that is not permitted fails start-up instead of warning [bool].
    pub require_realtime: bool,
    /// Lock all current and future memory with `mlockall` [bool].
    pub mlockall: bool,
    /// `SCHED_FIFO` priority of the loop thread, 1–99; 0 keeps normal scheduling [priority].
    pub sched_priority: u32,
    /// CPUs the loop thread is pinned to; empty leaves it free [CPU indices].
    pub cpu_affinity: Vec<u32>,
    /// Timer slack of the loop thread (`PR_SET_TIMERSLACK`); 1 halves the median wake lateness
    /// on these VMs [ns].
    pub timer_slack_ns: u64,
    /// Stack and heap touched before the first tick so no page fault lands in the loop [KiB].
    pub prefault_kib: u32,
    /// Latency budgets per stage, judged on each stage's p99 at the end of a run.
    pub budget: BudgetConfig,
}

/// What a late tick does.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum OverrunPolicy {
    /// Send the late tick's command again with a fresh stamp.
    Hold,
    /// Send a stop command (source `safety`).
    Stop,
    /// Send nothing more; the next tick comes on the next deadline still ahead.
    Skip,
}

/// Warn and fail thresholds on each stage's p99 latency; a fail threshold of 0 never fails.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(default, deny_unknown_fields)]
pub struct BudgetConfig {
    /// Wake lateness against the schedule: warn above [µs].
    pub wake_warn_us: u32,
    /// Wake lateness against the schedule: fail above [µs].
    pub wake_fail_us: u32,
    /// Receiving the newest observation and sub-goal: warn above [µs].
    pub input_warn_us: u32,
    /// Receiving the newest observation and sub-goal: fail above [µs].
    pub input_fail_us: u32,
    /// Low-level policy or feedback controller: warn above [µs].
    pub policy_warn_us: u32,
    /// Low-level policy or feedback controller: fail above [µs].
    pub policy_fail_us: u32,
    /// Safety stage: warn above [µs].
    pub safety_warn_us: u32,
    /// Safety stage: fail above [µs].
    pub safety_fail_us: u32,
    /// Publishing the command: warn above [µs].
    pub publish_warn_us: u32,
    /// Publishing the command: fail above [µs].
    pub publish_fail_us: u32,
    /// Observation stamp to command publish: warn above [µs].
    pub obs_to_cmd_warn_us: u32,
    /// Observation stamp to command publish: fail above [µs].
    pub obs_to_cmd_fail_us: u32,
}

impl Default for TimingConfig {
    fn default() -> Self {
        Self {
            rate_hz: 30.0,
            spin_us: 0,
            overrun: OverrunPolicy::Hold,
            observation_stale_ms: 100.0,
            subgoal_stale_ms: 500.0,
            command_timeout_ms: 200.0,
            lockstep_timeout_ms: 10_000,
            warmup_ticks: 30,
            diagnostics_period_ms: 1000,
            strict_alloc: false,
            require_realtime: false,
            mlockall: true,
            sched_priority: 80,
            cpu_affinity: Vec::new(),
            timer_slack_ns: 1,
            prefault_kib: 1024,
            budget: BudgetConfig::default(),
        }
    }
}

impl Default for BudgetConfig {
    fn default() -> Self {
        Self {
            wake_warn_us: 1_000,
            wake_fail_us: 0,
            input_warn_us: 100,
            input_fail_us: 0,
            policy_warn_us: 1_000,
            policy_fail_us: 0,
            safety_warn_us: 50,
            safety_fail_us: 0,
            publish_warn_us: 100,
            publish_fail_us: 0,
            obs_to_cmd_warn_us: 200,
            obs_to_cmd_fail_us: 0,
        }
    }
}

impl TimingConfig {
    /// Control period [ms].
    pub fn period_ms(&self) -> f64 {
        1000.0 / self.rate_hz
    }

    /// Control period [ns], the loop's step on its `u64` clock.
    pub fn period_ns(&self) -> u64 {
        // Validation bounds the rate to (0, 10 kHz], so this is at least 100 µs and exact enough.
        (1e9 / self.rate_hz).round() as u64
    }

    pub(crate) fn validate(&self, reasoner_period: u32) -> Rule {
        ensure(
            self.rate_hz.is_finite() && self.rate_hz > 0.0 && self.rate_hz <= 10_000.0,
            "timing.rate_hz",
            self.rate_hz,
            "must be greater than 0 and at most 10000",
        )?;
        let period_ms = self.period_ms();
        ensure(
            f64::from(self.spin_us) < period_ms * 1000.0,
            "timing.spin_us",
            self.spin_us,
            format_args!(
                "must be shorter than one period ({:.0} µs)",
                period_ms * 1000.0
            ),
        )?;
        at_least_periods(
            "timing.observation_stale_ms",
            self.observation_stale_ms,
            period_ms,
            1,
        )?;
        at_least_periods(
            "timing.subgoal_stale_ms",
            self.subgoal_stale_ms,
            period_ms,
            reasoner_period,
        )?;
        at_least_periods(
            "timing.command_timeout_ms",
            self.command_timeout_ms,
            period_ms,
            1,
        )?;
        within_int(
            "timing.lockstep_timeout_ms",
            self.lockstep_timeout_ms,
            1,
            u32::MAX,
        )?;
        within_int(
            "timing.diagnostics_period_ms",
            self.diagnostics_period_ms,
            1,
            u32::MAX,
        )?;
        within_int("timing.sched_priority", self.sched_priority, 0, 99)?;
        for &cpu in &self.cpu_affinity {
            within_int("timing.cpu_affinity", cpu, 0, 1023)?;
        }
        self.budget.validate()
    }
}

fn at_least_periods(key: &str, value_ms: f64, period_ms: f64, periods: u32) -> Rule {
    let floor_ms = period_ms * f64::from(periods);
    let what = if periods == 1 {
        "one control period".to_owned()
    } else {
        format!("{periods} control periods")
    };
    ensure(
        value_ms.is_finite() && value_ms >= floor_ms,
        key,
        value_ms,
        format_args!("must be at least {what} ({floor_ms:.3} ms)"),
    )
}

impl BudgetConfig {
    /// Each stage's `(name, warn µs, fail µs)`, in the loop's order.
    pub fn stages(&self) -> [(&'static str, u32, u32); 6] {
        [
            ("wake", self.wake_warn_us, self.wake_fail_us),
            ("input", self.input_warn_us, self.input_fail_us),
            ("policy", self.policy_warn_us, self.policy_fail_us),
            ("safety", self.safety_warn_us, self.safety_fail_us),
            ("publish", self.publish_warn_us, self.publish_fail_us),
            (
                "obs_to_cmd",
                self.obs_to_cmd_warn_us,
                self.obs_to_cmd_fail_us,
            ),
        ]
    }

    fn validate(&self) -> Rule {
        for (stage, warn, fail) in self.stages() {
            ensure(
                fail == 0 || warn <= fail,
                &format!("timing.budget.{stage}_fail_us"),
                fail,
                format_args!("must be 0 (never fail) or at least {stage}_warn_us ({warn})"),
            )?;
        }
        Ok(())
    }
}

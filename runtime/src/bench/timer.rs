//! The loop's timer: how late a thread wakes for its deadlines at a fixed rate. The floor is a
//! bare absolute-deadline loop (`clock_nanosleep(TIMER_ABSTIME)`, `next += period`, nothing
//! else); the runtime row is the controller's schedule with `timing.spin_us` of spin and a
//! controller step (policy and safety stage) on each wake; the naive baseline sleeps
//! `sleep(period)` after each wake, so its lateness adds up into drift.

use std::time::Duration;

use crate::clock::{Clock, MonotonicClock};
use crate::latency::{Histogram, Summary};
use crate::roles::control::ControlStage;
use crate::schedule::Schedule;

/// One way of keeping a rate, measured.
#[derive(Debug, Clone)]
pub struct TimerRow {
    /// `bare`, `runtime` or `relative`.
    pub method: &'static str,
    /// Ticks asked for [Hz].
    pub rate_hz: f64,
    /// Ticks timed.
    pub ticks: u64,
    /// Wake lateness against each tick's intended time.
    pub late: Summary,
    /// Deadlines missed (the runtime's schedule only).
    pub overruns: u64,
    /// How far the last wake was behind its place on the ideal schedule [µs]: one wake's
    /// lateness for absolute deadlines, every wake's lateness summed for relative sleeps.
    pub drift_us: f64,
}

/// Ticks `ticks` times at `rate_hz` each way; the runtime row spins `spin_ns` before each
/// deadline and runs `stage` on a straight path each tick.
pub fn measure(rate_hz: f64, ticks: u64, spin_ns: u64, stage: &mut ControlStage) -> [TimerRow; 3] {
    let period_ns = (1e9 / rate_hz).round() as u64;
    let clock = MonotonicClock;
    let row = |method, late: &Histogram, overruns, drift_ns: f64| TimerRow {
        method,
        rate_hz,
        ticks,
        late: late.summary(),
        overruns,
        drift_us: drift_ns / 1000.0,
    };

    let mut late = Histogram::default();
    let mut deadline = clock.now_ns();
    let mut last = (0, 0);
    for _ in 0..ticks {
        late.record(clock.sleep_until(deadline, 0));
        last = (deadline, clock.now_ns());
        deadline += period_ns;
    }
    let bare = row("bare", &late, 0, last.1 as f64 - last.0 as f64);

    let mut late = Histogram::default();
    let mut schedule = Schedule::starting_now(period_ns, spin_ns);
    let _ = stage.start_episode(0, &[[0.0, 0.0], [1e6, 0.0]]);
    let mut x = 0.0;
    for _ in 0..ticks {
        let due = schedule.deadline_ns();
        late.record(schedule.wait());
        last = (due, clock.now_ns());
        std::hint::black_box(stage.tick([x, 0.0, 0.0]));
        x += 0.01;
        schedule.advance();
    }
    let runtime = row(
        "runtime",
        &late,
        schedule.overruns(),
        last.1 as f64 - last.0 as f64,
    );

    let mut late = Histogram::default();
    let t0 = clock.now_ns();
    let mut last_wake = t0;
    for _ in 0..ticks {
        let asked = clock.now_ns() + period_ns;
        std::thread::sleep(Duration::from_nanos(period_ns));
        last_wake = clock.now_ns();
        late.record(last_wake.saturating_sub(asked));
    }
    let relative = row(
        "relative",
        &late,
        0,
        last_wake as f64 - (t0 + ticks * period_ns) as f64,
    );
    [bare, runtime, relative]
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]

    use super::*;

    #[test]
    fn every_way_times_every_tick_and_only_the_relative_sleep_drifts() {
        let mut cfg = robovln_config::Config::default();
        cfg.agent.kind = robovln_config::AgentKind::Expert;
        let mut stage = ControlStage::new(&cfg).unwrap();
        let [bare, runtime, relative] = measure(1000.0, 200, 0, &mut stage);
        for r in [&bare, &runtime, &relative] {
            assert_eq!(r.late.count, 200, "{r:?}");
        }
        // Every relative sleep wakes late, and each lateness pushes every later tick back.
        assert!(
            relative.drift_us >= relative.late.p50_us * 90.0,
            "{relative:?}"
        );
        // On absolute deadlines the drift is one wake's lateness, not a sum of them.
        for r in [&bare, &runtime] {
            assert!(r.drift_us <= r.late.max_us + 1.0, "{r:?}");
        }
    }
}

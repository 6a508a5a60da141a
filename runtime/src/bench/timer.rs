//! The loop's timer alone: how late a thread wakes for its deadlines at a fixed rate, on the
//! controller's own schedule (absolute deadlines) and, as the baseline, with the naive relative
//! sleep (`sleep(period)` after each tick), whose lateness adds up into drift.

use std::time::Duration;

use crate::clock::{Clock, MonotonicClock};
use crate::latency::{Histogram, Summary};
use crate::schedule::Schedule;

/// One way of keeping a rate, measured.
#[derive(Debug, Clone)]
pub struct TimerRow {
    /// `absolute` or `relative`.
    pub method: &'static str,
    /// Ticks asked for [Hz].
    pub rate_hz: f64,
    /// Ticks timed.
    pub ticks: u64,
    /// Wake lateness against each tick's intended time.
    pub late: Summary,
    /// Deadlines missed (absolute only).
    pub overruns: u64,
    /// How far the last wake was behind its place on the ideal schedule [µs]: one wake's
    /// lateness for absolute deadlines, every wake's lateness summed for relative sleeps.
    pub drift_us: f64,
}

/// Ticks `ticks` times at `rate_hz` both ways, with `spin_ns` of busy wait on the schedule.
pub fn measure(rate_hz: f64, ticks: u64, spin_ns: u64) -> [TimerRow; 2] {
    let period_ns = (1e9 / rate_hz).round() as u64;
    let clock = MonotonicClock;

    let mut late = Histogram::default();
    let mut schedule = Schedule::starting_now(period_ns, spin_ns);
    let (mut last_due, mut last_wake) = (schedule.deadline_ns(), 0);
    for _ in 0..ticks {
        last_due = schedule.deadline_ns();
        late.record(schedule.wait());
        last_wake = clock.now_ns();
        schedule.advance();
    }
    let absolute = TimerRow {
        method: "absolute",
        rate_hz,
        ticks,
        late: late.summary(),
        overruns: schedule.overruns(),
        drift_us: (last_wake as f64 - last_due as f64) / 1000.0,
    };

    let mut late = Histogram::default();
    let t0 = clock.now_ns();
    let mut last_wake = t0;
    for _ in 0..ticks {
        let asked = clock.now_ns() + period_ns;
        std::thread::sleep(Duration::from_nanos(period_ns));
        last_wake = clock.now_ns();
        late.record(last_wake.saturating_sub(asked));
    }
    let relative = TimerRow {
        method: "relative",
        rate_hz,
        ticks,
        late: late.summary(),
        overruns: 0,
        drift_us: (last_wake as f64 - (t0 + ticks * period_ns) as f64) / 1000.0,
    };
    [absolute, relative]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn both_methods_time_every_tick_and_the_schedule_does_not_drift_like_a_relative_sleep() {
        let [absolute, relative] = measure(1000.0, 200, 0);
        assert_eq!((absolute.late.count, relative.late.count), (200, 200));
        // Every relative sleep wakes late, and each lateness pushes every later tick back.
        assert!(
            relative.drift_us >= relative.late.p50_us * 90.0,
            "{relative:?}"
        );
        // The schedule's drift is one wake's lateness, not a sum of them.
        assert!(
            absolute.drift_us <= absolute.late.max_us + 1.0,
            "{absolute:?}"
        );
    }
}

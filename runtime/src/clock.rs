//! The one clock. Components are handed a [`Clock`] instead of reading the OS: simulated time
//! in lockstep runs, `CLOCK_MONOTONIC` in real-time runs and for measuring compute. Time is
//! `u64` nanoseconds.

use std::cell::Cell;

/// A source of time [ns].
pub trait Clock {
    /// Now [ns].
    fn now_ns(&self) -> u64;
}

/// `CLOCK_MONOTONIC`: one epoch for every process on the machine, so a stamp taken in one
/// process can be aged in another.
#[derive(Debug, Clone, Copy, Default)]
pub struct MonotonicClock;

impl Clock for MonotonicClock {
    fn now_ns(&self) -> u64 {
        let mut ts = libc::timespec {
            tv_sec: 0,
            tv_nsec: 0,
        };
        // SAFETY: `ts` is a valid timespec to write into; CLOCK_MONOTONIC always exists on
        // Linux, so the call cannot fail.
        unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts) };
        (ts.tv_sec as u64) * 1_000_000_000 + ts.tv_nsec as u64
    }
}

/// Simulated time, advanced by whoever drives the simulation.
#[derive(Debug, Default)]
pub struct SimClock {
    now: Cell<u64>,
}

impl SimClock {
    /// Sets the time [ns].
    pub fn set(&self, ns: u64) {
        self.now.set(ns);
    }
}

impl Clock for SimClock {
    fn now_ns(&self) -> u64 {
        self.now.get()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_monotonic_clock_never_goes_back() {
        let c = MonotonicClock;
        let mut last = c.now_ns();
        for _ in 0..1000 {
            let now = c.now_ns();
            assert!(now >= last);
            last = now;
        }
    }

    #[test]
    fn simulated_time_is_what_it_was_set_to() {
        let c = SimClock::default();
        c.set(33_333_333);
        assert_eq!(c.now_ns(), 33_333_333);
    }
}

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

impl MonotonicClock {
    /// Sleeps until `deadline_ns` on this clock: an absolute-deadline sleep
    /// (`clock_nanosleep(TIMER_ABSTIME)`, so a late wake never shifts the schedule) to
    /// `spin_ns` before it, then a busy wait for the rest, which trades a core for a punctual
    /// wake. Returns how late it woke [ns].
    pub fn sleep_until(&self, deadline_ns: u64, spin_ns: u64) -> u64 {
        let wake_at = deadline_ns.saturating_sub(spin_ns);
        let ts = libc::timespec {
            tv_sec: (wake_at / 1_000_000_000) as libc::time_t,
            tv_nsec: (wake_at % 1_000_000_000) as libc::c_long,
        };
        // A signal cuts the sleep short (EINTR); the deadline is absolute, so sleeping again
        // with the same one is exact.
        while self.now_ns() < wake_at {
            // SAFETY: `ts` is a valid timespec; the remainder pointer may be null for an
            // absolute sleep.
            let rc = unsafe {
                libc::clock_nanosleep(
                    libc::CLOCK_MONOTONIC,
                    libc::TIMER_ABSTIME,
                    &ts,
                    std::ptr::null_mut(),
                )
            };
            if rc != 0 && rc != libc::EINTR {
                break;
            }
        }
        let mut now = self.now_ns();
        while now < deadline_ns {
            std::hint::spin_loop();
            now = self.now_ns();
        }
        now - deadline_ns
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
    fn an_absolute_sleep_never_wakes_early() {
        let c = MonotonicClock;
        for spin_ns in [0, 200_000] {
            let deadline = c.now_ns() + 2_000_000;
            let late = c.sleep_until(deadline, spin_ns);
            assert!(c.now_ns() >= deadline);
            assert_eq!(late, late.min(c.now_ns() - deadline));
        }
        // A deadline already past returns at once, late by what has passed.
        let past = c.now_ns() - 1_000_000;
        assert!(c.sleep_until(past, 0) >= 1_000_000);
    }

    #[test]
    fn simulated_time_is_what_it_was_set_to() {
        let c = SimClock::default();
        c.set(33_333_333);
        assert_eq!(c.now_ns(), 33_333_333);
    }
}

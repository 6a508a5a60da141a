//! The fixed-rate schedule of a real-time loop: absolute deadlines `t0 + k·period` on the
//! monotonic clock. Sleeping to an absolute deadline keeps a late wake from shifting every
//! later tick, and a tick that runs past its successor's deadline is counted as an overrun and
//! never answered by a burst of catch-up ticks.

use crate::clock::{Clock, MonotonicClock};

/// Deadlines every `period_ns`, from the moment the schedule starts.
#[derive(Debug, Clone)]
pub struct Schedule {
    period_ns: u64,
    spin_ns: u64,
    deadline_ns: u64,
    overruns: u64,
    clock: MonotonicClock,
}

impl Schedule {
    /// The first deadline is now.
    pub fn starting_now(period_ns: u64, spin_ns: u64) -> Self {
        let clock = MonotonicClock;
        Self::starting_at(clock.now_ns(), period_ns, spin_ns)
    }

    /// The first deadline is `t0_ns`.
    pub fn starting_at(t0_ns: u64, period_ns: u64, spin_ns: u64) -> Self {
        Self {
            period_ns: period_ns.max(1),
            spin_ns,
            deadline_ns: t0_ns,
            overruns: 0,
            clock: MonotonicClock,
        }
    }

    /// The deadline of the coming tick [ns].
    pub fn deadline_ns(&self) -> u64 {
        self.deadline_ns
    }

    /// Deadlines missed so far.
    pub fn overruns(&self) -> u64 {
        self.overruns
    }

    /// Sleeps until the coming tick's deadline. Returns the wake lateness [ns].
    pub fn wait(&self) -> u64 {
        self.clock.sleep_until(self.deadline_ns, self.spin_ns)
    }

    /// Moves on after a tick. Returns the deadlines the tick ran past (0 when it finished in
    /// time); those periods are dropped and the next deadline is the first still ahead.
    pub fn advance(&mut self) -> u64 {
        let now = self.clock.now_ns();
        self.advance_at(now)
    }

    /// [`Schedule::advance`] with the tick finishing at `now_ns`.
    pub fn advance_at(&mut self, now_ns: u64) -> u64 {
        self.deadline_ns += self.period_ns;
        if now_ns <= self.deadline_ns {
            return 0;
        }
        let missed = (now_ns - self.deadline_ns) / self.period_ns + 1;
        self.deadline_ns += missed * self.period_ns;
        self.overruns += missed;
        missed
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_tick_in_time_moves_one_period() {
        let mut s = Schedule::starting_at(1_000, 100, 0);
        assert_eq!(s.advance_at(1_050), 0);
        assert_eq!(s.deadline_ns(), 1_100);
        // Finishing exactly on the next deadline is still in time.
        assert_eq!(s.advance_at(1_200), 0);
        assert_eq!(s.deadline_ns(), 1_200);
        assert_eq!(s.overruns(), 0);
    }

    #[test]
    fn an_overrun_drops_the_missed_deadlines_and_counts_them() {
        let mut s = Schedule::starting_at(0, 100, 0);
        // The tick due at 0 ends at 250: the deadlines at 100 and 200 are gone.
        assert_eq!(s.advance_at(250), 2);
        assert_eq!(s.deadline_ns(), 300);
        // The tick due at 300 ends just past 400.
        assert_eq!(s.advance_at(401), 1);
        assert_eq!(s.deadline_ns(), 500);
        assert_eq!(s.overruns(), 3);
    }

    #[test]
    fn waiting_reaches_the_deadline() {
        let s = Schedule::starting_at(MonotonicClock.now_ns() + 2_000_000, 1_000_000, 0);
        s.wait();
        assert!(MonotonicClock.now_ns() >= s.deadline_ns());
    }
}

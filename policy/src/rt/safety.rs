//! The safety stage every command passes through on its way to the wheels: limits, bounded
//! acceleration, non-finite values and stale inputs. Each intervention is counted and flagged.

/// Bits of [`SafeCommand::flags`].
pub mod flags {
    /// A value exceeded its speed limit and was clamped.
    pub const CLAMPED: u8 = 1;
    /// A change exceeded the acceleration bound and was limited.
    pub const ACCEL_LIMITED: u8 = 2;
    /// A value was NaN or infinite: the command became a stop.
    pub const NON_FINITE: u8 = 4;
    /// The inputs behind the command were stale: it became a stop.
    pub const STALE: u8 = 8;
}

/// The stage's fixed limits.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SafetyLimits {
    /// |v| limit [m/s].
    pub max_linear: f64,
    /// |ω| limit [rad/s].
    pub max_angular: f64,
    /// Largest change of v per tick [m/s].
    pub max_linear_step: f64,
    /// Largest change of ω per tick [rad/s].
    pub max_angular_step: f64,
}

impl SafetyLimits {
    /// From the limits and acceleration bounds of a config, at its control period.
    pub fn from_config(cfg: &robovln_config::Config) -> Self {
        let dt = 1.0 / cfg.timing.rate_hz;
        Self {
            max_linear: cfg.robot.max_linear_mps,
            max_angular: cfg.robot.max_angular_radps,
            max_linear_step: cfg.controller.max_linear_accel_mps2 * dt,
            max_angular_step: cfg.controller.max_angular_accel_radps2 * dt,
        }
    }
}

/// A command after the safety stage.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SafeCommand {
    /// Linear velocity [m/s].
    pub linear: f64,
    /// Angular velocity [rad/s].
    pub angular: f64,
    /// What the stage did, as [`flags`] bits; 0 when it passed unchanged.
    pub flags: u8,
}

/// How often each intervention happened.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Interventions {
    /// Commands clamped to a limit.
    pub clamped: u64,
    /// Commands whose change was limited.
    pub accel_limited: u64,
    /// Non-finite commands turned into stops.
    pub non_finite: u64,
    /// Stale commands turned into stops.
    pub stale: u64,
}

/// The stage's state: the last command sent and the counts.
#[derive(Debug, Clone, PartialEq)]
pub struct Safety {
    limits: SafetyLimits,
    last: (f64, f64),
    counts: Interventions,
}

impl Safety {
    /// At rest.
    pub fn new(limits: SafetyLimits) -> Self {
        Self {
            limits,
            last: (0.0, 0.0),
            counts: Interventions::default(),
        }
    }

    /// The robot is at rest again (a new episode): the acceleration bound starts from zero.
    /// The counts are kept.
    pub fn at_rest(&mut self) {
        self.last = (0.0, 0.0);
    }

    /// Interventions so far.
    pub fn interventions(&self) -> Interventions {
        self.counts
    }

    /// Filters one command. `fresh` is false when the inputs it was computed from are older
    /// than the staleness limit. A stop for a non-finite or stale command is immediate: the
    /// acceleration bound protects comfort, a stop protects the robot.
    pub fn filter(&mut self, linear: f64, angular: f64, fresh: bool) -> SafeCommand {
        let mut flags = 0;
        let (v, w) = if !linear.is_finite() || !angular.is_finite() {
            flags |= flags::NON_FINITE;
            (0.0, 0.0)
        } else if !fresh {
            flags |= flags::STALE;
            (0.0, 0.0)
        } else {
            let l = &self.limits;
            let (cv, cw) = (
                linear.clamp(-l.max_linear, l.max_linear),
                angular.clamp(-l.max_angular, l.max_angular),
            );
            if cv != linear || cw != angular {
                flags |= flags::CLAMPED;
            }
            let bounded =
                |target: f64, last: f64, step: f64| last + (target - last).clamp(-step, step);
            let (bv, bw) = (
                bounded(cv, self.last.0, l.max_linear_step),
                bounded(cw, self.last.1, l.max_angular_step),
            );
            if bv != cv || bw != cw {
                flags |= flags::ACCEL_LIMITED;
            }
            (bv, bw)
        };
        let c = &mut self.counts;
        c.clamped += u64::from(flags & flags::CLAMPED != 0);
        c.accel_limited += u64::from(flags & flags::ACCEL_LIMITED != 0);
        c.non_finite += u64::from(flags & flags::NON_FINITE != 0);
        c.stale += u64::from(flags & flags::STALE != 0);
        self.last = (v, w);
        SafeCommand {
            linear: v,
            angular: w,
            flags,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn stage() -> Safety {
        Safety::new(SafetyLimits {
            max_linear: 1.0,
            max_angular: 1.0,
            max_linear_step: 0.1,
            max_angular_step: 1.0,
        })
    }

    #[test]
    fn each_intervention_is_applied_flagged_and_counted() {
        let mut s = stage();
        let c = s.filter(0.05, 0.2, true);
        assert_eq!((c.linear, c.angular, c.flags), (0.05, 0.2, 0));
        let c = s.filter(5.0, 0.0, true);
        assert_eq!(c.flags, flags::CLAMPED | flags::ACCEL_LIMITED);
        assert!((c.linear - 0.15).abs() < 1e-12, "{c:?}");
        let c = s.filter(f64::NAN, 0.0, true);
        assert_eq!(
            (c.linear, c.angular, c.flags),
            (0.0, 0.0, flags::NON_FINITE)
        );
        let c = s.filter(0.05, f64::INFINITY, true);
        assert_eq!(c.flags, flags::NON_FINITE);
        let c = s.filter(0.05, 0.0, false);
        assert_eq!((c.linear, c.flags), (0.0, flags::STALE));
        assert_eq!(
            s.interventions(),
            Interventions {
                clamped: 1,
                accel_limited: 1,
                non_finite: 2,
                stale: 1
            }
        );
    }

    #[test]
    fn speed_rises_no_faster_than_the_bound() {
        let mut s = stage();
        let mut last = 0.0;
        for _ in 0..20 {
            let c = s.filter(1.0, 0.0, true);
            assert!(c.linear - last <= 0.1 + 1e-12);
            last = c.linear;
        }
        assert!((last - 1.0).abs() < 1e-9);
    }
}

//! The feedback controller: the reference code's carrot follower along a reference path.
//!
//! A carrot moves along the path in steps of normalised progress while the robot is within
//! reach of it. The robot steers at full angular speed toward it above a heading error of
//! `steer_saturation × ω_max × dt`, else proportionally; its speed rises smoothly toward the
//! limit while the heading error is small and halves otherwise. Past `brake_progress` it brakes
//! onto the last waypoint and is done on arriving there.

use heapless::Vec as FixedVec;
use nalgebra::{Point2, Vector2};
use robovln_config::Config;
use robovln_config::capacity::PATH_MAX_POINTS;

/// Waypoints a reference path may hold, fixed at build time.
pub const PATH_CAPACITY: usize = PATH_MAX_POINTS as usize;

/// A reference path: waypoints and their cumulative length, in fixed capacity.
#[derive(Debug, Clone, PartialEq)]
pub struct ReferencePath {
    points: FixedVec<Point2<f64>, PATH_CAPACITY>,
    along: FixedVec<f64, PATH_CAPACITY>,
}

/// A path that cannot be followed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum PathError {
    /// No waypoints.
    #[error("a reference path needs at least one waypoint")]
    Empty,
    /// More waypoints than the fixed capacity.
    #[error("a reference path of {0} waypoints exceeds the capacity of {PATH_CAPACITY}")]
    TooLong(usize),
    /// A waypoint is NaN or infinite.
    #[error("waypoint {0} is not finite")]
    NonFinite(usize),
}

impl ReferencePath {
    /// Copies the waypoints in.
    pub fn new(points: &[Point2<f64>]) -> Result<Self, PathError> {
        let mut path = Self {
            points: FixedVec::new(),
            along: FixedVec::new(),
        };
        path.set(points)?;
        Ok(path)
    }

    /// Replaces the waypoints without allocating.
    pub fn set(&mut self, points: &[Point2<f64>]) -> Result<(), PathError> {
        if points.is_empty() {
            return Err(PathError::Empty);
        }
        if points.len() > PATH_CAPACITY {
            return Err(PathError::TooLong(points.len()));
        }
        if let Some(i) = points
            .iter()
            .position(|p| !(p.x.is_finite() && p.y.is_finite()))
        {
            return Err(PathError::NonFinite(i));
        }
        self.points.clear();
        self.along.clear();
        let mut total = 0.0;
        for (i, p) in points.iter().enumerate() {
            if i > 0 {
                total += (p - points[i - 1]).norm();
            }
            // Capacity was checked above, so neither push can fail.
            let _ = self.points.push(*p);
            let _ = self.along.push(total);
        }
        Ok(())
    }

    /// Total length [m].
    pub fn length(&self) -> f64 {
        self.along.last().copied().unwrap_or(0.0)
    }

    /// The last waypoint.
    pub fn end(&self) -> Point2<f64> {
        self.points[self.points.len() - 1]
    }

    /// The point at normalised progress `s` in [0, 1].
    pub fn at(&self, s: f64) -> Point2<f64> {
        let d = s.clamp(0.0, 1.0) * self.length();
        let i = self
            .along
            .partition_point(|&a| a < d)
            .clamp(1, self.points.len().max(2) - 1);
        if self.points.len() == 1 {
            return self.points[0];
        }
        let (a, b) = (self.points[i - 1], self.points[i]);
        let seg = self.along[i] - self.along[i - 1];
        let t = if seg > 0.0 {
            (d - self.along[i - 1]) / seg
        } else {
            1.0
        };
        a + (b - a) * t.clamp(0.0, 1.0)
    }
}

/// The controller's fixed parameters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ControllerSpec {
    /// Reach of the carrot [m].
    pub reach_m: f64,
    /// Progress per carrot advance [fraction].
    pub step: f64,
    /// Heading error above which steering saturates [rad].
    pub saturation_rad: f64,
    /// Proportional steering gain [1/s].
    pub gain: f64,
    /// Heading error under which speed rises [rad].
    pub slow_heading_rad: f64,
    /// Share of the gap to the limit closed per tick.
    pub smoothing: f64,
    /// Progress past which the controller brakes onto the last waypoint.
    pub brake_progress: f64,
    /// Done within this distance of the last waypoint: half the carrot's reach [m].
    pub arrive_m: f64,
    /// Speed limits [m/s], [rad/s].
    pub v_max: f64,
    pub w_max: f64,
}

impl ControllerSpec {
    /// From `[controller]`, `[robot]` and the control period.
    pub fn from_config(cfg: &Config) -> Self {
        let c = &cfg.controller;
        let dt = 1.0 / cfg.timing.rate_hz;
        Self {
            reach_m: c.carrot_reach_m,
            step: c.carrot_step,
            saturation_rad: c.steer_saturation * cfg.robot.max_angular_radps * dt,
            gain: c.steer_gain,
            slow_heading_rad: c.slow_heading_rad,
            smoothing: c.speed_smoothing,
            brake_progress: c.brake_progress,
            arrive_m: c.carrot_reach_m / 2.0,
            v_max: cfg.robot.max_linear_mps,
            w_max: cfg.robot.max_angular_radps,
        }
    }
}

/// A command from the controller.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ControlOutput {
    /// Linear velocity [m/s].
    pub linear: f64,
    /// Angular velocity [rad/s].
    pub angular: f64,
    /// The last waypoint is reached.
    pub done: bool,
}

/// The controller's state along one path.
#[derive(Debug, Clone, PartialEq)]
pub struct FeedbackController {
    spec: ControllerSpec,
    path: ReferencePath,
    progress: f64,
    speed: f64,
}

impl FeedbackController {
    /// At the start of `path`.
    pub fn new(spec: ControllerSpec, path: ReferencePath) -> Self {
        Self {
            spec,
            path,
            progress: 0.0,
            speed: 0.0,
        }
    }

    /// Starts over on new waypoints, without allocating.
    pub fn restart(&mut self, points: &[Point2<f64>]) -> Result<(), PathError> {
        self.path.set(points)?;
        self.progress = 0.0;
        self.speed = 0.0;
        Ok(())
    }

    /// Normalised progress of the carrot.
    pub fn progress(&self) -> f64 {
        self.progress
    }

    /// One tick from the robot's pose.
    pub fn step(&mut self, position: &Point2<f64>, yaw: f64) -> ControlOutput {
        let s = self.spec;
        while self.progress < 1.0 && (self.path.at(self.progress) - position).norm() < s.reach_m {
            self.progress = (self.progress + s.step).min(1.0);
        }
        let braking = self.progress >= s.brake_progress;
        let target = if braking {
            self.path.end()
        } else {
            self.path.at(self.progress)
        };
        let to_end = (self.path.end() - position).norm();
        if braking && to_end <= s.arrive_m {
            self.speed = 0.0;
            return ControlOutput {
                linear: 0.0,
                angular: 0.0,
                done: true,
            };
        }
        let (angular, speed) = steer(&s, self.speed, heading_error(target - position, yaw));
        self.speed = speed;
        if braking {
            // Arrive rather than coast: no faster than the remaining distance per second.
            self.speed = self.speed.min(to_end);
        }
        ControlOutput {
            linear: self.speed,
            angular,
            done: false,
        }
    }
}

/// The controller's law on a tick it neither brakes nor arrives: the angular velocity for a
/// heading error `heading` [rad] toward its target, and the speed that follows `speed` [m/s].
pub fn steer(s: &ControllerSpec, speed: f64, heading: f64) -> (f64, f64) {
    let angular = if heading.abs() > s.saturation_rad {
        s.w_max.copysign(heading)
    } else {
        s.gain * heading
    };
    let speed = if heading.abs() < s.slow_heading_rad {
        speed + s.smoothing * (s.v_max - speed)
    } else {
        speed * 0.5
    };
    (angular, speed)
}

/// The angle from heading `yaw` to direction `d`, in (-π, π].
pub fn heading_error(d: Vector2<f64>, yaw: f64) -> f64 {
    let e = d.y.atan2(d.x) - yaw;
    e.sin().atan2(e.cos())
}

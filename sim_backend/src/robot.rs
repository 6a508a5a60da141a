//! The robot: a cylinder on unicycle kinematics that slides along what it touches.

use nalgebra::{Point2, Vector2};
use robovln_config::Config;

use crate::geom::BodyCollider;
use crate::nav::NavGrid;
use crate::{Scene, SimError};

/// The robot's fixed description.
#[derive(Debug, Clone, PartialEq)]
pub struct RobotSpec {
    /// Body radius [m].
    pub radius: f64,
    /// Body height [m].
    pub height: f64,
    /// Camera height above the floor [m].
    pub camera_height: f64,
    /// Linear speed limit [m/s].
    pub max_linear: f64,
    /// Angular speed limit [rad/s].
    pub max_angular: f64,
    /// Integration step [s].
    pub dt: f64,
    /// Geometry lower than this does not block the body [m].
    pub step_height: f64,
}

impl RobotSpec {
    /// The robot of a config: `[robot]`, the control period and the scene's step height.
    pub fn from_config(cfg: &Config) -> Self {
        Self {
            radius: cfg.robot.radius_m,
            height: cfg.robot.height_m,
            camera_height: cfg.robot.camera_height_m,
            max_linear: cfg.robot.max_linear_mps,
            max_angular: cfg.robot.max_angular_radps,
            dt: 1.0 / cfg.timing.rate_hz,
            step_height: cfg.scene.nav_step_height_m,
        }
    }
}

impl RobotSpec {
    /// The navigability grid of `scene` for this robot, with cells of `cell_m`.
    pub fn nav_grid(&self, scene: &Scene, cell_m: f64) -> Result<NavGrid, SimError> {
        NavGrid::build(scene, self.radius, self.height, self.step_height, cell_m)
    }
}

/// The robot's state: pose and the velocity it last moved with.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RobotState {
    /// Position on the floor [m].
    pub position: Point2<f64>,
    /// Heading, counter-clockwise from +x, in (-π, π] [rad].
    pub yaw: f64,
    /// Linear velocity applied on the last step [m/s].
    pub linear: f64,
    /// Angular velocity applied on the last step [rad/s].
    pub angular: f64,
    /// Whether the last step touched an obstacle.
    pub collided: bool,
}

impl RobotState {
    /// At rest at a pose.
    pub fn at(position: Point2<f64>, yaw: f64) -> Self {
        Self {
            position,
            yaw: wrap_angle(yaw),
            linear: 0.0,
            angular: 0.0,
            collided: false,
        }
    }

    /// Unit vector along the heading.
    pub fn forward(&self) -> Vector2<f64> {
        Vector2::new(self.yaw.cos(), self.yaw.sin())
    }
}

/// The robot in one scene: its spec and its collider, built once.
#[derive(Debug, Clone)]
pub struct Robot {
    /// The description.
    pub spec: RobotSpec,
    collider: BodyCollider,
}

impl Robot {
    /// Builds the collider for `scene`.
    pub fn new(spec: RobotSpec, scene: &Scene) -> Self {
        let collider = BodyCollider::new(scene, spec.radius, spec.height, spec.step_height);
        Self { spec, collider }
    }

    /// Whether the body centred at `p` touches an obstacle.
    pub fn collides(&self, p: &Point2<f64>) -> bool {
        self.collider.collides(p)
    }

    /// The exact mesh test alone, without the broad phase that lets [`Robot::collides`] skip it
    /// far from obstacles; the two always agree. `robovln bench sim` measures one against the
    /// other.
    pub fn collides_exactly(&self, p: &Point2<f64>) -> bool {
        self.collider.touches_mesh(p)
    }

    /// One explicit-Euler step of the unicycle with the command clamped to the limits: the
    /// position advances along the old heading, then the heading turns. A blocked move slides
    /// along the obstacle and flags the step.
    pub fn step(&self, state: &mut RobotState, linear: f64, angular: f64) {
        let v = clamp_finite(linear, self.spec.max_linear);
        let w = clamp_finite(angular, self.spec.max_angular);
        let target = state.position + state.forward() * (v * self.spec.dt);
        let (position, collided) = self.slide(state.position, target);
        state.position = position;
        state.yaw = wrap_angle(state.yaw + w * self.spec.dt);
        state.linear = v;
        state.angular = w;
        state.collided = collided;
    }

    /// Moves the body from `from` toward `to` in sub-steps of at most half its radius; a blocked
    /// sub-step keeps the part of its motion along the obstacle. Returns where the body ends
    /// and whether it touched anything. From a collision-free start it never ends in contact.
    pub fn slide(&self, from: Point2<f64>, to: Point2<f64>) -> (Point2<f64>, bool) {
        let total = to - from;
        let steps = (total.norm() / (0.5 * self.spec.radius)).ceil().max(1.0) as usize;
        let step = total / steps as f64;
        let mut at = from;
        let mut collided = false;
        for _ in 0..steps {
            let next = at + step;
            if !self.collides(&next) {
                at = next;
                continue;
            }
            collided = true;
            match self.slide_once(at, step) {
                Some(p) => at = p,
                None => break,
            }
        }
        (at, collided)
    }

    /// The best collision-free move along the obstacle for a blocked step, if any.
    fn slide_once(&self, at: Point2<f64>, step: Vector2<f64>) -> Option<Point2<f64>> {
        let along = self
            .collider
            .push_out(&(at + step))
            .map(|n| step - n * step.dot(&n));
        [
            along,
            Some(Vector2::new(step.x, 0.0)),
            Some(Vector2::new(0.0, step.y)),
        ]
        .into_iter()
        .flatten()
        .filter(|s| s.norm() > 1e-9)
        .map(|s| at + s)
        .find(|p| !self.collides(p))
    }
}

fn clamp_finite(value: f64, limit: f64) -> f64 {
    if value.is_finite() {
        value.clamp(-limit, limit)
    } else {
        0.0
    }
}

/// An angle in (-π, π].
pub fn wrap_angle(a: f64) -> f64 {
    let w = (a + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU) - std::f64::consts::PI;
    if w <= -std::f64::consts::PI {
        w + std::f64::consts::TAU
    } else {
        w
    }
}

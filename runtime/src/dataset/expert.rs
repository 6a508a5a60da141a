//! The expert: the feedback controller of `policy::rt` driving the real dynamics and collisions
//! along a path, with the oracle's high-level label at every step. The dataset build replays
//! every candidate episode with it, and keeps what it drove as the ground truth.

use nalgebra::Point2;
use robovln_config::Config;
use robovln_policy::rt::controller::{ControllerSpec, FeedbackController, ReferencePath};
use robovln_policy::rt::safety::{Safety, SafetyLimits};
use robovln_sim::nav::{GeodesicField, NavGrid};
use robovln_sim::oracle::{HighLevelAction, Oracle, OracleSpec};
use robovln_sim::robot::{Robot, RobotState};

/// The expert's fixed settings.
#[derive(Debug, Clone, Copy)]
pub struct ExpertSpec {
    /// The carrot follower.
    pub controller: ControllerSpec,
    /// The safety stage every command passes.
    pub safety: SafetyLimits,
    /// The high-level labels.
    pub oracle: OracleSpec,
    /// Steps before giving up (the episode limit).
    pub max_steps: u32,
    /// A step moving less than this counts as stuck [m].
    pub stuck_distance_m: f64,
}

impl ExpertSpec {
    /// From `[controller]`, `[robot]`, `[eval]` and `[dataset]`.
    pub fn from_config(cfg: &Config) -> Self {
        Self {
            controller: ControllerSpec::from_config(cfg),
            safety: SafetyLimits::from_config(cfg),
            oracle: oracle_spec(cfg),
            max_steps: cfg.eval.max_steps,
            stuck_distance_m: cfg.dataset.stuck_distance_m,
        }
    }
}

/// The oracle's settings: its defaults, with the stop phase's radius from
/// `dataset.oracle_stop_radius_m`.
pub fn oracle_spec(cfg: &Config) -> OracleSpec {
    OracleSpec {
        goal_radius_m: cfg.dataset.oracle_stop_radius_m,
        ..OracleSpec::default()
    }
}

/// What the expert drove. Entry `t` of each list belongs to step `t`: the pose before the
/// command, the command, the oracle's label. The last step is the stop, a zero command.
#[derive(Debug, Clone, PartialEq)]
pub struct ExpertTrack {
    /// Position before each step [m].
    pub locations: Vec<Point2<f64>>,
    /// Heading before each step [rad].
    pub headings: Vec<f64>,
    /// `[v, ω]` sent at each step, after the safety stage [m/s, rad/s].
    pub actions: Vec<[f64; 2]>,
    /// The oracle's label at each step; [`HighLevelAction::Stop`] from the expert's stop on.
    pub labels: Vec<HighLevelAction>,
    /// Steps that moved less than the stuck distance.
    pub stuck_steps: u32,
    /// Whether the controller arrived at the path's end within the step limit.
    pub arrived: bool,
    /// Steps on which the body touched an obstacle.
    pub collisions: u32,
}

impl ExpertTrack {
    /// Steps that moved forward.
    pub fn forward_steps(&self) -> u64 {
        self.actions.iter().filter(|a| a[0] > 0.0).count() as u64
    }
}

/// Drives the expert from `start` facing `yaw` along `path` toward the goal of `field`.
pub fn drive(
    robot: &Robot,
    grid: &NavGrid,
    field: &GeodesicField,
    spec: &ExpertSpec,
    path: &ReferencePath,
    start: Point2<f64>,
    yaw: f64,
) -> ExpertTrack {
    let mut controller = FeedbackController::new(spec.controller, path.clone());
    let mut safety = Safety::new(spec.safety);
    let oracle = Oracle::new(grid, field, spec.oracle);
    let mut state = RobotState::at(start, yaw);
    let mut track = ExpertTrack {
        locations: Vec::new(),
        headings: Vec::new(),
        actions: Vec::new(),
        labels: Vec::new(),
        stuck_steps: 0,
        arrived: false,
        collisions: 0,
    };
    let mut previous = None;
    for _ in 0..spec.max_steps {
        track.locations.push(state.position);
        track.headings.push(state.yaw);
        let out = controller.step(&state.position, state.yaw);
        if out.done {
            track.actions.push([0.0, 0.0]);
            track.labels.push(HighLevelAction::Stop);
            track.arrived = true;
            break;
        }
        let label = oracle.label(&state.position, state.yaw, previous);
        previous = Some(label);
        track.labels.push(label);
        let cmd = safety.filter(out.linear, out.angular, true);
        track.actions.push([cmd.linear, cmd.angular]);
        let before = state.position;
        robot.step(&mut state, cmd.linear, cmd.angular);
        if (state.position - before).norm() < spec.stuck_distance_m {
            track.stuck_steps += 1;
        }
        track.collisions += u32::from(state.collided);
    }
    track
}

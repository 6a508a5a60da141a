//! The world's step, timed as an episode drives it: an oracle query, then the robot's dynamics
//! and collision, with the robot following the oracle from goal to goal. No rendering.

use std::time::Instant;

use nalgebra::Point2;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use robovln_config::Config;
use robovln_sim::nav::{self, GeodesicField, NavGrid};
use robovln_sim::oracle::{HighLevelAction, Oracle};
use robovln_sim::robot::{Robot, RobotSpec, RobotState};
use robovln_sim::{Scene, SimError};

use super::Percentiles;

/// Goals the robot is sent between, drawn once per scene.
pub const GOALS: usize = 8;
/// A goal not reached in this many steps (a minute at 30 Hz) is given up for the next.
const PATIENCE_STEPS: usize = 1800;
/// Navigability builds timed per scene; the median is reported.
const BUILDS: usize = 5;

/// What one scene measured.
#[derive(Debug, Clone)]
pub struct SimReport {
    /// Triangles in the scene's mesh.
    pub triangles: usize,
    /// Median navigability build: occupancy grid, clearance and largest region [ms].
    pub navgrid_ms: f64,
    /// A whole step: oracle query, dynamics and collision.
    pub step: Percentiles,
    /// The oracle query alone.
    pub oracle: Percentiles,
    /// Dynamics and collision alone.
    pub physics: Percentiles,
    /// Dynamics and collision on the steps that touched an obstacle.
    pub physics_in_contact: Option<Percentiles>,
    /// One collision query at each visited position, with the broad phase.
    pub collision: Percentiles,
    /// The same queries by the exact mesh test alone: the baseline.
    pub collision_exact: Percentiles,
    /// Queries where the two disagreed; anything but 0 is a bug.
    pub collision_disagreements: usize,
    /// Goals reached / goals attempted.
    pub goals_reached: usize,
    pub goals_attempted: usize,
}

impl SimReport {
    /// Share of steps that touched an obstacle.
    pub fn contact_share(&self) -> f64 {
        self.physics_in_contact.map_or(0, |p| p.count) as f64 / self.step.count as f64
    }
}

/// Drives the robot through `steps` steps (at least one) of `scene` and times every part.
pub fn measure(scene: &Scene, cfg: &Config, steps: usize) -> Result<SimReport, SimError> {
    let steps = steps.max(1);
    let spec = RobotSpec::from_config(cfg);
    let no_floor = || SimError::NoNavigableFloor {
        scene: scene.name.clone(),
        radius_m: spec.radius,
    };
    let mut builds = Vec::with_capacity(BUILDS);
    let mut grid = None;
    for _ in 0..BUILDS {
        let t = Instant::now();
        grid = Some(spec.nav_grid(scene, cfg.scene.nav_cell_m)?);
        builds.push(t.elapsed().as_secs_f64() * 1e3);
    }
    builds.sort_by(f64::total_cmp);
    let grid = grid.ok_or_else(no_floor)?;
    let fields = goal_fields(&grid);
    let (start, yaw) = nav::spawn(scene, &grid).ok_or_else(no_floor)?;
    if fields.is_empty() {
        return Err(no_floor());
    }
    let robot = Robot::new(spec.clone(), scene);

    let mut state = RobotState::at(start, yaw);
    let (mut step_us, mut oracle_us, mut physics_us, mut contact_us) = (
        Vec::with_capacity(steps),
        Vec::with_capacity(steps),
        Vec::with_capacity(steps),
        Vec::new(),
    );
    let mut visited: Vec<Point2<f64>> = Vec::with_capacity(steps);
    let (mut goal, mut since_goal, mut reached, mut attempted) = (0, 0, 0, 1);
    let mut previous = None;
    // The oracle the run's config gives the expert and the demonstrations (its stop radius).
    let oracle = crate::dataset::expert::oracle_spec(cfg);
    let oracles: Vec<Oracle<'_>> = fields
        .iter()
        .map(|f| Oracle::new(&grid, f, oracle))
        .collect();
    for _ in 0..steps {
        let t0 = Instant::now();
        let label = oracles[goal].label(&state.position, state.yaw, previous);
        let t1 = Instant::now();
        let (v, w) = command(label, &spec);
        robot.step(&mut state, v, w);
        let t2 = Instant::now();
        let physics = (t2 - t1).as_secs_f64() * 1e6;
        step_us.push((t2 - t0).as_secs_f64() * 1e6);
        oracle_us.push((t1 - t0).as_secs_f64() * 1e6);
        physics_us.push(physics);
        if state.collided {
            contact_us.push(physics);
        }
        visited.push(state.position);
        since_goal += 1;
        previous = Some(label);
        if label == HighLevelAction::Stop || since_goal >= PATIENCE_STEPS {
            reached += usize::from(label == HighLevelAction::Stop);
            attempted += 1;
            goal = (goal + 1) % oracles.len();
            since_goal = 0;
            previous = None;
        }
    }

    let (mut broad_us, mut exact_us, mut disagreements) =
        (Vec::with_capacity(steps), Vec::with_capacity(steps), 0);
    for p in &visited {
        let t0 = Instant::now();
        let broad = std::hint::black_box(robot.collides(std::hint::black_box(p)));
        let t1 = Instant::now();
        let exact = std::hint::black_box(robot.collides_exactly(std::hint::black_box(p)));
        let t2 = Instant::now();
        broad_us.push((t1 - t0).as_secs_f64() * 1e6);
        exact_us.push((t2 - t1).as_secs_f64() * 1e6);
        disagreements += usize::from(broad != exact);
    }

    Ok(SimReport {
        triangles: scene.mesh.triangles.len(),
        navgrid_ms: builds[builds.len() / 2],
        step: Percentiles::of(&mut step_us).ok_or_else(no_floor)?,
        oracle: Percentiles::of(&mut oracle_us).ok_or_else(no_floor)?,
        physics: Percentiles::of(&mut physics_us).ok_or_else(no_floor)?,
        physics_in_contact: Percentiles::of(&mut contact_us),
        collision: Percentiles::of(&mut broad_us).ok_or_else(no_floor)?,
        collision_exact: Percentiles::of(&mut exact_us).ok_or_else(no_floor)?,
        collision_disagreements: disagreements,
        goals_reached: reached,
        goals_attempted: attempted,
    })
}

/// Geodesic fields toward goals drawn from the navigable cells with a fixed seed, so every run
/// drives the same route.
fn goal_fields(grid: &NavGrid) -> Vec<GeodesicField> {
    let cells: Vec<_> = grid.navigable_cells().collect();
    let mut rng = ChaCha8Rng::seed_from_u64(0);
    (0..GOALS)
        .filter_map(|_| {
            GeodesicField::toward(grid, &grid.centre(cells[rng.random_range(0..cells.len())]))
        })
        .collect()
}

/// A plain low-level stand-in: drive on forward, turn nearly in place on a turn, halt on stop.
fn command(label: HighLevelAction, spec: &RobotSpec) -> (f64, f64) {
    match label {
        HighLevelAction::Forward => (0.8 * spec.max_linear, 0.0),
        HighLevelAction::Left => (0.05, spec.max_angular),
        HighLevelAction::Right => (0.05, -spec.max_angular),
        HighLevelAction::Stop => (0.0, 0.0),
    }
}

//! The high-level oracle: a greedy geodesic follower that labels any continuous pose with the
//! discrete move (forward 0.25 m, or a 15° turn) that best closes the geodesic distance.

use nalgebra::{Point2, Vector2};

use crate::nav::{GeodesicField, NavGrid};

/// The four high-level sub-goals, numbered as the reference code numbers them.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[repr(u8)]
pub enum HighLevelAction {
    /// Move forward.
    Forward = 0,
    /// Turn left (counter-clockwise).
    Left = 1,
    /// Turn right (clockwise).
    Right = 2,
    /// The stop phase: the goal is reached.
    Stop = 3,
}

/// The oracle's fixed parameters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OracleSpec {
    /// Length of a forward move [m].
    pub forward_m: f64,
    /// Angle of a turn [rad].
    pub turn_rad: f64,
    /// Within this geodesic distance of the goal the oracle says stop [m].
    pub goal_radius_m: f64,
    /// Clearance below which a move is penalised, beyond the robot's radius [m].
    pub comfort_m: f64,
    /// Penalty per metre of clearance missing [m/m].
    pub closeness_weight: f64,
}

impl Default for OracleSpec {
    fn default() -> Self {
        Self {
            forward_m: 0.25,
            turn_rad: 15f64.to_radians(),
            goal_radius_m: 0.5,
            comfort_m: 0.15,
            closeness_weight: 0.5,
        }
    }
}

/// Scores below this mean the move is blocked.
const BLOCKED: f64 = -1e6;

/// Labels poses toward one goal.
#[derive(Debug)]
pub struct Oracle<'a> {
    grid: &'a NavGrid,
    field: &'a GeodesicField,
    spec: OracleSpec,
    /// `(k, cos kθ, sin kθ)` for every turn option k of θ = one turn, from a half turn right to
    /// a half turn left, so a query rotates its heading instead of calling the trigonometry.
    turns: Vec<(i32, f64, f64)>,
}

impl<'a> Oracle<'a> {
    /// An oracle over a grid and the goal's field.
    pub fn new(grid: &'a NavGrid, field: &'a GeodesicField, spec: OracleSpec) -> Self {
        let half_turn = (std::f64::consts::PI / spec.turn_rad).round() as i32;
        let turns = (-half_turn..=half_turn)
            .map(|k| {
                let (sin, cos) = (f64::from(k) * spec.turn_rad).sin_cos();
                (k, cos, sin)
            })
            .collect();
        Self {
            grid,
            field,
            spec,
            turns,
        }
    }

    /// The label at a pose. Every option "turn k × 15°, then move forward" is scored by the
    /// geodesic distance it gains, less a penalty for ending close to obstacles; a blocked move
    /// scores lowest. The best option's first move is the label: forward when k = 0 (or when
    /// going straight on scores within one turn's worth of it), else the turn toward it. `previous` guards against thrashing: a turn is never reversed by the next
    /// label, the robot keeps turning until forward is best.
    pub fn label(
        &self,
        position: &Point2<f64>,
        yaw: f64,
        previous: Option<HighLevelAction>,
    ) -> HighLevelAction {
        let here = self.field.at(self.grid, position);
        if here <= self.spec.goal_radius_m {
            return HighLevelAction::Stop;
        }
        // Clearance is a distance bound between cell centres, so with this much of it every
        // cell within a forward move of here is free, and connected to here: no option can be
        // blocked and none needs its path walked.
        let open = self.grid.is_navigable_at(position)
            && self.grid.clearance_at(position)
                > self.grid.radius
                    + self.spec.forward_m
                    + self.grid.cell * std::f64::consts::SQRT_2;
        let (sin, cos) = yaw.sin_cos();
        let mut best = (f64::NEG_INFINITY, 0i32);
        let mut forward = f64::NEG_INFINITY;
        for &(k, cos_k, sin_k) in &self.turns {
            let heading = Vector2::new(cos * cos_k - sin * sin_k, sin * cos_k + cos * sin_k);
            let score = self.score(position, heading, open);
            if k == 0 {
                forward = score;
            }
            let better = score > best.0 + 1e-9
                || ((score - best.0).abs() <= 1e-9 && prefer(k, best.1, previous));
            if better {
                best = (score, k);
            }
        }
        if best.0 <= BLOCKED {
            // Boxed in: turning in place is always possible, and opens other headings.
            return match previous {
                Some(HighLevelAction::Right) => HighLevelAction::Right,
                _ => HighLevelAction::Left,
            };
        }
        // Forward stays the label while it is within one turn of the best heading: a turn
        // costs an action of its own, so a discrete follower (Habitat's greedy one) goes on
        // forward rather than turning for a gain smaller than a turn's worth.
        let forward_tolerance = self.spec.forward_m * (1.0 - self.spec.turn_rad.cos()) + 1e-9;
        let choice = match best.1 {
            _ if forward > BLOCKED && forward >= best.0 - forward_tolerance => {
                HighLevelAction::Forward
            }
            0 => HighLevelAction::Forward,
            k if k > 0 => HighLevelAction::Left,
            _ => HighLevelAction::Right,
        };
        match (previous, choice) {
            (Some(HighLevelAction::Left), HighLevelAction::Right) => HighLevelAction::Left,
            (Some(HighLevelAction::Right), HighLevelAction::Left) => HighLevelAction::Right,
            _ => choice,
        }
    }

    /// How good a forward move along the unit vector `dir` is: the geodesic distance it leaves
    /// (less is better, so the ranking is the geodesic gain's), less the closeness penalty.
    ///
    /// The path is walked in half-cell samples unless the caller knows it is `open`. A path
    /// that is on the navigable area may not leave it. A pose off it (a controller can drift a
    /// little out) may move only away from obstacles until it is back on.
    fn score(&self, from: &Point2<f64>, dir: Vector2<f64>, open: bool) -> f64 {
        let to = from + dir * self.spec.forward_m;
        if !open {
            let samples = (self.spec.forward_m / (0.5 * self.grid.cell)).ceil() as usize;
            let step = (to - from) / samples as f64;
            let mut on_area = self.grid.is_navigable_at(from);
            let mut clearance = self.grid.clearance_at(from);
            let mut p = *from;
            for _ in 0..samples {
                p += step;
                if self.grid.is_navigable_at(&p) {
                    on_area = true;
                    continue;
                }
                let c = self.grid.clearance_at(&p);
                if on_area || c < clearance {
                    return BLOCKED;
                }
                clearance = c;
            }
        }
        let there = self.field.at(self.grid, &to);
        if !there.is_finite() {
            return BLOCKED;
        }
        let wanted = self.grid.radius + self.spec.comfort_m;
        let missing = (wanted - self.grid.clearance_at(&to)).max(0.0);
        -there - self.spec.closeness_weight * missing
    }
}

/// Between two equally good options, the smaller turn; between left and right of the same
/// size, the direction already turning, else left.
fn prefer(k: i32, incumbent: i32, previous: Option<HighLevelAction>) -> bool {
    if k.abs() != incumbent.abs() {
        return k.abs() < incumbent.abs();
    }
    match previous {
        Some(HighLevelAction::Right) => k < incumbent,
        _ => k > incumbent,
    }
}

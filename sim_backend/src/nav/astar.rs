use std::cmp::Ordering;
use std::collections::BinaryHeap;

use nalgebra::Point2;

use super::grid::{Cell, NavGrid};

/// A shortest path over the grid.
#[derive(Debug, Clone, PartialEq)]
pub struct GridPath {
    /// Cells from start to goal, both included.
    pub cells: Vec<Cell>,
    /// Their centres [m].
    pub points: Vec<Point2<f64>>,
    /// Length along the cells [m].
    pub length_m: f64,
}

#[derive(Debug, PartialEq)]
struct Open(f64, f64, Cell);

impl Eq for Open {}

impl Ord for Open {
    fn cmp(&self, other: &Self) -> Ordering {
        // Smallest estimate first; among equals the one furthest along, then by cell.
        other
            .0
            .total_cmp(&self.0)
            .then_with(|| self.1.total_cmp(&other.1))
            .then_with(|| other.2.cmp(&self.2))
    }
}

impl PartialOrd for Open {
    fn partial_cmp(&self, other: &Self) -> Option<Ordering> {
        Some(self.cmp(other))
    }
}

/// A* from the navigable cell nearest `start` to the one nearest `goal` (each within 1 m), with
/// the octile heuristic; `None` when either is off the navigable area.
pub fn astar(grid: &NavGrid, start: &Point2<f64>, goal: &Point2<f64>) -> Option<GridPath> {
    astar_with_margin(grid, start, goal, 0.0)
}

/// A* that keeps away from obstacles where it can: a move into a cell whose clearance beyond
/// the robot's radius is under `margin_m` costs up to twice its length, in proportion to what
/// is missing. A path through a door then runs through its middle, and along a room away from
/// its walls, as a person would walk it. [`GridPath::length_m`] is still the plain length.
pub fn astar_with_margin(
    grid: &NavGrid,
    start: &Point2<f64>,
    goal: &Point2<f64>,
    margin_m: f64,
) -> Option<GridPath> {
    let s = grid.nearest_navigable(start, 1.0)?;
    let g = grid.nearest_navigable(goal, 1.0)?;
    // Every move costs at least its length, so the octile distance stays admissible.
    let h = |c: Cell| {
        let dx = c.0.abs_diff(g.0) as f64;
        let dy = c.1.abs_diff(g.1) as f64;
        (dx.max(dy) + (std::f64::consts::SQRT_2 - 1.0) * dx.min(dy)) * grid.cell
    };
    let penalty = |i: usize| {
        if margin_m <= 0.0 {
            return 1.0;
        }
        let spare = f64::from(grid.clearance[i]) - grid.radius;
        1.0 + ((margin_m - spare) / margin_m).clamp(0.0, 1.0)
    };
    let n = grid.width * grid.height;
    let mut cost = vec![f64::INFINITY; n];
    let mut length = vec![f64::INFINITY; n];
    let mut parent = vec![usize::MAX; n];
    let mut open = BinaryHeap::new();
    cost[grid.index(s)] = 0.0;
    length[grid.index(s)] = 0.0;
    open.push(Open(h(s), 0.0, s));
    while let Some(Open(_, d, c)) = open.pop() {
        if c == g {
            break;
        }
        let ci = grid.index(c);
        if d > cost[ci] {
            continue;
        }
        for (next, steps) in grid.moves(&grid.navigable, c) {
            let i = grid.index(next);
            let nd = d + steps * grid.cell * penalty(i);
            if nd < cost[i] {
                cost[i] = nd;
                length[i] = length[ci] + steps * grid.cell;
                parent[i] = ci;
                open.push(Open(nd + h(next), nd, next));
            }
        }
    }
    let length_m = length[grid.index(g)];
    if !length_m.is_finite() {
        return None;
    }
    let mut cells = vec![g];
    let mut at = grid.index(g);
    while parent[at] != usize::MAX {
        at = parent[at];
        cells.push((at % grid.width, at / grid.width));
    }
    cells.reverse();
    let points = cells.iter().map(|&c| grid.centre(c)).collect();
    Some(GridPath {
        cells,
        points,
        length_m,
    })
}

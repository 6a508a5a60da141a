use std::cmp::Ordering;
use std::collections::BinaryHeap;

use nalgebra::Point2;

use super::grid::{Cell, NavGrid};

/// Geodesic distance from every navigable cell to one goal, over the grid's 8-connected moves
/// without corner cutting [m]; infinite where the goal cannot be reached.
#[derive(Debug, Clone)]
pub struct GeodesicField {
    /// The goal's cell.
    pub goal: Cell,
    distance: Vec<f64>,
}

/// A heap entry ordered so the nearest pops first, ties by cell for determinism.
#[derive(Debug, PartialEq)]
struct Frontier(f64, Cell);

impl Eq for Frontier {}

impl Ord for Frontier {
    fn cmp(&self, other: &Self) -> Ordering {
        other
            .0
            .total_cmp(&self.0)
            .then_with(|| other.1.cmp(&self.1))
    }
}

impl PartialOrd for Frontier {
    fn partial_cmp(&self, other: &Self) -> Option<Ordering> {
        Some(self.cmp(other))
    }
}

impl GeodesicField {
    /// The field toward the navigable cell nearest `goal` (within 1 m); `None` if there is none.
    pub fn toward(grid: &NavGrid, goal: &Point2<f64>) -> Option<Self> {
        let goal = grid.nearest_navigable(goal, 1.0)?;
        let mut distance = vec![f64::INFINITY; grid.width * grid.height];
        let mut heap = BinaryHeap::new();
        distance[grid.index(goal)] = 0.0;
        heap.push(Frontier(0.0, goal));
        while let Some(Frontier(d, c)) = heap.pop() {
            if d > distance[grid.index(c)] {
                continue;
            }
            for (next, steps) in grid.moves(&grid.navigable, c) {
                let nd = d + steps * grid.cell;
                let i = grid.index(next);
                if nd < distance[i] {
                    distance[i] = nd;
                    heap.push(Frontier(nd, next));
                }
            }
        }
        Some(Self { goal, distance })
    }

    /// Where a robot at `from` heads on its shortest path to the goal: the first cell, going
    /// down the field from the navigable cell nearest `from` (within 1 m), at least `reach_m`
    /// from it in a straight line, or the goal's cell if it comes first. `None` off the
    /// navigable area or where the goal cannot be reached.
    pub fn carrot(&self, grid: &NavGrid, from: &Point2<f64>, reach_m: f64) -> Option<Point2<f64>> {
        let mut c = grid.nearest_navigable(from, 1.0)?;
        if !self.at_cell(grid, c).is_finite() {
            return None;
        }
        while c != self.goal && (grid.centre(c) - from).norm() < reach_m {
            let here = self.at_cell(grid, c);
            let next = grid
                .moves(&grid.navigable, c)
                .map(|(n, _)| (self.at_cell(grid, n), n))
                .filter(|(d, _)| *d < here)
                .min_by(|a, b| a.0.total_cmp(&b.0).then_with(|| a.1.cmp(&b.1)));
            match next {
                Some((_, n)) => c = n,
                None => break,
            }
        }
        Some(grid.centre(c))
    }

    /// Distance from a cell's centre [m].
    pub fn at_cell(&self, grid: &NavGrid, c: Cell) -> f64 {
        self.distance[grid.index(c)]
    }

    /// Distance from any world point: through the best navigable cell of the 3×3 block around
    /// it, adding the straight step to that cell's centre [m]; infinite more than 1 m off the
    /// navigable area.
    pub fn at(&self, grid: &NavGrid, p: &Point2<f64>) -> f64 {
        let Some((cx, cy)) = grid.cell_of(p) else {
            return f64::INFINITY;
        };
        let mut best = f64::INFINITY;
        for y in cy.saturating_sub(1)..=(cy + 1).min(grid.height - 1) {
            for x in cx.saturating_sub(1)..=(cx + 1).min(grid.width - 1) {
                let d = self.distance[grid.index((x, y))];
                // The straight step only adds, so a cell already no better is skipped before its
                // square root; infinite distances fail the test too.
                if d < best {
                    best = best.min(d + (grid.centre((x, y)) - p).norm());
                }
            }
        }
        if best.is_finite() {
            return best;
        }
        // Off the navigable area (a body pressed against a wall can be): through the nearest
        // navigable cell.
        grid.nearest_navigable(p, 1.0).map_or(f64::INFINITY, |c| {
            self.distance[grid.index(c)] + (grid.centre(c) - p).norm()
        })
    }
}

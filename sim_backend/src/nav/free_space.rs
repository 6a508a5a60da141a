//! The collider's broad phase: where a body certainly touches nothing, so the exact mesh test
//! can be skipped. Most steps of an episode are far from every obstacle.

use nalgebra::{Point2, Vector2};

use super::NavGrid;
use super::edt::squared_distance;
use super::grid::Frame;
use crate::Scene;

/// Cells of this side [m]: fine enough that the area near obstacles stays thin.
const CELL_M: f64 = 0.05;
/// Kept on top of the radius for the f32 mesh and the exact test's tolerance [m].
const MARGIN_M: f64 = 1e-3;

/// Cells whose every point lies farther than the body's radius from all geometry in the
/// body's height slab.
#[derive(Debug, Clone)]
pub struct FreeSpace {
    frame: Option<Frame>,
    /// Lower bound of the distance from anywhere in each cell to the nearest geometry [m].
    distance: Vec<f32>,
    radius: f64,
}

impl FreeSpace {
    /// For a body of `radius` spanning heights `z_lo..z_hi`.
    pub fn new(scene: &Scene, radius: f64, z_lo: f64, z_hi: f64) -> Self {
        let Some(frame) = Frame::over(scene, CELL_M) else {
            return Self {
                frame: None,
                distance: Vec::new(),
                radius,
            };
        };
        let seed: Vec<bool> = frame
            .touched_cells(scene, z_lo, z_hi)
            .iter()
            .map(|&o| o != NavGrid::NO_OCCUPANT)
            .collect();
        // An obstacle lies somewhere in its seed cell and the point somewhere in its own: the
        // centre distance less a full cell diagonal bounds their distance from below.
        let diagonal = CELL_M * std::f64::consts::SQRT_2;
        let distance = squared_distance(&seed, frame.width, frame.height)
            .iter()
            .map(|&d2| (d2.sqrt() * CELL_M - diagonal) as f32)
            .collect();
        Self {
            frame: Some(frame),
            distance,
            radius,
        }
    }

    fn distance_at(&self, frame: &Frame, (x, y): (usize, usize)) -> f64 {
        f64::from(self.distance[y * frame.width + x])
    }

    /// Whether a body centred at `p` certainly touches nothing; `false` means "test exactly".
    pub fn certainly_free(&self, p: &Point2<f64>) -> bool {
        self.frame
            .as_ref()
            .and_then(|f| {
                f.cell_of(p)
                    .map(|c| self.distance_at(f, c) > self.radius + MARGIN_M)
            })
            .unwrap_or(false)
    }

    /// The floor-plane direction away from the nearest geometry at `p`: the distance field's
    /// gradient by central differences, if it has one there. Cheap next to an exact contact
    /// query on a dense mesh, and only a hint: the collider checks every move it suggests.
    pub fn away_from_obstacles(&self, p: &Point2<f64>) -> Option<Vector2<f64>> {
        let f = self.frame.as_ref()?;
        let (x, y) = f.cell_of(p)?;
        if x == 0 || y == 0 || x + 1 >= f.width || y + 1 >= f.height {
            return None;
        }
        let g = Vector2::new(
            self.distance_at(f, (x + 1, y)) - self.distance_at(f, (x - 1, y)),
            self.distance_at(f, (x, y + 1)) - self.distance_at(f, (x, y - 1)),
        );
        (g.norm() > 1e-9).then(|| g.normalize())
    }
}

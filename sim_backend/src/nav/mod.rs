//! Navigability: where the robot's centre may be, how far it is from there to a goal, and the
//! shortest way.

mod astar;
mod edt;
mod field;
mod free_space;
mod grid;
mod raster;

pub use astar::{GridPath, astar, astar_with_margin};
pub use field::GeodesicField;
pub(crate) use free_space::FreeSpace;
pub use grid::{Cell, NavGrid};

use nalgebra::Point2;

use crate::Scene;

/// A navigable start pose `(position, yaw)` in the scene's largest room: the cell there with the
/// most clearance, ties broken toward the room's centroid. When that room holds no navigable
/// cell (or the scene has no rooms), the clearest navigable cell anywhere. Facing +x.
pub fn spawn(scene: &Scene, grid: &NavGrid) -> Option<(Point2<f64>, f64)> {
    let room = scene
        .rooms
        .iter()
        .max_by(|a, b| a.area().total_cmp(&b.area()));
    let target = room.map_or(grid.origin, |r| r.centroid());
    let clearest = |in_room: bool| {
        grid.navigable_cells()
            .filter(|&c| !in_room || room.is_some_and(|r| r.contains(&grid.centre(c))))
            .map(|c| {
                (
                    grid.clearance[grid.index(c)],
                    -(grid.centre(c) - target).norm(),
                    c,
                )
            })
            .max_by(|a, b| a.0.total_cmp(&b.0).then(a.1.total_cmp(&b.1)))
            .map(|(_, _, c)| (grid.centre(c), 0.0))
    };
    clearest(true).or_else(|| clearest(false))
}

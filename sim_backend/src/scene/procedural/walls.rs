//! Walls of a procedural house: along every cell side, outer walls once, walls between rooms
//! once, none between two cells of one room, with the door openings cut.

use nalgebra::Point2;

use super::doors::PlacedDoor;
use super::plan::{Plan, Shared};
use crate::scene::STRUCTURE_ID;
use crate::scene::build::{MeshBuilder, Opening};

/// Height of door openings [m].
const DOOR_HEIGHT: f64 = 2.1;

/// Wall geometry: thickness and height [m].
#[derive(Debug, Clone, Copy)]
pub struct WallSpec {
    pub thickness: f64,
    pub height: f64,
}

/// Builds every wall of `plan`, each in the paint of the room of the cell that builds it.
/// Each wall runs half a thickness past its ends so corners close.
pub fn build(
    b: &mut MeshBuilder,
    plan: &Plan,
    walls: &[Shared],
    doors: &[PlacedDoor],
    paints: &[[u8; 3]],
    spec: WallSpec,
) {
    for (i, r) in plan.cells.iter().enumerate() {
        // (axis, fixed, lo, hi): the four sides.
        let sides = [
            (1, r.y0, r.x0, r.x1),
            (1, r.y1, r.x0, r.x1),
            (0, r.x0, r.y0, r.y1),
            (0, r.x1, r.y0, r.y1),
        ];
        for (axis, fixed, lo, hi) in sides {
            for (slo, shi, other) in spans(walls, i, axis, fixed, lo, hi) {
                // A shared wall is built by the lower-numbered cell; none inside a room.
                if other.is_some_and(|j| j < i || plan.room_of[j] == plan.room_of[i]) {
                    continue;
                }
                let openings = openings_on(doors, i, other, axis, fixed, slo, shi, spec);
                let point = |along: f64| {
                    if axis == 0 {
                        Point2::new(fixed, along)
                    } else {
                        Point2::new(along, fixed)
                    }
                };
                let t = spec.thickness;
                b.wall(
                    point(slo - t / 2.0),
                    point(shi + t / 2.0),
                    t,
                    0.0,
                    spec.height,
                    &openings,
                    paints[plan.room_of[i]],
                    STRUCTURE_ID,
                );
            }
        }
    }
}

/// The stretches of one cell side, each with the cell beyond it, or `None` outside.
fn spans(
    walls: &[Shared],
    i: usize,
    axis: usize,
    fixed: f64,
    lo: f64,
    hi: f64,
) -> Vec<(f64, f64, Option<usize>)> {
    let mut covered: Vec<(f64, f64, Option<usize>)> = walls
        .iter()
        .filter(|s| (s.a == i || s.b == i) && s.axis == axis && (s.fixed - fixed).abs() < 1e-6)
        .map(|s| (s.lo, s.hi, Some(if s.a == i { s.b } else { s.a })))
        .collect();
    covered.retain(|c| c.1 > lo + 1e-6 && c.0 < hi - 1e-6);
    covered.sort_by(|x, y| x.0.total_cmp(&y.0));
    let mut at = lo;
    let mut out = Vec::new();
    for &(clo, chi, other) in &covered {
        if clo > at + 1e-6 {
            out.push((at, clo, None));
        }
        out.push((clo.max(at), chi.min(hi), other));
        at = at.max(chi);
    }
    if hi > at + 1e-6 {
        out.push((at, hi, None));
    }
    out
}

/// The door openings on the stretch `slo..shi` between cell `i` and `other`, measured from the
/// wall's start half a thickness before `slo`.
#[allow(clippy::too_many_arguments)]
fn openings_on(
    doors: &[PlacedDoor],
    i: usize,
    other: Option<usize>,
    axis: usize,
    fixed: f64,
    slo: f64,
    shi: f64,
    spec: WallSpec,
) -> Vec<Opening> {
    let Some(j) = other else {
        return Vec::new();
    };
    let start = slo - spec.thickness / 2.0;
    doors
        .iter()
        .filter(|d| d.cells == [i, j] || d.cells == [j, i])
        .filter(|d| d.axis == axis && (d.fixed - fixed).abs() < 1e-6)
        .filter_map(|d| {
            let along = if axis == 0 {
                d.door.position.y
            } else {
                d.door.position.x
            };
            (along > slo && along < shi).then(|| Opening {
                from: along - d.door.width / 2.0 - start,
                to: along + d.door.width / 2.0 - start,
                bottom: 0.0,
                top: DOOR_HEIGHT.min(spec.height),
            })
        })
        .collect()
}

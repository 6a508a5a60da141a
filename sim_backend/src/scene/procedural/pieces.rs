//! Furniture of procedural houses: each category's size and its shape in parts, so tables and
//! chairs stand on legs over free floor, beds and sofas have backs, and plants overhang their
//! pots, as real furniture meshes do.

use nalgebra::Point3;

use super::plan::Rect;
use crate::scene::build::MeshBuilder;

/// How a piece is built.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Shape {
    /// One box.
    Solid,
    /// A top on four legs.
    Table,
    /// A seat on four legs and a back.
    Chair,
    /// A mattress on short legs and a headboard.
    Bed,
    /// A seat, a back and two arms.
    Sofa,
    /// A pot and wider foliage above it.
    Plant,
    /// A top on two side panels.
    Desk,
    /// A base, a pole and a shade wider than the base.
    Lamp,
}

/// A furniture category: its size ranges and its shape.
#[derive(Debug)]
pub struct Piece {
    pub category: &'static str,
    /// Along the wall [m].
    pub width: (f64, f64),
    /// Out from the wall [m].
    pub depth: f64,
    pub height: f64,
    pub shape: Shape,
}

const fn piece(
    category: &'static str,
    width: (f64, f64),
    depth: f64,
    height: f64,
    shape: Shape,
) -> Piece {
    Piece {
        category,
        width,
        depth,
        height,
        shape,
    }
}

pub const CATALOGUE: [Piece; 25] = [
    piece("bed", (1.4, 1.8), 2.0, 1.0, Shape::Bed),
    piece("nightstand", (0.45, 0.5), 0.4, 0.55, Shape::Solid),
    piece("wardrobe", (1.0, 1.6), 0.6, 2.0, Shape::Solid),
    piece("dresser", (0.9, 1.2), 0.5, 0.85, Shape::Solid),
    piece("sofa", (1.8, 2.3), 0.9, 0.85, Shape::Sofa),
    piece("armchair", (0.8, 0.9), 0.85, 0.85, Shape::Sofa),
    piece("tv stand", (1.2, 1.6), 0.45, 0.5, Shape::Solid),
    piece("bookshelf", (0.8, 1.2), 0.35, 1.9, Shape::Solid),
    piece("plant", (0.4, 0.5), 0.45, 1.1, Shape::Plant),
    piece("table", (1.2, 1.6), 0.8, 0.75, Shape::Table),
    piece("coffee table", (0.9, 1.2), 0.55, 0.45, Shape::Table),
    piece("chair", (0.45, 0.5), 0.45, 0.9, Shape::Chair),
    piece("fridge", (0.7, 0.75), 0.7, 1.8, Shape::Solid),
    piece("stove", (0.6, 0.65), 0.6, 0.9, Shape::Solid),
    piece("cabinet", (0.8, 1.2), 0.5, 0.9, Shape::Solid),
    piece("sink", (0.6, 0.7), 0.5, 0.85, Shape::Solid),
    piece("toilet", (0.45, 0.5), 0.7, 0.75, Shape::Solid),
    piece("bathtub", (1.6, 1.7), 0.75, 0.55, Shape::Solid),
    piece("desk", (1.2, 1.5), 0.7, 0.75, Shape::Desk),
    piece("floor lamp", (0.35, 0.4), 0.35, 1.6, Shape::Lamp),
    piece("side table", (0.4, 0.5), 0.4, 0.55, Shape::Table),
    piece("stool", (0.35, 0.4), 0.35, 0.65, Shape::Table),
    piece("chest", (0.8, 1.0), 0.45, 0.5, Shape::Solid),
    piece("washing machine", (0.6, 0.6), 0.6, 0.85, Shape::Solid),
    piece("shower", (0.8, 0.9), 0.8, 2.0, Shape::Solid),
];

/// The catalogue entry of a category.
pub fn find(category: &str) -> Option<&'static Piece> {
    CATALOGUE.iter().find(|p| p.category == category)
}

/// Which side of its footprint a piece backs onto: 0 the low-y side, 1 the high-y side, 2 the
/// low-x side, 3 the high-x side.
pub type Back = usize;

const LEG: f64 = 0.05;
const TOP: f64 = 0.04;

/// Emits `shape` filling footprint `f` up to `height`, its back on side `back`.
pub fn emit(
    b: &mut MeshBuilder,
    shape: Shape,
    f: &Rect,
    height: f64,
    back: Back,
    colour: [u8; 3],
    id: u32,
) {
    let mut part = |r: Rect, z0: f64, z1: f64| {
        b.aabb(
            Point3::new(r.x0, r.y0, z0),
            Point3::new(r.x1, r.y1, z1),
            colour,
            id,
        );
    };
    match shape {
        Shape::Solid => part(*f, 0.0, height),
        Shape::Table => {
            part(*f, height - TOP, height);
            for leg in legs(f, 0.04) {
                part(leg, 0.0, height - TOP);
            }
        }
        Shape::Chair => {
            let seat = 0.45;
            part(*f, seat - TOP, seat);
            for leg in legs(f, 0.02) {
                part(leg, 0.0, seat - TOP);
            }
            part(strip(f, back, 0.06), seat, height);
        }
        Shape::Bed => {
            let mattress = 0.55;
            part(*f, 0.2, mattress);
            for leg in legs(f, 0.03) {
                part(leg, 0.0, 0.2);
            }
            part(strip(f, back, 0.08), mattress, height);
        }
        Shape::Sofa => {
            let seat = 0.42;
            part(*f, 0.08, seat);
            part(strip(f, back, 0.2), seat, height);
            for arm in arms(f, back, 0.15) {
                part(arm, seat, seat + 0.2);
            }
        }
        Shape::Plant => {
            let pot = f.shrunk(f.width().min(f.depth()) * 0.2);
            part(pot, 0.0, 0.35);
            part(*f, 0.35, height);
        }
        Shape::Lamp => {
            let (cx, cy) = ((f.x0 + f.x1) / 2.0, (f.y0 + f.y1) / 2.0);
            let base = Rect::around(nalgebra::Point2::new(cx, cy), 0.12);
            let pole = Rect::around(nalgebra::Point2::new(cx, cy), 0.015);
            part(base, 0.0, 0.03);
            part(pole, 0.03, height - 0.3);
            part(*f, height - 0.3, height);
        }
        Shape::Desk => {
            part(*f, height - TOP, height);
            for side in arms(f, back, 0.04) {
                part(side, 0.0, height - TOP);
            }
        }
    }
}

/// Four legs `LEG` square, `inset` from the footprint's corners.
fn legs(f: &Rect, inset: f64) -> [Rect; 4] {
    let (xa, xb) = (f.x0 + inset, f.x1 - inset - LEG);
    let (ya, yb) = (f.y0 + inset, f.y1 - inset - LEG);
    [(xa, ya), (xb, ya), (xa, yb), (xb, yb)].map(|(x, y)| Rect {
        x0: x,
        y0: y,
        x1: x + LEG,
        y1: y + LEG,
    })
}

/// The strip `depth` deep along side `back` of the footprint.
fn strip(f: &Rect, back: Back, depth: f64) -> Rect {
    match back {
        0 => Rect {
            y1: f.y0 + depth,
            ..*f
        },
        1 => Rect {
            y0: f.y1 - depth,
            ..*f
        },
        2 => Rect {
            x1: f.x0 + depth,
            ..*f
        },
        _ => Rect {
            x0: f.x1 - depth,
            ..*f
        },
    }
}

/// The two strips `depth` wide at the ends of the footprint, square to its back.
fn arms(f: &Rect, back: Back, depth: f64) -> [Rect; 2] {
    if back < 2 {
        [strip(f, 2, depth), strip(f, 3, depth)]
    } else {
        [strip(f, 0, depth), strip(f, 1, depth)]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_table_leaves_the_floor_under_its_top_free() {
        let mut b = MeshBuilder::new();
        let f = Rect {
            x0: 0.0,
            y0: 0.0,
            x1: 1.2,
            y1: 0.8,
        };
        emit(&mut b, Shape::Table, &f, 0.75, 0, [1, 2, 3], 1);
        let mesh = b.finish();
        // A point under the middle of the top, low down, lies in no part.
        let inside_a_part = (0..mesh.triangles.len() / 12).any(|k| {
            let part = &mesh.vertices[k * 36..k * 36 + 36];
            let lo = part.iter().fold([f32::MAX; 3], |m, v| {
                [m[0].min(v.x), m[1].min(v.y), m[2].min(v.z)]
            });
            let hi = part.iter().fold([f32::MIN; 3], |m, v| {
                [m[0].max(v.x), m[1].max(v.y), m[2].max(v.z)]
            });
            let p = [0.6f32, 0.4, 0.3];
            (0..3).all(|a| p[a] >= lo[a] && p[a] <= hi[a])
        });
        assert!(!inside_a_part);
        assert_eq!(mesh.triangles.len(), 5 * 12, "a top and four legs");
        let top = mesh.vertices.iter().map(|v| v.z).fold(0.0f32, f32::max);
        assert!((top - 0.75).abs() < 1e-6);
    }
}

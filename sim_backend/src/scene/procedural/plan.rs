//! The floor plan of a procedural house: axis-aligned cells from recursive splits, grouped into
//! rooms. A room of two cells is L-shaped; a corridor is a long thin cell the rooms open onto.

use nalgebra::Point2;
use rand::{RngExt, seq::SliceRandom};
use rand_chacha::ChaCha8Rng;

/// Shortest side of a room cell [m].
pub const MIN_SIDE: f64 = 2.1;
/// Width range of a corridor [m].
const CORRIDOR_WIDTH: (f64, f64) = (1.2, 1.5);
/// Shortest stretch two cells of one L-shaped room share [m].
const MIN_L_OPENING: f64 = 1.8;

/// An axis-aligned outline [m].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Rect {
    pub x0: f64,
    pub y0: f64,
    pub x1: f64,
    pub y1: f64,
}

impl Rect {
    pub fn width(&self) -> f64 {
        self.x1 - self.x0
    }
    pub fn depth(&self) -> f64 {
        self.y1 - self.y0
    }
    pub fn area(&self) -> f64 {
        self.width() * self.depth()
    }
    pub fn overlaps(&self, o: &Rect, margin: f64) -> bool {
        self.x0 < o.x1 + margin
            && o.x0 < self.x1 + margin
            && self.y0 < o.y1 + margin
            && o.y0 < self.y1 + margin
    }
    pub fn inside(&self, o: &Rect) -> bool {
        self.x0 >= o.x0 && self.x1 <= o.x1 && self.y0 >= o.y0 && self.y1 <= o.y1
    }
    /// The rectangle `by` smaller on every side.
    pub fn shrunk(&self, by: f64) -> Rect {
        Rect {
            x0: self.x0 + by,
            y0: self.y0 + by,
            x1: self.x1 - by,
            y1: self.y1 - by,
        }
    }
    /// A square of half side `half` around a point.
    pub fn around(p: Point2<f64>, half: f64) -> Rect {
        Rect {
            x0: p.x - half,
            y0: p.y - half,
            x1: p.x + half,
            y1: p.y + half,
        }
    }
}

/// A straight stretch two cells share: the line `fixed` on `axis` (0: x = fixed, 1: y = fixed),
/// from `lo` to `hi` along the other axis.
#[derive(Debug, Clone, Copy)]
pub struct Shared {
    pub a: usize,
    pub b: usize,
    pub axis: usize,
    pub fixed: f64,
    pub lo: f64,
    pub hi: f64,
}

impl Shared {
    pub fn len(&self) -> f64 {
        self.hi - self.lo
    }
    /// The point `along` the shared line.
    pub fn point(&self, along: f64) -> Point2<f64> {
        if self.axis == 0 {
            Point2::new(self.fixed, along)
        } else {
            Point2::new(along, self.fixed)
        }
    }
}

/// Cells and the room each belongs to.
#[derive(Debug, Clone)]
pub struct Plan {
    pub cells: Vec<Rect>,
    /// Room index of each cell.
    pub room_of: Vec<usize>,
    /// Rooms.
    pub rooms: usize,
    /// The corridor's room, if the plan has one.
    pub corridor: Option<usize>,
    /// The room at the corridor's end, if the plan has a corridor.
    pub end_room: Option<usize>,
}

impl Plan {
    /// The cells of room `r`.
    pub fn cells_of(&self, r: usize) -> impl Iterator<Item = (usize, &Rect)> {
        self.cells
            .iter()
            .enumerate()
            .filter(move |(c, _)| self.room_of[*c] == r)
    }
    /// Floor area of room `r` [m²].
    pub fn room_area(&self, r: usize) -> f64 {
        self.cells_of(r).map(|(_, c)| c.area()).sum()
    }
}

pub fn snap(v: f64) -> f64 {
    (v * 20.0).round() / 20.0
}

/// A plan of `wanted` rooms of about 9–15 m² each: with five rooms or more, often a corridor
/// with a room across its end; otherwise recursive splits, one pair of cells sometimes joined
/// into an L-shaped room.
pub fn draw(rng: &mut ChaCha8Rng, wanted: usize) -> Plan {
    let area = wanted as f64 * rng.random_range(9.0..15.0);
    let aspect = rng.random_range(1.1..1.7);
    let width = snap((area * aspect).sqrt());
    let depth = snap(area / width).max(MIN_SIDE * 2.0);
    let outline = Rect {
        x0: 0.0,
        y0: 0.0,
        x1: width,
        y1: depth,
    };
    let corridor_fits = depth >= 2.0 * MIN_SIDE + CORRIDOR_WIDTH.1 && width >= 3.0 * MIN_SIDE + 3.2;
    if wanted >= 5 && corridor_fits && rng.random_bool(0.6) {
        return with_corridor(rng, outline, wanted);
    }
    let want_l = rng.random_bool(0.5);
    let mut cells = vec![outline];
    split_until(rng, &mut cells, wanted + usize::from(want_l), &[], false);
    let mut room_of: Vec<usize> = (0..cells.len()).collect();
    if want_l && cells.len() > wanted && !join_l_shape(rng, &cells, &mut room_of) {
        // No pair makes an L: the two neighbours sharing the longest wall become one room all
        // the same, so the house keeps the room count drawn.
        let walls = shared_walls(&cells, 0.0);
        if let Some(s) = walls.iter().max_by(|p, q| p.len().total_cmp(&q.len())) {
            room_of[s.b] = room_of[s.a];
        }
    }
    renumber(cells, room_of, None, None)
}

/// A corridor along the long axis, a room across its far end, and rooms on both sides of it.
fn with_corridor(rng: &mut ChaCha8Rng, outline: Rect, wanted: usize) -> Plan {
    let end_w = snap(outline.width() * rng.random_range(0.28..0.4))
        .clamp(3.2, outline.width() - 2.0 * MIN_SIDE);
    let cw = snap(rng.random_range(CORRIDOR_WIDTH.0..=CORRIDOR_WIDTH.1));
    let x_end = outline.x1 - end_w;
    let yc = snap(outline.depth() * rng.random_range(0.35..0.55))
        .clamp(MIN_SIDE, outline.depth() - MIN_SIDE - cw);
    let mut cells = vec![
        Rect {
            x0: x_end,
            ..outline
        },
        Rect {
            x0: outline.x0,
            y0: yc,
            x1: x_end,
            y1: yc + cw,
        },
        Rect {
            x0: outline.x0,
            y0: outline.y0,
            x1: x_end,
            y1: yc,
        },
        Rect {
            x0: outline.x0,
            y0: yc + cw,
            x1: x_end,
            y1: outline.y1,
        },
    ];
    split_until(rng, &mut cells, wanted, &[0, 1], true);
    let room_of: Vec<usize> = (0..cells.len()).collect();
    renumber(cells, room_of, Some(1), Some(0))
}

/// Splits the largest splittable cell (not one of `fixed`) until there are `wanted`, or none is
/// long enough to halve; `across_x_only` keeps every cut across x, so each side room keeps its
/// stretch of the corridor.
fn split_until(
    rng: &mut ChaCha8Rng,
    cells: &mut Vec<Rect>,
    wanted: usize,
    fixed: &[usize],
    across_x_only: bool,
) {
    while cells.len() < wanted {
        let mut order: Vec<usize> = (0..cells.len()).filter(|i| !fixed.contains(i)).collect();
        order.sort_by(|&i, &j| cells[j].area().total_cmp(&cells[i].area()).then(i.cmp(&j)));
        let splittable = |r: &Rect| {
            if across_x_only {
                r.width() >= 2.0 * MIN_SIDE
            } else {
                r.width().max(r.depth()) >= 2.0 * MIN_SIDE
            }
        };
        let Some(&i) = order.iter().find(|&&i| splittable(&cells[i])) else {
            break;
        };
        let r = cells[i];
        let t = rng.random_range(0.3..0.7);
        let (first, second) = if across_x_only || r.width() >= r.depth() {
            let x = snap(r.x0 + r.width() * t).clamp(r.x0 + MIN_SIDE, r.x1 - MIN_SIDE);
            (Rect { x1: x, ..r }, Rect { x0: x, ..r })
        } else {
            let y = snap(r.y0 + r.depth() * t).clamp(r.y0 + MIN_SIDE, r.y1 - MIN_SIDE);
            (Rect { y1: y, ..r }, Rect { y0: y, ..r })
        };
        cells[i] = first;
        cells.push(second);
    }
}

/// Joins one random pair of cells whose union is an L (they share a stretch of wall at least
/// [`MIN_L_OPENING`] long, but not a whole side of both) into one room.
fn join_l_shape(rng: &mut ChaCha8Rng, cells: &[Rect], room_of: &mut [usize]) -> bool {
    let mut pairs: Vec<Shared> = shared_walls(cells, MIN_L_OPENING)
        .into_iter()
        .filter(|s| !union_is_rect(&cells[s.a], &cells[s.b], s))
        .collect();
    pairs.shuffle(rng);
    let Some(s) = pairs.first() else {
        return false;
    };
    room_of[s.b] = room_of[s.a];
    true
}

fn union_is_rect(a: &Rect, b: &Rect, s: &Shared) -> bool {
    let close = |p: f64, q: f64| (p - q).abs() < 1e-6;
    if s.axis == 0 {
        close(a.y0, b.y0) && close(a.y1, b.y1)
    } else {
        close(a.x0, b.x0) && close(a.x1, b.x1)
    }
}

/// Numbers rooms 0.. in order of their first cell.
fn renumber(
    cells: Vec<Rect>,
    room_of: Vec<usize>,
    corridor_cell: Option<usize>,
    end_cell: Option<usize>,
) -> Plan {
    let mut ids: Vec<usize> = Vec::new();
    let room_of: Vec<usize> = room_of
        .iter()
        .map(|r| match ids.iter().position(|x| x == r) {
            Some(k) => k,
            None => {
                ids.push(*r);
                ids.len() - 1
            }
        })
        .collect();
    Plan {
        corridor: corridor_cell.map(|c| room_of[c]),
        end_room: end_cell.map(|c| room_of[c]),
        rooms: ids.len(),
        cells,
        room_of,
    }
}

/// Every stretch of wall two cells share that is at least `min_len` long.
pub fn shared_walls(cells: &[Rect], min_len: f64) -> Vec<Shared> {
    let mut out = Vec::new();
    let close = |a: f64, b: f64| (a - b).abs() < 1e-6;
    for a in 0..cells.len() {
        for b in a + 1..cells.len() {
            let (ra, rb) = (cells[a], cells[b]);
            let mut push = |axis: usize, fixed: f64, lo: f64, hi: f64| {
                if hi - lo > 1e-6 && hi - lo >= min_len - 1e-9 {
                    out.push(Shared {
                        a,
                        b,
                        axis,
                        fixed,
                        lo,
                        hi,
                    });
                }
            };
            if close(ra.x1, rb.x0) || close(ra.x0, rb.x1) {
                let x = if close(ra.x1, rb.x0) { ra.x1 } else { ra.x0 };
                push(0, x, ra.y0.max(rb.y0), ra.y1.min(rb.y1));
            }
            if close(ra.y1, rb.y0) || close(ra.y0, rb.y1) {
                let y = if close(ra.y1, rb.y0) { ra.y1 } else { ra.y0 };
                push(1, y, ra.x0.max(rb.x0), ra.x1.min(rb.x1));
            }
        }
    }
    out
}

/// The counter-clockwise outline of a union of axis-aligned rectangles that meet along edges
/// (no holes, no corners touching alone), without collinear vertices.
pub fn outline(rects: &[Rect]) -> Vec<Point2<f64>> {
    let mut xs: Vec<f64> = rects.iter().flat_map(|r| [r.x0, r.x1]).collect();
    let mut ys: Vec<f64> = rects.iter().flat_map(|r| [r.y0, r.y1]).collect();
    for v in [&mut xs, &mut ys] {
        v.sort_by(f64::total_cmp);
        v.dedup_by(|a, b| (*a - *b).abs() < 1e-9);
    }
    let (nx, ny) = (xs.len(), ys.len());
    let filled = |i: usize, j: usize| {
        let (cx, cy) = ((xs[i] + xs[i + 1]) / 2.0, (ys[j] + ys[j + 1]) / 2.0);
        rects
            .iter()
            .any(|r| cx > r.x0 && cx < r.x1 && cy > r.y0 && cy < r.y1)
    };
    let inside = |i: isize, j: isize| {
        i >= 0 && j >= 0 && (i as usize) < nx - 1 && (j as usize) < ny - 1 && {
            filled(i as usize, j as usize)
        }
    };
    // Directed boundary edges with the inside on their left, as (from, to) grid corners.
    let mut next: Vec<((usize, usize), (usize, usize))> = Vec::new();
    for i in 0..nx.saturating_sub(1) {
        for j in 0..ny.saturating_sub(1) {
            if !filled(i, j) {
                continue;
            }
            let (ii, jj) = (i as isize, j as isize);
            if !inside(ii, jj - 1) {
                next.push(((i, j), (i + 1, j)));
            }
            if !inside(ii + 1, jj) {
                next.push(((i + 1, j), (i + 1, j + 1)));
            }
            if !inside(ii, jj + 1) {
                next.push(((i + 1, j + 1), (i, j + 1)));
            }
            if !inside(ii - 1, jj) {
                next.push(((i, j + 1), (i, j)));
            }
        }
    }
    let Some(&(start, _)) = next.iter().min_by_key(|e| (e.0.1, e.0.0)) else {
        return Vec::new();
    };
    let mut corners = vec![start];
    let mut at = start;
    for _ in 0..next.len() {
        let Some(&(_, to)) = next.iter().find(|e| e.0 == at) else {
            break;
        };
        if to == start {
            break;
        }
        corners.push(to);
        at = to;
    }
    let n = corners.len();
    (0..n)
        .filter(|&k| {
            let (p, c, q) = (corners[(k + n - 1) % n], corners[k], corners[(k + 1) % n]);
            !((p.0 == c.0 && c.0 == q.0) || (p.1 == c.1 && c.1 == q.1))
        })
        .map(|k| Point2::new(xs[corners[k].0], ys[corners[k].1]))
        .collect()
}

#[cfg(test)]
mod tests {
    use rand::SeedableRng;

    use super::*;
    use crate::scene::polygon_area;

    fn rect(x0: f64, y0: f64, x1: f64, y1: f64) -> Rect {
        Rect { x0, y0, x1, y1 }
    }

    #[test]
    fn the_outline_of_an_l_has_six_corners_and_the_union_s_area() {
        let a = rect(0.0, 0.0, 4.0, 3.0);
        let b = rect(4.0, 0.0, 6.0, 5.0);
        let o = outline(&[a, b]);
        assert_eq!(o.len(), 6, "{o:?}");
        assert!((polygon_area(&o) - (a.area() + b.area())).abs() < 1e-9);
        assert_eq!(outline(&[a]).len(), 4);
        assert!(polygon_area(&outline(&[a])) > 0.0, "counter-clockwise");
    }

    #[test]
    fn plans_cover_their_rooms_with_cells_and_keep_sides_long_enough() {
        for seed in 0..200 {
            let mut rng = ChaCha8Rng::seed_from_u64(seed);
            let wanted = 3 + (seed % 6) as usize;
            let plan = draw(&mut rng, wanted);
            assert!(plan.rooms >= 3 && plan.rooms <= wanted, "seed {seed}");
            for (c, r) in plan.cells.iter().enumerate() {
                let thin = r.width().min(r.depth());
                let corridor = plan.corridor == Some(plan.room_of[c]);
                assert!(corridor || thin >= MIN_SIDE - 1e-9, "seed {seed}: {r:?}");
            }
            for r in 0..plan.rooms {
                let cells: Vec<Rect> = plan.cells_of(r).map(|(_, c)| *c).collect();
                let o = outline(&cells);
                assert!(
                    (polygon_area(&o) - plan.room_area(r)).abs() < 1e-6,
                    "seed {seed} room {r}: the outline is the room"
                );
            }
        }
    }

    #[test]
    fn some_plans_have_corridors_and_some_l_shaped_rooms() {
        let (mut corridors, mut l_shapes) = (0, 0);
        for seed in 0..100 {
            let plan = draw(&mut ChaCha8Rng::seed_from_u64(seed), 7);
            corridors += usize::from(plan.corridor.is_some());
            l_shapes += (0..plan.rooms)
                .filter(|&r| {
                    let cells: Vec<Rect> = plan.cells_of(r).map(|(_, c)| *c).collect();
                    outline(&cells).len() > 4
                })
                .count();
        }
        assert!(corridors > 20, "{corridors} corridors in 100 plans");
        assert!(l_shapes > 10, "{l_shapes} L-shaped rooms in 100 plans");
    }
}

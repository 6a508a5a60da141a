//! Keeps a room passable while it is furnished: every way into the room (its doors, and the
//! openings between the cells of an L-shaped room) stays connected to every other over floor
//! at least [`CLEAR`] from any piece, on a fine grid over the room.

use nalgebra::{Point2, Vector2};

use super::furnish::House;
use super::plan::Rect;

/// Half the narrowest passage kept between the ways into a room [m].
const CLEAR: f64 = 0.2;
/// Grid cell of the check [m].
const CELL: f64 = 0.1;
/// The point itself and the eight directions around it, each as far as the clearance reaches.
const AROUND: [(f64, f64); 9] = [
    (0.0, 0.0),
    (1.0, 0.0),
    (-1.0, 0.0),
    (0.0, 1.0),
    (0.0, -1.0),
    (1.0, 1.0),
    (1.0, -1.0),
    (-1.0, 1.0),
    (-1.0, -1.0),
];

/// One room's grid and the cells of its ways in.
pub struct Passable {
    origin: Point2<f64>,
    width: usize,
    height: usize,
    /// Cells on the room's floor, clear of its walls.
    floor: Vec<bool>,
    /// The cell inside each way into the room.
    ways: Vec<usize>,
}

impl Passable {
    /// The grid over `room` of `house`.
    pub fn new(house: &House<'_>, room: usize) -> Self {
        let plan = house.plan;
        let cells: Vec<Rect> = plan.cells_of(room).map(|(_, c)| *c).collect();
        let inside: Vec<Rect> = cells
            .iter()
            .map(|c| c.shrunk(house.wall_thickness / 2.0))
            .collect();
        let x0 = inside.iter().map(|r| r.x0).fold(f64::MAX, f64::min);
        let y0 = inside.iter().map(|r| r.y0).fold(f64::MAX, f64::min);
        let x1 = inside.iter().map(|r| r.x1).fold(f64::MIN, f64::max);
        let y1 = inside.iter().map(|r| r.y1).fold(f64::MIN, f64::max);
        let width = ((x1 - x0) / CELL).ceil().max(1.0) as usize;
        let height = ((y1 - y0) / CELL).ceil().max(1.0) as usize;
        let mut grid = Self {
            origin: Point2::new(x0, y0),
            width,
            height,
            floor: Vec::new(),
            ways: Vec::new(),
        };
        // Walls stand on the room's outline, not on the edges its cells share inside it, so a
        // point is floor when everything within the clearance of it (and the wall's half
        // thickness) lies inside the room's cells.
        let reach = CLEAR + house.wall_thickness / 2.0;
        let in_room = |p: Point2<f64>| {
            cells
                .iter()
                .any(|r| p.x >= r.x0 && p.x <= r.x1 && p.y >= r.y0 && p.y <= r.y1)
        };
        grid.floor = (0..width * height)
            .map(|i| {
                let p = grid.centre(i);
                AROUND
                    .iter()
                    .all(|&(dx, dy)| in_room(p + Vector2::new(dx, dy) * reach))
            })
            .collect();
        let mut points: Vec<Point2<f64>> = Vec::new();
        for d in house
            .doors
            .iter()
            .filter(|d| d.door.rooms.contains(&Some(room)))
        {
            let cell = d.cells.iter().find(|&&c| plan.room_of[c] == room);
            if let Some(&c) = cell {
                let r = &plan.cells[c];
                let centre = Point2::new((r.x0 + r.x1) / 2.0, (r.y0 + r.y1) / 2.0);
                let mut inward = Vector2::zeros();
                inward[d.axis] = (centre[d.axis] - d.fixed).signum();
                points.push(d.door.position + inward * (house.wall_thickness / 2.0 + CLEAR + CELL));
            }
        }
        for s in house.walls {
            if plan.room_of[s.a] == room && plan.room_of[s.b] == room {
                points.push(s.point((s.lo + s.hi) / 2.0));
            }
        }
        grid.ways = points.iter().filter_map(|p| grid.cell_of(p)).collect();
        grid
    }

    fn centre(&self, i: usize) -> Point2<f64> {
        let (x, y) = (i % self.width, i / self.width);
        Point2::new(
            self.origin.x + (x as f64 + 0.5) * CELL,
            self.origin.y + (y as f64 + 0.5) * CELL,
        )
    }

    fn cell_of(&self, p: &Point2<f64>) -> Option<usize> {
        let x = ((p.x - self.origin.x) / CELL).floor();
        let y = ((p.y - self.origin.y) / CELL).floor();
        (x >= 0.0 && y >= 0.0 && (x as usize) < self.width && (y as usize) < self.height)
            .then(|| y as usize * self.width + x as usize)
    }

    /// Whether the ways in stay connected with `pieces` (and `extra`) standing in the room.
    pub fn with(&self, pieces: &[Rect], extra: &Rect) -> bool {
        if self.ways.len() < 2 {
            return self.ways.iter().all(|&w| self.open(w, pieces, extra));
        }
        let mut seen = vec![false; self.floor.len()];
        let mut stack = vec![self.ways[0]];
        if !self.open(self.ways[0], pieces, extra) {
            return false;
        }
        seen[self.ways[0]] = true;
        while let Some(i) = stack.pop() {
            let (x, y) = (i % self.width, i / self.width);
            let next = [
                (x > 0).then(|| i - 1),
                (x + 1 < self.width).then(|| i + 1),
                (y > 0).then(|| i - self.width),
                (y + 1 < self.height).then(|| i + self.width),
            ];
            for j in next.into_iter().flatten() {
                if !seen[j] && self.open(j, pieces, extra) {
                    seen[j] = true;
                    stack.push(j);
                }
            }
        }
        self.ways.iter().all(|&w| seen[w])
    }

    fn open(&self, i: usize, pieces: &[Rect], extra: &Rect) -> bool {
        if !self.floor[i] {
            return false;
        }
        let p = self.centre(i);
        let clear = |r: &Rect| {
            p.x <= r.x0 - CLEAR || p.x >= r.x1 + CLEAR || p.y <= r.y0 - CLEAR || p.y >= r.y1 + CLEAR
        };
        clear(extra) && pieces.iter().all(clear)
    }
}

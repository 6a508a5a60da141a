use nalgebra::Point2;

use super::edt::squared_distance;
use super::raster::{clip_to_slab, in_triangle, x_range_in_band};
use crate::{Scene, SimError};

/// A grid cell as (column, row).
pub type Cell = (usize, usize);

/// Free floor at the robot's radius, on a square grid over the scene.
///
/// A cell is *free* when floor lies under its centre and no geometry between step height and
/// robot height comes within the robot's radius of its centre; the *navigable* area is the
/// largest 8-connected region of free cells. Obstacles are marked conservatively (every cell an
/// obstacle touches), so a robot centred in a free cell never touches an obstacle.
#[derive(Debug, Clone)]
pub struct NavGrid {
    /// World position of the lower-left corner of cell (0, 0) [m].
    pub origin: Point2<f64>,
    /// Cell side [m].
    pub cell: f64,
    /// Columns.
    pub width: usize,
    /// Rows.
    pub height: usize,
    /// Distance from each cell centre to the nearest obstacle or floor edge, less half a cell
    /// diagonal [m].
    pub clearance: Vec<f32>,
    /// Cells in the largest connected free region.
    pub navigable: Vec<bool>,
    /// The object id of the last triangle that blocked each cell between step height and robot
    /// height ([`crate::scene::STRUCTURE_ID`] for walls), [`NavGrid::NO_OCCUPANT`] where none
    /// did; maps draw from it.
    pub occupant: Vec<u32>,
    /// The robot radius the grid was built for [m].
    pub radius: f64,
}

impl NavGrid {
    /// [`NavGrid::occupant`] of a cell nothing blocks.
    pub const NO_OCCUPANT: u32 = u32::MAX;

    /// Builds the grid for a robot of `radius` and `height`, ignoring geometry lower than
    /// `step` above the floor.
    pub fn build(
        scene: &Scene,
        radius: f64,
        height: f64,
        step: f64,
        cell: f64,
    ) -> Result<Self, SimError> {
        let no_floor = || SimError::NoNavigableFloor {
            scene: scene.name.clone(),
            radius_m: radius,
        };
        let frame = Frame::over(scene, cell).ok_or_else(no_floor)?;
        let Frame {
            origin,
            width,
            height: height_cells,
            ..
        } = frame;
        let n = width * height_cells;
        let mut floor = vec![false; n];
        let mesh = &scene.mesh;
        let z_floor = scene.floor_z;
        for i in 0..mesh.triangles.len() {
            let tri = mesh.corners(i);
            let normal = (tri[1] - tri[0]).cross(&(tri[2] - tri[0]));
            let upward = normal.norm() > 0.0 && f64::from(normal.z / normal.norm()) > 0.7;
            let low = tri
                .iter()
                .all(|p| (f64::from(p.z) - z_floor).abs() <= step.max(0.02));
            if upward && low {
                mark_centres(
                    &mut floor,
                    tri.map(|p| [f64::from(p.x), f64::from(p.y)]),
                    origin,
                    cell,
                    width,
                    height_cells,
                );
            }
        }
        let occupant = frame.touched_cells(scene, z_floor + step, z_floor + height);
        // The floor's edge counts as an obstacle: the whole body stays on the floor.
        let seed: Vec<bool> = (0..n)
            .map(|i| occupant[i] != Self::NO_OCCUPANT || !floor[i])
            .collect();
        let half_diagonal = cell * std::f64::consts::FRAC_1_SQRT_2;
        let clearance: Vec<f32> = squared_distance(&seed, width, height_cells)
            .iter()
            .map(|&d2| (d2.sqrt() * cell - half_diagonal) as f32)
            .collect();
        let free: Vec<bool> = clearance.iter().map(|&c| f64::from(c) > radius).collect();
        let mut grid = Self {
            origin,
            cell,
            width,
            height: height_cells,
            clearance,
            navigable: Vec::new(),
            occupant,
            radius,
        };
        grid.navigable = grid.largest_region(&free);
        if !grid.navigable.iter().any(|&b| b) {
            return Err(no_floor());
        }
        Ok(grid)
    }

    /// Index of a cell in the flat arrays.
    pub fn index(&self, (x, y): Cell) -> usize {
        y * self.width + x
    }

    /// The cell holding a world point, if on the grid.
    pub fn cell_of(&self, p: &Point2<f64>) -> Option<Cell> {
        Frame {
            origin: self.origin,
            cell: self.cell,
            width: self.width,
            height: self.height,
        }
        .cell_of(p)
    }

    /// World position of a cell's centre.
    pub fn centre(&self, (x, y): Cell) -> Point2<f64> {
        Point2::new(
            self.origin.x + (x as f64 + 0.5) * self.cell,
            self.origin.y + (y as f64 + 0.5) * self.cell,
        )
    }

    /// Whether a cell is navigable.
    pub fn is_navigable(&self, c: Cell) -> bool {
        self.navigable[self.index(c)]
    }

    /// Whether the cell under a world point is navigable.
    pub fn is_navigable_at(&self, p: &Point2<f64>) -> bool {
        self.cell_of(p).is_some_and(|c| self.is_navigable(c))
    }

    /// Clearance at a world point: the clearance of its cell, 0 off the grid [m].
    pub fn clearance_at(&self, p: &Point2<f64>) -> f64 {
        self.cell_of(p)
            .map_or(0.0, |c| f64::from(self.clearance[self.index(c)]))
    }

    /// Navigable area [m²].
    pub fn navigable_area_m2(&self) -> f64 {
        self.navigable.iter().filter(|&&b| b).count() as f64 * self.cell * self.cell
    }

    /// Every navigable cell, row by row.
    pub fn navigable_cells(&self) -> impl Iterator<Item = Cell> + '_ {
        (0..self.width * self.height)
            .filter(|&i| self.navigable[i])
            .map(|i| (i % self.width, i / self.width))
    }

    /// The navigable cell nearest a world point, searching outward ring by ring up to `max_m`.
    pub fn nearest_navigable(&self, p: &Point2<f64>, max_m: f64) -> Option<Cell> {
        let fx = ((p.x - self.origin.x) / self.cell).floor() as i64;
        let fy = ((p.y - self.origin.y) / self.cell).floor() as i64;
        let rings = (max_m / self.cell).ceil() as i64;
        for r in 0..=rings {
            let mut best: Option<(f64, Cell)> = None;
            for dy in -r..=r {
                for dx in -r..=r {
                    if dx.abs() != r && dy.abs() != r {
                        continue;
                    }
                    let (x, y) = (fx + dx, fy + dy);
                    if x < 0 || y < 0 || x >= self.width as i64 || y >= self.height as i64 {
                        continue;
                    }
                    let c = (x as usize, y as usize);
                    if self.is_navigable(c) {
                        let d = (self.centre(c) - p).norm();
                        if best.is_none_or(|(bd, bc)| d < bd || (d == bd && c < bc)) {
                            best = Some((d, c));
                        }
                    }
                }
            }
            if let Some((_, c)) = best {
                return Some(c);
            }
        }
        None
    }

    /// The 8-connected moves from a cell within `mask`, without cutting corners: a diagonal
    /// needs both cells beside it. Each comes with its length in cells.
    pub(crate) fn moves<'a>(
        &'a self,
        mask: &'a [bool],
        (x, y): Cell,
    ) -> impl Iterator<Item = (Cell, f64)> + 'a {
        const STEPS: [(i64, i64); 8] = [
            (1, 0),
            (-1, 0),
            (0, 1),
            (0, -1),
            (1, 1),
            (1, -1),
            (-1, 1),
            (-1, -1),
        ];
        let ok = move |x: i64, y: i64| {
            x >= 0
                && y >= 0
                && (x as usize) < self.width
                && (y as usize) < self.height
                && mask[y as usize * self.width + x as usize]
        };
        STEPS.iter().filter_map(move |&(dx, dy)| {
            let (nx, ny) = (x as i64 + dx, y as i64 + dy);
            if !ok(nx, ny) {
                return None;
            }
            if dx != 0 && dy != 0 {
                (ok(x as i64 + dx, y as i64) && ok(x as i64, y as i64 + dy))
                    .then_some(((nx as usize, ny as usize), std::f64::consts::SQRT_2))
            } else {
                Some(((nx as usize, ny as usize), 1.0))
            }
        })
    }

    /// The largest region of `mask` under [`Self::moves`]; ties go to the region found first.
    fn largest_region(&self, mask: &[bool]) -> Vec<bool> {
        let n = self.width * self.height;
        let mut label = vec![u32::MAX; n];
        let (mut best, mut best_size, mut next) = (u32::MAX, 0usize, 0u32);
        let mut stack = Vec::new();
        for start in 0..n {
            if !mask[start] || label[start] != u32::MAX {
                continue;
            }
            let mut size = 0;
            label[start] = next;
            stack.push((start % self.width, start / self.width));
            while let Some(c) = stack.pop() {
                size += 1;
                for (m, _) in self.moves(mask, c) {
                    let i = self.index(m);
                    if label[i] == u32::MAX {
                        label[i] = next;
                        stack.push(m);
                    }
                }
            }
            if size > best_size {
                (best, best_size) = (next, size);
            }
            next += 1;
        }
        label
            .iter()
            .map(|&l| l == best && best != u32::MAX)
            .collect()
    }
}

/// Where a grid lies over a scene: the floor-plan bounding box of the mesh with one cell of
/// margin all round.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Frame {
    pub origin: Point2<f64>,
    pub cell: f64,
    pub width: usize,
    pub height: usize,
}

impl Frame {
    /// `None` for a mesh with no triangles or no extent on the floor plane.
    pub fn over(scene: &Scene, cell: f64) -> Option<Self> {
        let mesh = &scene.mesh;
        let (mut lo, mut hi) = (
            Point2::new(f64::MAX, f64::MAX),
            Point2::new(f64::MIN, f64::MIN),
        );
        for v in &mesh.vertices {
            lo = Point2::new(lo.x.min(f64::from(v.x)), lo.y.min(f64::from(v.y)));
            hi = Point2::new(hi.x.max(f64::from(v.x)), hi.y.max(f64::from(v.y)));
        }
        if mesh.triangles.is_empty() || !(hi.x > lo.x && hi.y > lo.y) {
            return None;
        }
        let origin = Point2::new(lo.x - cell, lo.y - cell);
        Some(Self {
            origin,
            cell,
            width: ((hi.x - origin.x) / cell).ceil() as usize + 1,
            height: ((hi.y - origin.y) / cell).ceil() as usize + 1,
        })
    }

    /// The cell holding a world point, if on the grid.
    pub fn cell_of(&self, p: &Point2<f64>) -> Option<Cell> {
        let fx = (p.x - self.origin.x) / self.cell;
        let fy = (p.y - self.origin.y) / self.cell;
        // Truncation is the floor for the non-negative values kept, and much cheaper than a
        // call to `floor` where SSE4.1 is not assumed: the oracle asks this hundreds of times
        // a step. NaN fails both comparisons.
        (fx >= 0.0 && fy >= 0.0 && (fx as usize) < self.width && (fy as usize) < self.height)
            .then_some((fx as usize, fy as usize))
    }

    /// Every cell that geometry between heights `z_lo` and `z_hi` touches, holding the object
    /// id of the last triangle there, [`NavGrid::NO_OCCUPANT`] elsewhere.
    pub fn touched_cells(&self, scene: &Scene, z_lo: f64, z_hi: f64) -> Vec<u32> {
        let mesh = &scene.mesh;
        let mut occupant = vec![NavGrid::NO_OCCUPANT; self.width * self.height];
        for i in 0..mesh.triangles.len() {
            let outline = clip_to_slab(mesh.corners(i), z_lo, z_hi);
            if !outline.is_empty() {
                mark_touched(
                    &mut occupant,
                    mesh.object_ids[i],
                    &outline,
                    self.origin,
                    self.cell,
                    self.width,
                    self.height,
                );
            }
        }
        occupant
    }
}

fn mark_centres(
    mask: &mut [bool],
    tri: [[f64; 2]; 3],
    origin: Point2<f64>,
    cell: f64,
    width: usize,
    height: usize,
) {
    let (x0, x1, y0, y1) = bounds(&tri, origin, cell, width, height);
    for y in y0..=y1 {
        for x in x0..=x1 {
            let c = [
                origin.x + (x as f64 + 0.5) * cell,
                origin.y + (y as f64 + 0.5) * cell,
            ];
            if in_triangle(tri, c) {
                mask[y * width + x] = true;
            }
        }
    }
}

fn mark_touched(
    occupant: &mut [u32],
    id: u32,
    outline: &[[f64; 2]],
    origin: Point2<f64>,
    cell: f64,
    width: usize,
    height: usize,
) {
    let (_, _, y0, y1) = bounds(outline, origin, cell, width, height);
    for y in y0..=y1 {
        let band = (origin.y + y as f64 * cell, origin.y + (y + 1) as f64 * cell);
        if let Some((lo, hi)) = x_range_in_band(outline, band.0, band.1) {
            let cx0 = (((lo - origin.x) / cell).floor().max(0.0) as usize).min(width - 1);
            let cx1 = (((hi - origin.x) / cell).floor().max(0.0) as usize).min(width - 1);
            occupant[y * width + cx0..=y * width + cx1].fill(id);
        }
    }
}

/// The cell range a point set's bounding box covers, clamped to the grid.
fn bounds(
    points: &[[f64; 2]],
    origin: Point2<f64>,
    cell: f64,
    width: usize,
    height: usize,
) -> (usize, usize, usize, usize) {
    let (mut lo, mut hi) = ([f64::MAX; 2], [f64::MIN; 2]);
    for p in points {
        lo = [lo[0].min(p[0]), lo[1].min(p[1])];
        hi = [hi[0].max(p[0]), hi[1].max(p[1])];
    }
    let to_cell =
        |v: f64, o: f64, n: usize| (((v - o) / cell).floor().max(0.0) as usize).min(n - 1);
    (
        to_cell(lo[0], origin.x, width),
        to_cell(hi[0], origin.x, width),
        to_cell(lo[1], origin.y, height),
        to_cell(hi[1], origin.y, height),
    )
}

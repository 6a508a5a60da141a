//! A top-down memory of what the robot has seen where. Every depth frame the high level is
//! given is projected onto the floor plane: floor hits mark a cell free, hits between the
//! floor band and head height mark it an obstacle with that pixel's colour, and the robot's
//! own cell is marked visited. The memory is read out as a grid around the robot, turned to
//! its heading, which the instruction's tokens attend to as they attend to a frame's grid.
//!
//! A frame shows 90° of the scene; the memory keeps the doorway passed a moment ago and the
//! grey sofa glimpsed before a turn, which the LSTM's state alone holds poorly.
//!
//! With [`MapSpec::floor_colour`] the floor hits' colour is kept too: rooms of different
//! kinds have floors of different colours, so the memory shows which room lies through the
//! doorway it saw, and which one the robot stands in.

/// Cells a side of the grid read out around the robot.
pub const MAP_SIDE: usize = 12;
/// Cells of the grid read out.
pub const MAP_CELLS: usize = MAP_SIDE * MAP_SIDE;
/// Side of a read-out cell [m]: the grid spans 6 m, a room and its doors.
pub const MAP_CELL_M: f64 = 0.5;
/// Values a read-out cell: seen, obstacle share, the obstacles' mean R, G, B, visited; then,
/// with [`MapSpec::floor_colour`], the floor's mean R, G, B ([`MapSpec::channels`]).
pub const MAP_CHANNELS: usize = 6;
/// The floor's mean R, G, B after [`MAP_CHANNELS`], with [`MapSpec::floor_colour`].
const FLOOR_CHANNELS: usize = 3;

/// Side of a memory cell [m]; each read-out cell samples 2 × 2 of them.
const WORLD_CELL_M: f64 = 0.25;
/// Memory cells a side, centred on the episode's first pose: 40 m, past any benchmark home.
const WORLD_SIDE: usize = 160;
/// Hits below this height are floor [m].
const FLOOR_BAND_M: f64 = 0.1;
/// Hits above this height (ceilings, the tops of walls) are left out [m].
const TOP_M: f64 = 2.0;
/// Hits farther than this are left out [m]: at 64 px a pixel there spans some 20 cm.
const RANGE_M: f64 = 8.0;
/// Pixels sampled a row and a column at most: 1,024 hits a 64 × 64 frame.
const SAMPLES_A_SIDE: usize = 32;
/// Hits that make a read-out cell read as fully seen, as 1 − e^(−hits / this).
const SEEN_HITS: f32 = 4.0;

/// What a memory keeps, and the camera geometry its depth frames are projected with;
/// weights record it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MapSpec {
    /// Horizontal field of view [°].
    pub hfov_deg: f64,
    /// Optical centre above the floor [m].
    pub height_m: f64,
    /// The floor's colour is kept and read out, after the [`MAP_CHANNELS`] values.
    pub floor_colour: bool,
}

impl MapSpec {
    /// Values a read-out cell.
    pub fn channels(&self) -> usize {
        MAP_CHANNELS + if self.floor_colour { FLOOR_CHANNELS } else { 0 }
    }
}

/// One episode's memory.
#[derive(Debug, Clone)]
pub struct TopDownMap {
    spec: MapSpec,
    /// The world position of the memory's centre cell: the episode's first pose.
    origin: Option<[f64; 2]>,
    free: Vec<f32>,
    obstacle: Vec<f32>,
    /// Sums of the obstacle hits' R, G, B [0, 255].
    colour: Vec<[f32; 3]>,
    /// Sums of the floor hits' R, G, B [0, 255]; empty without [`MapSpec::floor_colour`].
    floor: Vec<[f32; 3]>,
    visited: Vec<bool>,
}

impl TopDownMap {
    pub fn new(spec: MapSpec) -> Self {
        let n = WORLD_SIDE * WORLD_SIDE;
        Self {
            spec,
            origin: None,
            free: vec![0.0; n],
            obstacle: vec![0.0; n],
            colour: vec![[0.0; 3]; n],
            floor: vec![[0.0; 3]; if spec.floor_colour { n } else { 0 }],
            visited: vec![false; n],
        }
    }

    /// What the memory keeps.
    pub fn spec(&self) -> MapSpec {
        self.spec
    }

    /// Forgets everything, for a new episode.
    pub fn reset(&mut self) {
        self.origin = None;
        self.free.fill(0.0);
        self.obstacle.fill(0.0);
        self.colour.fill([0.0; 3]);
        self.floor.fill([0.0; 3]);
        self.visited.fill(false);
    }

    /// Adds one `h × w` frame seen from `pose` `[x, y, yaw]` [m, m, rad]: interleaved RGB
    /// bytes and `depth_m(pixel)` the depth along the optical axis [m] of pixel `v·w + u`.
    pub fn observe(
        &mut self,
        pose: [f64; 3],
        rgb: &[u8],
        depth_m: impl Fn(usize) -> f64,
        h: usize,
        w: usize,
    ) {
        let origin = *self.origin.get_or_insert([pose[0], pose[1]]);
        if let Some(i) = world_cell(origin, pose[0], pose[1]) {
            self.visited[i] = true;
        }
        let f = w as f64 / 2.0 / (self.spec.hfov_deg.to_radians() / 2.0).tan();
        let (sin, cos) = pose[2].sin_cos();
        let (du, dv) = (w.div_ceil(SAMPLES_A_SIDE), h.div_ceil(SAMPLES_A_SIDE));
        for v in (0..h).step_by(dv.max(1)) {
            let down = (v as f64 + 0.5 - h as f64 / 2.0) / f;
            for u in (0..w).step_by(du.max(1)) {
                let px = v * w + u;
                let d = depth_m(px);
                if !(d > 0.0 && d <= RANGE_M) {
                    continue;
                }
                let height = self.spec.height_m - d * down;
                if height > TOP_M {
                    continue;
                }
                let left = -d * (u as f64 + 0.5 - w as f64 / 2.0) / f;
                let (x, y) = to_world(pose, (sin, cos), d, left);
                let Some(i) = world_cell(origin, x, y) else {
                    continue;
                };
                let sums = if height < FLOOR_BAND_M {
                    self.free[i] += 1.0;
                    self.floor.get_mut(i)
                } else {
                    self.obstacle[i] += 1.0;
                    Some(&mut self.colour[i])
                };
                for (sum, &c) in sums.into_iter().flatten().zip(&rgb[px * 3..px * 3 + 3]) {
                    *sum += f32::from(c);
                }
            }
        }
    }

    /// The grid around the robot at `pose`, turned to its heading, into `out`
    /// (`MAP_CELLS · MapSpec::channels`, cell-major): row 0 the farthest ahead, column 0 the
    /// farthest left. Unseen cells and cells past the memory read as zeros.
    pub fn egocentric(&self, pose: [f64; 3], out: &mut [f32]) {
        out.fill(0.0);
        let Some(origin) = self.origin else { return };
        let (sin, cos) = pose[2].sin_cos();
        let half = MAP_SIDE as f64 / 2.0;
        let quarter = MAP_CELL_M / 4.0;
        let channels = self.spec.channels();
        for row in 0..MAP_SIDE {
            for col in 0..MAP_SIDE {
                let ahead = (half - row as f64 - 0.5) * MAP_CELL_M;
                let left = (half - col as f64 - 0.5) * MAP_CELL_M;
                let (mut free, mut obstacle, mut colour, mut floor, mut visited) =
                    (0.0, 0.0, [0.0f32; 3], [0.0f32; 3], false);
                for (a, l) in [(-1.0, -1.0), (-1.0, 1.0), (1.0, -1.0), (1.0, 1.0)] {
                    let (x, y) =
                        to_world(pose, (sin, cos), ahead + a * quarter, left + l * quarter);
                    let Some(i) = world_cell(origin, x, y) else {
                        continue;
                    };
                    free += self.free[i];
                    obstacle += self.obstacle[i];
                    for (sum, c) in colour.iter_mut().zip(self.colour[i]) {
                        *sum += c;
                    }
                    for (sum, c) in floor
                        .iter_mut()
                        .zip(self.floor.get(i).into_iter().flatten())
                    {
                        *sum += c;
                    }
                    visited |= self.visited[i];
                }
                let cell = &mut out[(row * MAP_SIDE + col) * channels..][..channels];
                let hits = free + obstacle;
                cell[0] = 1.0 - (-hits / SEEN_HITS).exp();
                if hits > 0.0 {
                    cell[1] = obstacle / hits;
                }
                if obstacle > 0.0 {
                    for (value, sum) in cell[2..5].iter_mut().zip(colour) {
                        *value = sum / obstacle / 255.0;
                    }
                }
                cell[5] = f32::from(u8::from(visited));
                if self.spec.floor_colour && free > 0.0 {
                    for (value, sum) in cell[MAP_CHANNELS..].iter_mut().zip(floor) {
                        *value = sum / free / 255.0;
                    }
                }
            }
        }
    }
}

/// The world point `ahead` and `left` of the robot at `pose`, whose heading's sine and cosine
/// are `(sin, cos)` (worked out once a frame or a read-out).
fn to_world(pose: [f64; 3], (sin, cos): (f64, f64), ahead: f64, left: f64) -> (f64, f64) {
    (
        pose[0] + cos * ahead - sin * left,
        pose[1] + sin * ahead + cos * left,
    )
}

/// The memory cell holding world point `(x, y)`, if the memory reaches it.
fn world_cell(origin: [f64; 2], x: f64, y: f64) -> Option<usize> {
    let half = WORLD_SIDE as f64 / 2.0;
    let i = ((x - origin[0]) / WORLD_CELL_M + half).floor();
    let j = ((y - origin[1]) / WORLD_CELL_M + half).floor();
    let side = WORLD_SIDE as f64;
    ((0.0..side).contains(&i) && (0.0..side).contains(&j))
        .then(|| j as usize * WORLD_SIDE + i as usize)
}

#[cfg(test)]
mod tests;

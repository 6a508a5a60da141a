//! How a set of scenes is built, in the figures that tell procedural houses from real homes:
//! rooms per scene, room area, the free-floor share, the narrowest passage on expert paths,
//! furniture per m², triangles and texture coverage. `robovln scene stats` compares two sets.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use robovln_config::Config;
use robovln_sim::Scene;
use robovln_sim::episode::generate::{EpisodeSpec, Sampler};
use robovln_sim::robot::RobotSpec;
use serde::Serialize;

use super::DatasetError;

/// Expert paths drawn per scene for the narrowest passage.
pub const PATHS_PER_SCENE: usize = 12;
/// How far above the floor a piece may start and still stand on it [m].
const STANDING_M: f64 = 0.1;
/// Draws per path wanted before a scene gives up (most fail the geodesic range).
const DRAWS_PER_PATH: usize = 8;

/// What one scene measures.
#[derive(Debug, Clone, Serialize)]
pub struct SceneStats {
    /// The scene's name.
    pub name: String,
    /// Named rooms.
    pub rooms: usize,
    /// Floor area of each room [m²].
    pub room_areas_m2: Vec<f64>,
    /// Navigable floor over the rooms' floor area.
    pub free_floor_share: f64,
    /// Pieces of furniture standing on the floor and rising past the step height (not lamps
    /// on the ceiling or walls, vases on tables or rugs) per m² of room floor.
    pub furniture_per_m2: f64,
    /// Triangles of the mesh.
    pub triangles: usize,
    /// Share of the surface area that shows a texture.
    pub textured_share: f64,
    /// For each expert path drawn, the free width at its narrowest point: twice the distance
    /// from the path to the nearest obstacle there, that distance taken from the grid's cell
    /// centres plus half a cell's diagonal, the most a cell centre can miss the path by [m].
    pub passages_m: Vec<f64>,
}

/// Measures `scene` with the robot and episode settings of `cfg`; the paths are drawn from
/// `seed`, so the figures repeat.
pub fn measure(scene: &Scene, cfg: &Config, seed: u64) -> Result<SceneStats, DatasetError> {
    let grid = RobotSpec::from_config(cfg).nav_grid(scene, cfg.scene.nav_cell_m)?;
    let room_areas_m2: Vec<f64> = scene.rooms.iter().map(|r| r.area()).collect();
    let floor: f64 = room_areas_m2.iter().sum();
    let per_floor = |x: f64| if floor > 0.0 { x / floor } else { 0.0 };
    let sampler = Sampler::new(scene, &grid, EpisodeSpec::from_config(cfg));
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut passages_m = Vec::with_capacity(PATHS_PER_SCENE);
    let half_diagonal = grid.cell * std::f64::consts::FRAC_1_SQRT_2;
    for _ in 0..PATHS_PER_SCENE * DRAWS_PER_PATH {
        if passages_m.len() == PATHS_PER_SCENE || !sampler.can_sample() {
            break;
        }
        let Some(candidate) = sampler.sample(&mut rng) else {
            continue;
        };
        let points = &candidate.route.points;
        let narrowest = points
            .windows(2)
            .flat_map(|w| {
                let steps = ((w[1] - w[0]).norm() / (grid.cell / 2.0)).ceil().max(1.0) as usize;
                (0..=steps).map(move |k| w[0] + (w[1] - w[0]) * (k as f64 / steps as f64))
            })
            .map(|p| grid.clearance_at(&p))
            .fold(f64::INFINITY, f64::min);
        if narrowest.is_finite() {
            passages_m.push(2.0 * (narrowest + half_diagonal));
        }
    }
    Ok(SceneStats {
        name: scene.name.clone(),
        rooms: scene.rooms.len(),
        room_areas_m2,
        free_floor_share: per_floor(grid.navigable_area_m2()).min(1.0),
        furniture_per_m2: per_floor(standing_pieces(scene, cfg.scene.nav_step_height_m) as f64),
        triangles: scene.mesh.triangles.len(),
        textured_share: scene.mesh.textured_area_share(),
        passages_m,
    })
}

/// Pieces whose bounding box starts within [`STANDING_M`] of the floor and ends above `step`.
fn standing_pieces(scene: &Scene, step: f64) -> usize {
    scene
        .objects
        .iter()
        .filter(|o| o.min.z - scene.floor_z <= STANDING_M && o.max.z - scene.floor_z > step)
        .count()
}

/// One figure of a set: its quartiles over every value the set holds.
#[derive(Debug, Clone, Copy, Serialize, PartialEq)]
pub struct Spread {
    /// Values the quartiles are over.
    pub n: usize,
    pub p25: f64,
    pub median: f64,
    pub p75: f64,
}

impl Spread {
    /// The quartiles of `values`, all zero for none.
    pub fn of(mut values: Vec<f64>) -> Self {
        values.retain(|v| v.is_finite());
        values.sort_by(f64::total_cmp);
        let at = |q: f64| {
            if values.is_empty() {
                return 0.0;
            }
            let x = q * (values.len() - 1) as f64;
            let (lo, hi) = (x.floor() as usize, x.ceil() as usize);
            values[lo] + (values[hi] - values[lo]) * (x - lo as f64)
        };
        Self {
            n: values.len(),
            p25: at(0.25),
            median: at(0.5),
            p75: at(0.75),
        }
    }
}

/// The figures `scene stats` compares, in table order: name and unit (plain ASCII, so the
/// figure's bitmap font draws them).
pub const FIGURES: [(&str, &str); 7] = [
    ("rooms per scene", ""),
    ("room area", "m2"),
    ("free-floor share", ""),
    ("narrowest passage", "m"),
    ("furniture per m2", "1/m2"),
    ("triangles", ""),
    ("texture coverage", ""),
];

/// A set of scenes summed up: one [`Spread`] per entry of [`FIGURES`].
#[derive(Debug, Clone, Serialize)]
pub struct SetStats {
    /// The set's name, such as `procedural` or `homes`.
    pub name: String,
    /// Scenes measured.
    pub scenes: usize,
    /// In [`FIGURES`] order.
    pub figures: Vec<Spread>,
}

impl SetStats {
    /// Sums up `scenes`.
    pub fn of(name: &str, scenes: &[SceneStats]) -> Self {
        let each = |f: fn(&SceneStats) -> f64| Spread::of(scenes.iter().map(f).collect());
        let all = |f: fn(&SceneStats) -> &Vec<f64>| {
            Spread::of(scenes.iter().flat_map(|s| f(s).iter().copied()).collect())
        };
        Self {
            name: name.to_owned(),
            scenes: scenes.len(),
            figures: vec![
                each(|s| s.rooms as f64),
                all(|s| &s.room_areas_m2),
                each(|s| s.free_floor_share),
                all(|s| &s.passages_m),
                each(|s| s.furniture_per_m2),
                each(|s| s.triangles as f64),
                each(|s| s.textured_share),
            ],
        }
    }

    /// The median of figure `name`, if it is one of [`FIGURES`].
    pub fn median(&self, name: &str) -> Option<f64> {
        let i = FIGURES.iter().position(|f| f.0 == name)?;
        Some(self.figures[i].median)
    }
}

/// How far apart two medians are, as the larger over the smaller (1 when equal, infinite when
/// one is zero and the other not).
pub fn factor_apart(a: f64, b: f64) -> f64 {
    let (lo, hi) = (a.abs().min(b.abs()), a.abs().max(b.abs()));
    if hi == 0.0 { 1.0 } else { hi / lo }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quartiles_interpolate_between_sorted_values() {
        let s = Spread::of(vec![4.0, 1.0, 3.0, 2.0, f64::NAN]);
        assert_eq!(s.n, 4);
        assert_eq!(s.median, 2.5);
        assert_eq!(s.p25, 1.75);
        assert_eq!(s.p75, 3.25);
        assert_eq!(Spread::of(Vec::new()).median, 0.0);
    }

    #[test]
    fn factor_apart_is_symmetric() {
        assert_eq!(factor_apart(2.0, 3.0), 1.5);
        assert_eq!(factor_apart(3.0, 2.0), 1.5);
        assert_eq!(factor_apart(0.0, 0.0), 1.0);
        assert!(factor_apart(0.0, 1.0).is_infinite());
    }
}

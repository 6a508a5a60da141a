use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

use crate::validate::{Rule, ensure, positive, within_int};

/// Procedural apartments and the navigability grid built from every scene.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(default, deny_unknown_fields)]
pub struct SceneConfig {
    /// Fewest rooms in a procedural apartment, at least 3 [rooms].
    pub rooms_min: u32,
    /// Most rooms in a procedural apartment, at most 8 [rooms].
    pub rooms_max: u32,
    /// Wall height of procedural apartments [m].
    pub wall_height_m: f64,
    /// Wall thickness of procedural apartments [m].
    pub wall_thickness_m: f64,
    /// Widest door opening in procedural houses, at most 1.5; each door's width is drawn from
    /// `door_width_min_m` to this [m].
    pub door_width_m: f64,
    /// Narrowest door opening in procedural houses [m].
    pub door_width_min_m: f64,
    /// Pieces of furniture against the walls of a procedural room per m² of its floor, before
    /// `furniture_min` and `furniture_max` bound the count [1/m²].
    pub furniture_per_m2: f64,
    /// Fewest pieces of furniture against the walls of a procedural room [objects].
    pub furniture_min: u32,
    /// Most pieces of furniture against the walls of a procedural room [objects].
    pub furniture_max: u32,
    /// What a procedural house's furniture is drawn as: `parts` (boxes shaped as legs, tops,
    /// backs and arms) or `catalog` (Sweet Home 3D's catalog models, from `robovln assets
    /// fetch`, in each piece's colour). The layout is the same either way [choice].
    pub furniture_models: FurnitureModels,
    /// Cell size of the navigability grid (the reference navmesh used 0.05 m) [m].
    pub nav_cell_m: f64,
    /// Geometry lower than this above the floor does not block the robot (thresholds, rugs) [m].
    pub nav_step_height_m: f64,
}

impl Default for SceneConfig {
    fn default() -> Self {
        Self {
            rooms_min: 4,
            rooms_max: 8,
            wall_height_m: 2.5,
            wall_thickness_m: 0.1,
            door_width_m: 0.9,
            door_width_min_m: 0.75,
            furniture_per_m2: 0.75,
            furniture_min: 1,
            furniture_max: 12,
            furniture_models: FurnitureModels::Parts,
            nav_cell_m: 0.05,
            nav_step_height_m: 0.05,
        }
    }
}

/// The widest door a procedural house takes [m].
const MAX_DOOR_WIDTH_M: f64 = 1.5;

/// What procedural furniture is drawn as.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum FurnitureModels {
    /// Built in parts by the generator.
    Parts,
    /// Sweet Home 3D's catalog models, from `robovln assets fetch`.
    Catalog,
}

impl SceneConfig {
    pub(crate) fn validate(&self, robot_radius_m: f64, robot_height_m: f64) -> Rule {
        within_int("scene.rooms_min", self.rooms_min, 3, 8)?;
        within_int("scene.rooms_max", self.rooms_max, self.rooms_min, 8)?;
        positive("scene.wall_height_m", self.wall_height_m)?;
        positive("scene.wall_thickness_m", self.wall_thickness_m)?;
        ensure(
            self.door_width_m.is_finite()
                && self.door_width_m > 2.0 * robot_radius_m
                && self.door_width_m <= MAX_DOOR_WIDTH_M,
            "scene.door_width_m",
            self.door_width_m,
            format_args!(
                "must be wider than the robot (2 × robot.radius_m = {}) and at most \
                 {MAX_DOOR_WIDTH_M}, so the shortest wall between two rooms (2.1 m) still \
                 takes a door with 0.3 m of wall either side",
                2.0 * robot_radius_m
            ),
        )?;
        ensure(
            self.door_width_min_m.is_finite()
                && self.door_width_min_m > 2.0 * robot_radius_m
                && self.door_width_min_m <= self.door_width_m,
            "scene.door_width_min_m",
            self.door_width_min_m,
            format_args!(
                "must be wider than the robot (2 × robot.radius_m = {}) and at most \
                 scene.door_width_m ({})",
                2.0 * robot_radius_m,
                self.door_width_m
            ),
        )?;
        ensure(
            self.furniture_per_m2.is_finite() && (0.0..=2.0).contains(&self.furniture_per_m2),
            "scene.furniture_per_m2",
            self.furniture_per_m2,
            "must be from 0 to 2",
        )?;
        within_int(
            "scene.furniture_max",
            self.furniture_max,
            self.furniture_min,
            32,
        )?;
        positive("scene.nav_cell_m", self.nav_cell_m)?;
        ensure(
            self.nav_cell_m <= robot_radius_m,
            "scene.nav_cell_m",
            self.nav_cell_m,
            format_args!("must not exceed robot.radius_m ({robot_radius_m})"),
        )?;
        ensure(
            self.nav_step_height_m.is_finite()
                && self.nav_step_height_m >= 0.0
                && self.nav_step_height_m < robot_height_m,
            "scene.nav_step_height_m",
            self.nav_step_height_m,
            format_args!("must be at least 0 and below robot.height_m ({robot_height_m})"),
        )
    }
}

//! Candidate episodes over a scene's rooms: a start in one room, a goal beside a piece of
//! furniture (or in the middle of a room) in another, the A* path between them, reference
//! waypoints along it, and the route an instruction describes. Deterministic from the caller's
//! random generator.

use nalgebra::Point2;
use rand::{Rng, RngExt};
use robovln_config::Config;

use super::route::{Route, resample};
use crate::Scene;
use crate::nav::{Cell, GeodesicField, GridPath, NavGrid, astar_with_margin};
use crate::scene::habitat;

/// How candidates are drawn.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EpisodeSpec {
    /// Shortest geodesic start-to-goal distance [m].
    pub min_geodesic_m: f64,
    /// Longest geodesic start-to-goal distance [m].
    pub max_geodesic_m: f64,
    /// Spacing of reference waypoints [m].
    pub waypoint_spacing_m: f64,
    /// Spacing of the points of the path the expert follows [m].
    pub expert_spacing_m: f64,
    /// Clearance beyond the robot's radius the path keeps where it can [m].
    pub path_margin_m: f64,
    /// Clearance beyond the robot's radius of start and goal cells [m].
    pub site_margin_m: f64,
    /// A goal lies at most this far from its piece of furniture [m].
    pub goal_reach_m: f64,
}

impl EpisodeSpec {
    /// From `[dataset]`.
    pub fn from_config(cfg: &Config) -> Self {
        Self {
            min_geodesic_m: cfg.dataset.min_geodesic_m,
            max_geodesic_m: cfg.dataset.max_geodesic_m,
            waypoint_spacing_m: cfg.dataset.waypoint_spacing_m,
            expert_spacing_m: 0.25,
            path_margin_m: 0.3,
            site_margin_m: 0.1,
            goal_reach_m: 0.8,
        }
    }
}

impl EpisodeSpec {
    /// The grid path an episode's expert follows from `start` to `goal`, as the build plans it.
    pub fn plan(
        &self,
        grid: &NavGrid,
        start: &Point2<f64>,
        goal: &Point2<f64>,
    ) -> Option<GridPath> {
        astar_with_margin(grid, start, goal, self.path_margin_m)
    }

    /// The points the expert's controller follows: [`EpisodeSpec::plan`] resampled.
    pub fn expert_points(
        &self,
        grid: &NavGrid,
        start: &Point2<f64>,
        goal: &Point2<f64>,
    ) -> Option<Vec<Point2<f64>>> {
        self.plan(grid, start, goal)
            .map(|p| resample(&p.points, self.expert_spacing_m))
    }
}

/// A drawn episode before its instruction is written and before the expert has tried it.
#[derive(Debug, Clone)]
pub struct Candidate {
    /// Start position [m].
    pub start: Point2<f64>,
    /// Start heading as the file's quaternion.
    pub start_rotation: [f64; 4],
    /// Start heading [rad], as read back from the quaternion, so an expert driven from a file
    /// starts exactly as the one driven during the build did.
    pub start_yaw: f64,
    /// Goal position [m].
    pub goal: Point2<f64>,
    /// Geodesic distance from start to goal [m].
    pub geodesic_m: f64,
    /// The goal's geodesic field.
    pub field: GeodesicField,
    /// The path the expert follows and what it passes.
    pub route: Route,
    /// Reference waypoints, start and goal included [m].
    pub waypoints: Vec<Point2<f64>>,
}

/// Where goals may be: beside a piece of furniture, or, for a room with none, in its middle.
#[derive(Debug, Clone)]
struct GoalSite {
    object: Option<usize>,
    room: usize,
    cells: Vec<Cell>,
}

/// Draws candidates in one scene; built once per scene.
#[derive(Debug)]
pub struct Sampler<'a> {
    scene: &'a Scene,
    grid: &'a NavGrid,
    spec: EpisodeSpec,
    /// Comfortable navigable cells of each room.
    room_cells: Vec<Vec<Cell>>,
    sites: Vec<GoalSite>,
}

/// Start rooms tried against one goal before drawing another goal.
const STARTS_PER_GOAL: usize = 6;

impl<'a> Sampler<'a> {
    /// Indexes the rooms' navigable cells and the goal sites.
    pub fn new(scene: &'a Scene, grid: &'a NavGrid, spec: EpisodeSpec) -> Self {
        let comfortable = grid.radius + spec.site_margin_m;
        let mut room_cells = vec![Vec::new(); scene.rooms.len()];
        for c in grid.navigable_cells() {
            if f64::from(grid.clearance[grid.index(c)]) < comfortable {
                continue;
            }
            if let Some(r) = scene.room_at(&grid.centre(c)) {
                room_cells[r].push(c);
            }
        }
        let mut sites = Vec::new();
        let mut furnished = vec![false; scene.rooms.len()];
        for (i, o) in scene.objects.iter().enumerate() {
            let Some(room) = o.room else { continue };
            let cells: Vec<Cell> = room_cells[room]
                .iter()
                .copied()
                .filter(|&c| {
                    let p = grid.centre(c);
                    let dx = (o.min.x - p.x).max(p.x - o.max.x).max(0.0);
                    let dy = (o.min.y - p.y).max(p.y - o.max.y).max(0.0);
                    dx.hypot(dy) <= spec.goal_reach_m
                })
                .collect();
            if !cells.is_empty() {
                furnished[room] = true;
                sites.push(GoalSite {
                    object: Some(i),
                    room,
                    cells,
                });
            }
        }
        for (room, cells) in room_cells.iter().enumerate() {
            if furnished[room] || cells.is_empty() {
                continue;
            }
            let centre = scene.rooms[room].centroid();
            let mut near: Vec<Cell> = cells
                .iter()
                .copied()
                .filter(|&c| (grid.centre(c) - centre).norm() <= 1.0)
                .collect();
            if near.is_empty() {
                near = cells.clone();
            }
            sites.push(GoalSite {
                object: None,
                room,
                cells: near,
            });
        }
        Self {
            scene,
            grid,
            spec,
            room_cells,
            sites,
        }
    }

    /// Whether the scene offers any goal and any other room to start from.
    pub fn can_sample(&self) -> bool {
        let rooms = self.room_cells.iter().filter(|c| !c.is_empty()).count();
        !self.sites.is_empty() && rooms >= 2
    }

    /// One candidate, or `None` when this draw found no start within the geodesic range of its
    /// goal; the caller draws again.
    pub fn sample(&self, rng: &mut impl Rng) -> Option<Candidate> {
        if !self.can_sample() {
            return None;
        }
        let site = &self.sites[rng.random_range(0..self.sites.len())];
        let goal = self
            .grid
            .centre(site.cells[rng.random_range(0..site.cells.len())]);
        let field = GeodesicField::toward(self.grid, &goal)?;
        let rooms: Vec<usize> = (0..self.room_cells.len())
            .filter(|&r| r != site.room && !self.room_cells[r].is_empty())
            .collect();
        for _ in 0..STARTS_PER_GOAL {
            let room = rooms[rng.random_range(0..rooms.len())];
            let cells = &self.room_cells[room];
            let start = self.grid.centre(cells[rng.random_range(0..cells.len())]);
            let start_rotation = habitat::yaw_to_quaternion(
                rng.random_range(-std::f64::consts::PI..std::f64::consts::PI),
            );
            let start_yaw = habitat::quaternion_to_yaw(start_rotation);
            let geodesic_m = field.at(self.grid, &start);
            if !(self.spec.min_geodesic_m..=self.spec.max_geodesic_m).contains(&geodesic_m) {
                continue;
            }
            let path = self.spec.plan(self.grid, &start, &goal)?;
            // The path runs between cell centres; start and goal are cell centres too.
            let route = Route::through(
                self.scene,
                &path.points,
                start_yaw,
                self.spec.expert_spacing_m,
                site.object,
            );
            if route.legs.len() < 2 {
                continue;
            }
            let waypoints = resample(&path.points, self.spec.waypoint_spacing_m);
            return Some(Candidate {
                start,
                start_rotation,
                start_yaw,
                goal,
                geodesic_m,
                field,
                route,
                waypoints,
            });
        }
        None
    }
}

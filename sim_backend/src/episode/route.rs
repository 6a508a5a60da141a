//! What a path through a scene passes: the rooms in order, the doors between them, the turn on
//! entering each, and furniture beside the way. Instructions are written from it.

use nalgebra::{Point2, Vector2};

use crate::Scene;
use crate::robot::wrap_angle;

/// A turn, as an instruction names it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Turn {
    /// Within 35° of straight on.
    Straight,
    /// Counter-clockwise.
    Left,
    /// Clockwise.
    Right,
    /// More than 135° either way.
    Around,
}

impl Turn {
    /// The turn that changes heading by `delta` [rad], positive counter-clockwise.
    pub fn of(delta: f64) -> Self {
        let d = wrap_angle(delta);
        if d.abs() < 35f64.to_radians() {
            Self::Straight
        } else if d.abs() > 135f64.to_radians() {
            Self::Around
        } else if d > 0.0 {
            Self::Left
        } else {
            Self::Right
        }
    }
}

/// One room along a route.
#[derive(Debug, Clone, PartialEq)]
pub struct Leg {
    /// Index into [`Scene::rooms`].
    pub room: usize,
    /// The door the route enters it through, as an index into [`Scene::doors`]; `None` for the
    /// first room, or where rooms meet without a door.
    pub door: Option<usize>,
    /// The turn on entering it; straight on for the first room.
    pub turn: Turn,
    /// A piece of furniture the route passes in this room, as an index into
    /// [`Scene::objects`].
    pub landmark: Option<usize>,
    /// Length of the route inside the room [m].
    pub length_m: f64,
}

/// A path through a scene and what it passes.
#[derive(Debug, Clone, PartialEq)]
pub struct Route {
    /// The path, evenly resampled, start and end included [m].
    pub points: Vec<Point2<f64>>,
    /// Its length [m].
    pub length_m: f64,
    /// The turn from the start heading onto the path.
    pub start_turn: Turn,
    /// The rooms in order; empty when the path touches no room.
    pub legs: Vec<Leg>,
    /// The object the route stops beside, if it stops at one.
    pub goal_object: Option<usize>,
}

/// Rooms entered for less than this are grazed, not passed through [m].
const GRAZE_M: f64 = 0.3;
/// A door further than this from where the route changes room is not the one it used [m].
const DOOR_REACH_M: f64 = 1.5;
/// Furniture further than this from the route is not a landmark of it [m].
const LANDMARK_REACH_M: f64 = 1.5;

impl Route {
    /// Analyses `path` (dense, such as an A* path) in `scene`, for a robot starting with
    /// heading `start_yaw`; the route's points are `path` resampled every `spacing_m`.
    pub fn through(
        scene: &Scene,
        path: &[Point2<f64>],
        start_yaw: f64,
        spacing_m: f64,
        goal_object: Option<usize>,
    ) -> Self {
        let points = resample(path, spacing_m);
        let length_m = polyline_length(&points);
        let start_turn = Turn::of(direction(&points, 0.0, 1.0).map_or(0.0, angle) - start_yaw);
        let legs = legs(scene, path);
        Self {
            points,
            length_m,
            start_turn,
            legs,
            goal_object,
        }
    }

    /// The room the route ends in.
    pub fn goal_room(&self) -> Option<usize> {
        self.legs.last().map(|l| l.room)
    }
}

fn legs(scene: &Scene, path: &[Point2<f64>]) -> Vec<Leg> {
    // Runs of points in one room, with where along the path each begins.
    let along = cumulative(path);
    let mut runs: Vec<(usize, usize, usize)> = Vec::new(); // (room, first, last) point indices
    for (i, p) in path.iter().enumerate() {
        let Some(room) = scene.room_at(p) else {
            continue;
        };
        match runs.last_mut() {
            Some(run) if run.0 == room => run.2 = i,
            _ => runs.push((room, i, i)),
        }
    }
    // Grazed rooms in the middle go; neighbours in the same room merge.
    let n = runs.len();
    let mut kept: Vec<(usize, usize, usize)> = Vec::new();
    for (k, run) in runs.into_iter().enumerate() {
        let inner = k > 0 && k + 1 < n;
        if inner && along[run.2] - along[run.1] < GRAZE_M {
            continue;
        }
        match kept.last_mut() {
            Some(last) if last.0 == run.0 => last.2 = run.2,
            _ => kept.push(run),
        }
    }
    kept.iter()
        .enumerate()
        .map(|(k, &(room, first, last))| {
            let (door, turn) = if k == 0 {
                (None, Turn::Straight)
            } else {
                let from = kept[k - 1].0;
                let at = &path[first];
                let door = nearest_door(scene, from, room, at);
                let entry = door.map_or(along[first], |d| {
                    along[nearest_index(path, &scene.doors[d].position)]
                });
                let before = direction_at(path, &along, entry - 1.0, entry);
                let after = direction_at(path, &along, entry, entry + 1.5);
                let turn = match (before, after) {
                    (Some(b), Some(a)) => Turn::of(angle(a) - angle(b)),
                    _ => Turn::Straight,
                };
                (door, turn)
            };
            let landmark = nearest_object(scene, room, &path[first..=last]);
            Leg {
                room,
                door,
                turn,
                landmark,
                length_m: along[last] - along[first],
            }
        })
        .collect()
}

fn nearest_door(scene: &Scene, a: usize, b: usize, at: &Point2<f64>) -> Option<usize> {
    scene
        .doors
        .iter()
        .enumerate()
        .filter(|(_, d)| d.rooms == [Some(a), Some(b)] || d.rooms == [Some(b), Some(a)])
        .map(|(i, d)| (i, (d.position - at).norm()))
        .filter(|&(_, dist)| dist <= DOOR_REACH_M)
        .min_by(|x, y| x.1.total_cmp(&y.1))
        .map(|(i, _)| i)
}

fn nearest_object(scene: &Scene, room: usize, path: &[Point2<f64>]) -> Option<usize> {
    scene
        .objects
        .iter()
        .enumerate()
        .filter(|(_, o)| o.room == Some(room))
        .map(|(i, o)| {
            let c = o.centre();
            let d = path
                .iter()
                .map(|p| (p - c).norm())
                .fold(f64::INFINITY, f64::min);
            (i, d)
        })
        .filter(|&(_, d)| d <= LANDMARK_REACH_M)
        .min_by(|x, y| x.1.total_cmp(&y.1))
        .map(|(i, _)| i)
}

fn nearest_index(path: &[Point2<f64>], p: &Point2<f64>) -> usize {
    path.iter()
        .enumerate()
        .min_by(|a, b| (a.1 - p).norm().total_cmp(&(b.1 - p).norm()))
        .map_or(0, |(i, _)| i)
}

fn angle(d: Vector2<f64>) -> f64 {
    d.y.atan2(d.x)
}

/// Cumulative length at each point [m].
fn cumulative(path: &[Point2<f64>]) -> Vec<f64> {
    let mut along = Vec::with_capacity(path.len());
    let mut total = 0.0;
    for (i, p) in path.iter().enumerate() {
        if i > 0 {
            total += (p - path[i - 1]).norm();
        }
        along.push(total);
    }
    along
}

/// The point at distance `d` along the path, clamped to its ends.
fn point_at(path: &[Point2<f64>], along: &[f64], d: f64) -> Point2<f64> {
    let i = along
        .partition_point(|&a| a < d)
        .clamp(1, path.len().max(2) - 1);
    if path.len() < 2 {
        return path[0];
    }
    let seg = along[i] - along[i - 1];
    let t = if seg > 0.0 {
        ((d - along[i - 1]) / seg).clamp(0.0, 1.0)
    } else {
        1.0
    };
    path[i - 1] + (path[i] - path[i - 1]) * t
}

/// The direction from the point at `from` to the one at `to` along the path; `None` where they
/// coincide.
fn direction_at(path: &[Point2<f64>], along: &[f64], from: f64, to: f64) -> Option<Vector2<f64>> {
    let d = point_at(path, along, to) - point_at(path, along, from);
    (d.norm() > 1e-9).then_some(d)
}

fn direction(path: &[Point2<f64>], from: f64, to: f64) -> Option<Vector2<f64>> {
    direction_at(path, &cumulative(path), from, to)
}

/// Length of a polyline [m].
pub fn polyline_length(points: &[Point2<f64>]) -> f64 {
    points.windows(2).map(|w| (w[1] - w[0]).norm()).sum()
}

/// The polyline resampled at even spacing of about `spacing_m` along it, its first and last
/// points kept.
pub fn resample(path: &[Point2<f64>], spacing_m: f64) -> Vec<Point2<f64>> {
    if path.len() < 2 {
        return path.to_vec();
    }
    let along = cumulative(path);
    let total = along[along.len() - 1];
    let n = ((total / spacing_m).round() as usize).max(1);
    (0..=n)
        .map(|k| {
            if k == n {
                path[path.len() - 1]
            } else {
                point_at(path, &along, total * k as f64 / n as f64)
            }
        })
        .collect()
}

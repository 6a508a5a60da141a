//! Doors of a procedural house: a random spanning tree of the rooms' shared walls, grown from
//! the corridor or the living room, a few extra loops, and sometimes an open-plan opening
//! between the living room and the kitchen or dining room.

use rand::seq::SliceRandom;
use rand::{RngExt, SeedableRng as _};
use rand_chacha::ChaCha8Rng;

use super::plan::{Plan, Shared, snap};
use crate::scene::Door;

/// Wall left either side of a door [m].
pub const DOOR_MARGIN: f64 = 0.3;
/// Shortest shared wall an open-plan opening takes [m].
const OPEN_PLAN_MIN: f64 = 2.4;

/// A door and the wall stretch it is cut in.
#[derive(Debug, Clone)]
pub struct PlacedDoor {
    pub door: Door,
    /// The two cells either side.
    pub cells: [usize; 2],
    /// The line it is on: `axis` and `fixed` as in [`Shared`].
    pub axis: usize,
    pub fixed: f64,
}

/// Chooses the doors. `widths` is the range of door widths [m]; `walls` are every shared wall
/// between cells, `categories` the rooms'.
pub fn place(
    rng: &mut ChaCha8Rng,
    plan: &Plan,
    walls: &[Shared],
    categories: &[&str],
    widths: (f64, f64),
) -> Vec<PlacedDoor> {
    let min_len = widths.1 + 2.0 * DOOR_MARGIN;
    let room = |c: usize| plan.room_of[c];
    let edges: Vec<&Shared> = walls
        .iter()
        .filter(|s| room(s.a) != room(s.b) && s.len() >= min_len - 1e-9)
        .collect();
    let chosen = spanning_tree(rng, plan, &edges, categories);
    let open_plan = open_plan_edge(rng, plan, &edges, categories);
    let mut doors = Vec::new();
    for (k, s) in edges.iter().enumerate() {
        if open_plan == Some(k) {
            let width = snap(s.len() - 2.0 * DOOR_MARGIN);
            doors.push(door_at(plan, s, (s.lo + s.hi) / 2.0, width));
        } else if chosen[k] {
            let width = snap(rng.random_range(widths.0..=widths.1)).clamp(widths.0, widths.1);
            let lo = s.lo + DOOR_MARGIN + width / 2.0;
            let hi = s.hi - DOOR_MARGIN - width / 2.0;
            let along = if hi > lo {
                snap(rng.random_range(lo..=hi)).clamp(lo, hi)
            } else {
                (lo + hi) / 2.0
            };
            doors.push(door_at(plan, s, along, width));
        }
    }
    doors
}

fn door_at(plan: &Plan, s: &Shared, along: f64, width: f64) -> PlacedDoor {
    PlacedDoor {
        door: Door {
            position: s.point(along),
            width,
            rooms: [Some(plan.room_of[s.a]), Some(plan.room_of[s.b])],
        },
        cells: [s.a, s.b],
        axis: s.axis,
        fixed: s.fixed,
    }
}

/// Which of `edges` get a door: a spanning tree over the rooms from the corridor (else the
/// living room), the corridor's walls first, the bathroom last through one door; then a
/// quarter of the rest, none into the bathroom.
fn spanning_tree(
    rng: &mut ChaCha8Rng,
    plan: &Plan,
    edges: &[&Shared],
    categories: &[&str],
) -> Vec<bool> {
    let room = |c: usize| plan.room_of[c];
    let root = plan.corridor.unwrap_or_else(|| {
        categories
            .iter()
            .position(|&c| c == "living room")
            .unwrap_or(0)
    });
    let mut connected = vec![false; plan.rooms];
    connected[root] = true;
    let mut chosen = vec![false; edges.len()];
    loop {
        let mut frontier: Vec<usize> = (0..edges.len())
            .filter(|&k| connected[room(edges[k].a)] != connected[room(edges[k].b)])
            .collect();
        if frontier.is_empty() {
            break;
        }
        frontier.shuffle(rng);
        frontier.sort_by_key(|&k| {
            let (a, b) = (room(edges[k].a), room(edges[k].b));
            let newcomer = if connected[a] { b } else { a };
            let off_corridor = plan.corridor.is_some_and(|c| a != c && b != c);
            (
                usize::from(categories[newcomer] == "bathroom"),
                usize::from(off_corridor),
            )
        });
        let k = frontier[0];
        chosen[k] = true;
        connected[room(edges[k].a)] = true;
        connected[room(edges[k].b)] = true;
    }
    let mut linked: Vec<(usize, usize)> = Vec::new();
    for (k, s) in edges.iter().enumerate() {
        let pair = (room(s.a).min(room(s.b)), room(s.a).max(room(s.b)));
        if chosen[k] {
            linked.push(pair);
        }
    }
    for (k, s) in edges.iter().enumerate() {
        let pair = (room(s.a).min(room(s.b)), room(s.a).max(room(s.b)));
        let bathroom = categories[pair.0] == "bathroom" || categories[pair.1] == "bathroom";
        if !chosen[k] && !bathroom && !linked.contains(&pair) && rng.random_bool(0.25) {
            chosen[k] = true;
            linked.push(pair);
        }
    }
    chosen
}

/// Half the time, the longest wall between the living room and the kitchen or dining room, when
/// at least [`OPEN_PLAN_MIN`] long, becomes one wide opening.
fn open_plan_edge(
    rng: &mut ChaCha8Rng,
    plan: &Plan,
    edges: &[&Shared],
    categories: &[&str],
) -> Option<usize> {
    // Its own stream, so the choice does not shift every later draw of the house.
    let mut own = ChaCha8Rng::seed_from_u64(rng.random());
    let room = |c: usize| plan.room_of[c];
    let open = |k: &usize| {
        let s = edges[*k];
        let mut pair = [categories[room(s.a)], categories[room(s.b)]];
        pair.sort_unstable();
        s.len() >= OPEN_PLAN_MIN && matches!(pair, ["kitchen" | "dining room", "living room"])
    };
    let best = (0..edges.len())
        .filter(open)
        .max_by(|&i, &j| edges[i].len().total_cmp(&edges[j].len()).then(j.cmp(&i)))?;
    own.random_bool(0.5).then_some(best)
}

//! Furniture of a procedural house: pieces against the walls, a table with chairs in the middle
//! of dining rooms, kitchens and living rooms, clear of the doors, of the openings inside
//! L-shaped rooms and of each other. Each piece has a colour no other piece of its category
//! has, so an instruction naming "the grey sofa" means one sofa.

use nalgebra::Point3;
use rand::seq::SliceRandom;
use rand::{Rng, RngExt};
use rand_chacha::ChaCha8Rng;

use super::doors::PlacedDoor;
use super::passage::Passable;
use super::pieces::{self, Back, Piece};
use super::plan::{Plan, Rect, Shared};
use crate::scene::{COLOURS, Object};

/// Floor kept clear in front of a door, on each side [m].
const DOOR_KEEP_OUT: f64 = 0.7;
/// Gap kept between pieces [m].
const GAP: f64 = 0.25;
/// Walkway kept around a table in the middle of a room [m].
const WALKWAY: f64 = 0.8;

/// A placed piece before it is turned into an [`Object`] and parts.
#[derive(Debug, Clone)]
pub struct Placed {
    pub piece: &'static Piece,
    pub footprint: Rect,
    pub back: Back,
    pub room: usize,
    pub colour: &'static str,
}

impl Placed {
    pub fn object(&self) -> Object {
        let f = &self.footprint;
        Object {
            category: self.piece.category.to_owned(),
            colour: self.colour.to_owned(),
            min: Point3::new(f.x0, f.y0, 0.0),
            max: Point3::new(f.x1, f.y1, self.piece.height),
            room: Some(self.room),
        }
    }
}

/// What furnishing needs to know of the house.
pub struct House<'a> {
    pub plan: &'a Plan,
    pub walls: &'a [Shared],
    pub doors: &'a [PlacedDoor],
    pub categories: &'a [&'static str],
    pub wall_thickness: f64,
}

fn furniture_for(category: &str) -> &'static [&'static str] {
    match category {
        "bedroom" => &[
            "bed",
            "wardrobe",
            "nightstand",
            "nightstand",
            "dresser",
            "desk",
            "chair",
        ],
        "living room" => &[
            "sofa",
            "armchair",
            "tv stand",
            "bookshelf",
            "armchair",
            "cabinet",
        ],
        "kitchen" => &[
            "fridge",
            "stove",
            "sink",
            "cabinet",
            "cabinet",
            "washing machine",
        ],
        "bathroom" => &["toilet", "sink", "bathtub", "shower", "washing machine"],
        "hall" => &["cabinet", "bookshelf", "chest"],
        "office" => &["desk", "chair", "bookshelf", "cabinet"],
        _ => &["cabinet", "armchair", "bookshelf", "chest"],
    }
}

/// Small pieces that fill a room once its own furniture is placed.
fn fillers_for(category: &str) -> &'static [&'static str] {
    match category {
        "bathroom" => &["plant", "stool"],
        "kitchen" => &["stool", "plant", "chest"],
        _ => &["plant", "floor lamp", "side table", "stool", "chest"],
    }
}

/// Furnishes every room: `per_m2` pieces per m² of floor against the walls, within
/// `per_room` (fewest, most), and a table group in the middle of rooms that have one.
pub fn furnish(
    rng: &mut ChaCha8Rng,
    house: &House<'_>,
    per_m2: f64,
    per_room: (usize, usize),
) -> Vec<Placed> {
    let mut placed: Vec<Placed> = Vec::new();
    for room in 0..house.plan.rooms {
        let category = house.categories[room];
        let keep_out = keep_out(house, room);
        let passable = Passable::new(house, room);
        let room_ctx = RoomCtx {
            room,
            keep_out: &keep_out,
            passable: &passable,
        };
        let area = house.plan.room_area(room);
        let wanted =
            ((area * per_m2).round() as usize).clamp(per_room.0, per_room.1.max(per_room.0));
        let mut choices: Vec<&str> = furniture_for(category).to_vec();
        choices[1..].shuffle(rng);
        let mut taken: Vec<Rect> = Vec::new();
        if matches!(category, "dining room" | "kitchen" | "living room") {
            let table = if category == "living room" {
                "coffee table"
            } else {
                "table"
            };
            centre_group(rng, house, &room_ctx, table, &mut taken, &mut placed);
        }
        let mut n = 0;
        let fillers = fillers_for(category);
        let fillers = fillers
            .iter()
            .cycle()
            .skip(rng.random_range(0..fillers.len()));
        for &category in choices
            .iter()
            .chain(fillers)
            .take(wanted * 2 + choices.len())
        {
            if n >= wanted {
                break;
            }
            let Some(p) = pieces::find(category) else {
                continue;
            };
            if let Some((f, back)) = against_a_wall(rng, house, &room_ctx, p, &taken) {
                taken.push(f);
                push(rng, &mut placed, p, f, back, room);
                n += 1;
            }
        }
    }
    placed
}

/// Floor kept clear in `room`: in front of its doors, and along the openings between its
/// cells.
fn keep_out(house: &House<'_>, room: usize) -> Vec<Rect> {
    let mut out: Vec<Rect> = house
        .doors
        .iter()
        .filter(|d| d.door.rooms.contains(&Some(room)))
        .map(|d| {
            // The door's width (and a little) along its wall, DOOR_KEEP_OUT either side of it.
            let mut half = [DOOR_KEEP_OUT; 2];
            half[1 - d.axis] = d.door.width / 2.0 + 0.2;
            let p = d.door.position;
            Rect {
                x0: p.x - half[0],
                y0: p.y - half[1],
                x1: p.x + half[0],
                y1: p.y + half[1],
            }
        })
        .collect();
    let plan = house.plan;
    for s in house.walls {
        if plan.room_of[s.a] == room && plan.room_of[s.b] == room {
            let (a, b) = (s.point(s.lo), s.point(s.hi));
            out.push(Rect {
                x0: a.x.min(b.x) - DOOR_KEEP_OUT,
                y0: a.y.min(b.y) - DOOR_KEEP_OUT,
                x1: a.x.max(b.x) + DOOR_KEEP_OUT,
                y1: a.y.max(b.y) + DOOR_KEEP_OUT,
            });
        }
    }
    out
}

/// The inside of each cell of `room`, clear of the walls.
fn interiors(house: &House<'_>, room: usize) -> Vec<Rect> {
    let inset = house.wall_thickness / 2.0 + 0.02;
    house
        .plan
        .cells_of(room)
        .map(|(_, c)| c.shrunk(inset))
        .collect()
}

/// The room being furnished and what its pieces must keep clear.
struct RoomCtx<'a> {
    room: usize,
    keep_out: &'a [Rect],
    passable: &'a Passable,
}

/// Whether footprint `f` lies inside the room, clear of its keep-outs and of the pieces
/// `taken`, and leaves the room passable.
fn fits(f: &Rect, interiors: &[Rect], ctx: &RoomCtx<'_>, taken: &[Rect]) -> bool {
    interiors.iter().any(|i| f.inside(i))
        && !ctx.keep_out.iter().any(|k| k.overlaps(f, 0.0))
        && !taken.iter().any(|q| q.overlaps(f, GAP))
        && ctx.passable.with(taken, f)
}

/// Where along a wall a piece is tried, from a random start [m].
const SLIDE_STEP: f64 = 0.1;

/// A footprint for `p` with its back to a wall of `room`: each cell's sides in random order,
/// each slid along from a random start until the piece fits.
fn against_a_wall(
    rng: &mut ChaCha8Rng,
    house: &House<'_>,
    ctx: &RoomCtx<'_>,
    p: &Piece,
    taken: &[Rect],
) -> Option<(Rect, Back)> {
    let inside = interiors(house, ctx.room);
    let mut walls: Vec<(usize, Back)> = (0..inside.len())
        .flat_map(|c| (0..4).map(move |side| (c, side)))
        .collect();
    walls.shuffle(rng);
    for (c, side) in walls {
        let w = rng.random_range(p.width.0..=p.width.1);
        let along = if side < 2 {
            inside[c].width()
        } else {
            inside[c].depth()
        };
        if along < w {
            continue;
        }
        let steps = ((along - w) / SLIDE_STEP).floor() as usize + 1;
        let first = rng.random_range(0..steps);
        for k in 0..steps {
            let start = ((first + k) % steps) as f64 * SLIDE_STEP;
            let f = against(&inside[c], side, start, w, p.depth);
            if fits(&f, &inside, ctx, taken) {
                return Some((f, side));
            }
        }
    }
    None
}

/// A table in the middle of a cell of `room`, a walkway around it, and chairs along its long
/// sides.
fn centre_group(
    rng: &mut ChaCha8Rng,
    house: &House<'_>,
    ctx: &RoomCtx<'_>,
    table: &str,
    taken: &mut Vec<Rect>,
    placed: &mut Vec<Placed>,
) {
    let room = ctx.room;
    let (Some(t), Some(chair)) = (pieces::find(table), pieces::find("chair")) else {
        return;
    };
    let inside = interiors(house, room);
    let chairs = table == "table";
    let reach = if chairs { chair.depth + 0.1 } else { 0.0 };
    for _ in 0..20 {
        let cell = inside[rng.random_range(0..inside.len())];
        let (w, d) = (rng.random_range(t.width.0..=t.width.1), t.depth);
        let free = cell.shrunk(WALKWAY);
        let along_x = free.width() >= free.depth();
        let ((wx, wy), (rx, ry)) = if along_x {
            ((w, d), (0.0, reach))
        } else {
            ((d, w), (reach, 0.0))
        };
        let spare_x = free.width() - wx - 2.0 * rx;
        let spare_y = free.depth() - wy - 2.0 * ry;
        if spare_x < 0.0 || spare_y < 0.0 {
            continue;
        }
        let x0 = free.x0 + rx + rng.random_range(0.0..=spare_x);
        let y0 = free.y0 + ry + rng.random_range(0.0..=spare_y);
        let f = Rect {
            x0,
            y0,
            x1: x0 + wx,
            y1: y0 + wy,
        };
        let group = Rect {
            x0: f.x0 - rx,
            y0: f.y0 - ry,
            x1: f.x1 + rx,
            y1: f.y1 + ry,
        };
        if !fits(&group, &inside, ctx, taken) {
            continue;
        }
        taken.push(group);
        push(rng, placed, t, f, 0, room);
        if chairs {
            seat_around(rng, placed, chair, &f, along_x, room);
        }
        return;
    }
}

/// Chairs along both long sides of table `f`, two a side when it is long enough, backs away
/// from it.
fn seat_around(
    rng: &mut ChaCha8Rng,
    placed: &mut Vec<Placed>,
    chair: &'static Piece,
    f: &Rect,
    along_x: bool,
    room: usize,
) {
    let cw = rng.random_range(chair.width.0..=chair.width.1);
    let (lo, hi) = if along_x { (f.x0, f.x1) } else { (f.y0, f.y1) };
    let per_side = if hi - lo >= 1.2 { 2 } else { 1 };
    for k in 0..per_side {
        let mid = lo + (hi - lo) * (k as f64 + 0.5) / per_side as f64;
        let (a, b) = (mid - cw / 2.0, mid + cw / 2.0);
        let (near, far) = (0.1, 0.1 + chair.depth);
        let sides = if along_x {
            [
                (
                    Rect {
                        x0: a,
                        x1: b,
                        y0: f.y0 - far,
                        y1: f.y0 - near,
                    },
                    0,
                ),
                (
                    Rect {
                        x0: a,
                        x1: b,
                        y0: f.y1 + near,
                        y1: f.y1 + far,
                    },
                    1,
                ),
            ]
        } else {
            [
                (
                    Rect {
                        x0: f.x0 - far,
                        x1: f.x0 - near,
                        y0: a,
                        y1: b,
                    },
                    2,
                ),
                (
                    Rect {
                        x0: f.x1 + near,
                        x1: f.x1 + far,
                        y0: a,
                        y1: b,
                    },
                    3,
                ),
            ]
        };
        for (footprint, back) in sides {
            push(rng, placed, chair, footprint, back, room);
        }
    }
}

/// Records a piece in a colour no other piece of its category has yet (any, once all are).
fn push(
    rng: &mut impl Rng,
    placed: &mut Vec<Placed>,
    piece: &'static Piece,
    footprint: Rect,
    back: Back,
    room: usize,
) {
    let taken: Vec<&str> = placed
        .iter()
        .filter(|q| q.piece.category == piece.category)
        .map(|q| q.colour)
        .collect();
    let mut free: Vec<&'static str> = COLOURS
        .iter()
        .map(|c| c.name)
        .filter(|n| !taken.contains(n))
        .collect();
    if free.is_empty() {
        free = COLOURS.iter().map(|c| c.name).collect();
    }
    let colour = free[rng.random_range(0..free.len())];
    placed.push(Placed {
        piece,
        footprint,
        back,
        room,
        colour,
    });
}

/// A footprint `w` wide and `d` deep with its back to side `side` of `interior`, `start`
/// along that side.
fn against(interior: &Rect, side: Back, start: f64, w: f64, d: f64) -> Rect {
    let i = interior;
    match side {
        0 => Rect {
            x0: i.x0 + start,
            y0: i.y0,
            x1: i.x0 + start + w,
            y1: i.y0 + d,
        },
        1 => Rect {
            x0: i.x0 + start,
            y0: i.y1 - d,
            x1: i.x0 + start + w,
            y1: i.y1,
        },
        2 => Rect {
            x0: i.x0,
            y0: i.y0 + start,
            x1: i.x0 + d,
            y1: i.y0 + start + w,
        },
        _ => Rect {
            x0: i.x1 - d,
            y0: i.y0 + start,
            x1: i.x1,
            y1: i.y0 + start + w,
        },
    }
}

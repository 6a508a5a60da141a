//! Procedural apartments: rooms from a recursive split of a rectangle, doors on a spanning tree
//! of the rooms' shared walls, furniture against the walls. Deterministic from a seed.

use nalgebra::{Point2, Point3, Vector2};
use rand::seq::SliceRandom;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use robovln_config::SceneConfig;

use super::build::{MeshBuilder, Opening};
use super::palette::{CEILING, COLOURS, WALL, floor_for};
use super::{Door, Object, Room, STRUCTURE_ID, Scene};
use crate::SimError;

/// Largest seed the generator takes.
pub const MAX_SEED: u64 = u32::MAX as u64;

/// Shortest side of a room [m].
const MIN_SIDE: f64 = 2.4;
/// Height of door openings [m].
const DOOR_HEIGHT: f64 = 2.1;
/// Wall left either side of a door [m].
const DOOR_MARGIN: f64 = 0.3;
/// Floor kept clear in front of a door, on each side [m].
const DOOR_KEEP_OUT: f64 = 1.1;

/// Axis-aligned room outline [m].
#[derive(Debug, Clone, Copy, PartialEq)]
struct Rect {
    x0: f64,
    y0: f64,
    x1: f64,
    y1: f64,
}

impl Rect {
    fn width(&self) -> f64 {
        self.x1 - self.x0
    }
    fn depth(&self) -> f64 {
        self.y1 - self.y0
    }
    fn area(&self) -> f64 {
        self.width() * self.depth()
    }
    fn overlaps(&self, o: &Rect, margin: f64) -> bool {
        self.x0 < o.x1 + margin
            && o.x0 < self.x1 + margin
            && self.y0 < o.y1 + margin
            && o.y0 < self.y1 + margin
    }
    fn inside(&self, o: &Rect) -> bool {
        self.x0 >= o.x0 && self.x1 <= o.x1 && self.y0 >= o.y0 && self.y1 <= o.y1
    }
}

/// A straight stretch two rooms share: the line `fixed` on `axis` (0: x = fixed, 1: y = fixed),
/// from `lo` to `hi` along the other axis.
#[derive(Debug, Clone, Copy)]
struct Shared {
    a: usize,
    b: usize,
    axis: usize,
    fixed: f64,
    lo: f64,
    hi: f64,
}

/// Generates the apartment of `seed`.
pub fn generate(seed: u64, cfg: &SceneConfig) -> Result<Scene, SimError> {
    if seed > MAX_SEED {
        return Err(SimError::SeedOutOfRange {
            seed,
            max: MAX_SEED,
        });
    }
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let wanted = rng.random_range(cfg.rooms_min..=cfg.rooms_max) as usize;
    let rects = split_plan(&mut rng, wanted);
    let shared = shared_walls(&rects, cfg.door_width_m + 2.0 * DOOR_MARGIN);
    let categories = assign_categories(&rects, &shared);
    let doors = place_doors(&mut rng, &rects, &shared, &categories, cfg.door_width_m);

    let rooms = name_rooms(&rects, &categories);
    let objects = furnish(&mut rng, &rects, &rooms, &doors, cfg);

    let mut b = MeshBuilder::new();
    for (rect, room) in rects.iter().zip(&rooms) {
        let floor = floor_for(&room.category);
        let c = |x: f64, y: f64, z: f64| Point3::new(x, y, z);
        b.quad(
            [
                c(rect.x0, rect.y0, 0.0),
                c(rect.x1, rect.y0, 0.0),
                c(rect.x1, rect.y1, 0.0),
                c(rect.x0, rect.y1, 0.0),
            ],
            floor,
            STRUCTURE_ID,
        );
        let h = cfg.wall_height_m;
        b.quad(
            [
                c(rect.x0, rect.y1, h),
                c(rect.x1, rect.y1, h),
                c(rect.x1, rect.y0, h),
                c(rect.x0, rect.y0, h),
            ],
            CEILING,
            STRUCTURE_ID,
        );
    }
    build_walls(&mut b, &rects, &shared, &doors, cfg);
    for (k, o) in objects.iter().enumerate() {
        let rgb = COLOURS
            .iter()
            .find(|c| c.name == o.colour)
            .map_or(WALL, |c| c.rgb);
        b.aabb(o.min, o.max, rgb, k as u32 + 1);
    }
    Ok(Scene {
        name: format!("procedural-{seed}"),
        mesh: b.finish(),
        floor_z: 0.0,
        rooms,
        objects,
        doors,
        notes: Vec::new(),
    })
}

fn snap(v: f64) -> f64 {
    (v * 20.0).round() / 20.0
}

/// Splits a rectangle of about 15 m² per room until it holds `wanted` rooms, or no room is
/// long enough to halve.
fn split_plan(rng: &mut ChaCha8Rng, wanted: usize) -> Vec<Rect> {
    let area = wanted as f64 * rng.random_range(12.0..18.0);
    let aspect = rng.random_range(1.0..1.6);
    let width = snap((area * aspect).sqrt());
    let depth = snap(area / width).max(MIN_SIDE * 2.0);
    let mut rects = vec![Rect {
        x0: 0.0,
        y0: 0.0,
        x1: width,
        y1: depth,
    }];
    while rects.len() < wanted {
        let mut order: Vec<usize> = (0..rects.len()).collect();
        order.sort_by(|&i, &j| rects[j].area().total_cmp(&rects[i].area()).then(i.cmp(&j)));
        let Some(&i) = order
            .iter()
            .find(|&&i| rects[i].width().max(rects[i].depth()) >= 2.0 * MIN_SIDE)
        else {
            break;
        };
        let r = rects[i];
        let t = rng.random_range(0.38..0.62);
        let (first, second) = if r.width() >= r.depth() {
            let x = snap(r.x0 + r.width() * t).clamp(r.x0 + MIN_SIDE, r.x1 - MIN_SIDE);
            (Rect { x1: x, ..r }, Rect { x0: x, ..r })
        } else {
            let y = snap(r.y0 + r.depth() * t).clamp(r.y0 + MIN_SIDE, r.y1 - MIN_SIDE);
            (Rect { y1: y, ..r }, Rect { y0: y, ..r })
        };
        rects[i] = first;
        rects.push(second);
    }
    rects
}

/// Every stretch of wall two rooms share that is long enough for a door.
fn shared_walls(rects: &[Rect], min_len: f64) -> Vec<Shared> {
    let mut out = Vec::new();
    let close = |a: f64, b: f64| (a - b).abs() < 1e-6;
    for a in 0..rects.len() {
        for b in a + 1..rects.len() {
            let (ra, rb) = (rects[a], rects[b]);
            let mut push = |axis: usize, fixed: f64, lo: f64, hi: f64| {
                if hi - lo >= min_len - 1e-9 {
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

/// The largest room is the living room and the smallest the bathroom; in larger apartments the
/// best-connected of the rest is the hall; the others are kitchen, bedroom, office, dining room,
/// then more bedrooms.
fn assign_categories(rects: &[Rect], shared: &[Shared]) -> Vec<&'static str> {
    let n = rects.len();
    let mut categories = vec![""; n];
    let mut by_area: Vec<usize> = (0..n).collect();
    by_area.sort_by(|&i, &j| rects[j].area().total_cmp(&rects[i].area()).then(i.cmp(&j)));
    categories[by_area[0]] = "living room";
    categories[by_area[n - 1]] = "bathroom";
    if n >= 5 {
        let degree = |i: usize| shared.iter().filter(|s| s.a == i || s.b == i).count();
        if let Some(&hall) = by_area[1..n - 1]
            .iter()
            .max_by(|&&i, &&j| degree(i).cmp(&degree(j)).then(j.cmp(&i)))
        {
            categories[hall] = "hall";
        }
    }
    let mut rest = ["kitchen", "bedroom", "office", "dining room"].into_iter();
    for &i in &by_area {
        if categories[i].is_empty() {
            categories[i] = rest.next().unwrap_or("bedroom");
        }
    }
    categories
}

fn name_rooms(rects: &[Rect], categories: &[&'static str]) -> Vec<Room> {
    let mut rooms = Vec::with_capacity(rects.len());
    for (i, (r, &category)) in rects.iter().zip(categories).enumerate() {
        let earlier = categories[..i].iter().filter(|&&c| c == category).count();
        let name = if earlier == 0 {
            category.to_owned()
        } else {
            format!("{category} {}", earlier + 1)
        };
        rooms.push(Room {
            name,
            category: category.to_owned(),
            polygon: vec![
                Point2::new(r.x0, r.y0),
                Point2::new(r.x1, r.y0),
                Point2::new(r.x1, r.y1),
                Point2::new(r.x0, r.y1),
            ],
        });
    }
    rooms
}

/// Doors on a random spanning tree of the shared walls, grown from the living room, plus a few
/// extra loops; the bathroom keeps a single door.
fn place_doors(
    rng: &mut ChaCha8Rng,
    rects: &[Rect],
    shared: &[Shared],
    categories: &[&str],
    width: f64,
) -> Vec<Door> {
    let n = rects.len();
    let root = categories
        .iter()
        .position(|&c| c == "living room")
        .unwrap_or(0);
    let mut connected = vec![false; n];
    connected[root] = true;
    let mut chosen = vec![false; shared.len()];
    loop {
        let mut frontier: Vec<usize> = (0..shared.len())
            .filter(|&k| connected[shared[k].a] != connected[shared[k].b])
            .collect();
        if frontier.is_empty() {
            break;
        }
        frontier.shuffle(rng);
        // Reach the bathroom last, through one door only.
        frontier.sort_by_key(|&k| {
            let s = &shared[k];
            let newcomer = if connected[s.a] { s.b } else { s.a };
            usize::from(categories[newcomer] == "bathroom")
        });
        let k = frontier[0];
        chosen[k] = true;
        connected[shared[k].a] = true;
        connected[shared[k].b] = true;
    }
    for (k, s) in shared.iter().enumerate() {
        let touches_bathroom = categories[s.a] == "bathroom" || categories[s.b] == "bathroom";
        if !chosen[k] && !touches_bathroom && rng.random_bool(0.25) {
            chosen[k] = true;
        }
    }
    let mut doors = Vec::new();
    for (k, s) in shared.iter().enumerate().filter(|&(k, _)| chosen[k]) {
        let lo = s.lo + DOOR_MARGIN + width / 2.0;
        let hi = s.hi - DOOR_MARGIN - width / 2.0;
        let along = if hi > lo {
            snap(rng.random_range(lo..=hi)).clamp(lo, hi)
        } else {
            (lo + hi) / 2.0
        };
        let position = if s.axis == 0 {
            Point2::new(s.fixed, along)
        } else {
            Point2::new(along, s.fixed)
        };
        let _ = k;
        doors.push(Door {
            position,
            width,
            rooms: [Some(s.a), Some(s.b)],
        });
    }
    doors
}

/// Walls along every room side: outer walls once, shared walls once, with door openings cut.
/// Each wall runs half a thickness past its ends so corners close.
fn build_walls(
    b: &mut MeshBuilder,
    rects: &[Rect],
    shared: &[Shared],
    doors: &[Door],
    cfg: &SceneConfig,
) {
    let t = cfg.wall_thickness_m;
    let h = cfg.wall_height_m;
    for (i, r) in rects.iter().enumerate() {
        // (axis, fixed, lo, hi): the four sides.
        let sides = [
            (1, r.y0, r.x0, r.x1),
            (1, r.y1, r.x0, r.x1),
            (0, r.x0, r.y0, r.y1),
            (0, r.x1, r.y0, r.y1),
        ];
        for (axis, fixed, lo, hi) in sides {
            let mut covered: Vec<(f64, f64, Option<usize>)> = Vec::new();
            for s in shared
                .iter()
                .filter(|s| (s.a == i || s.b == i) && s.axis == axis)
            {
                if (s.fixed - fixed).abs() < 1e-6 {
                    let other = if s.a == i { s.b } else { s.a };
                    covered.push((s.lo, s.hi, Some(other)));
                }
            }
            // Sides touched by a neighbour along a stretch too short for a door are walls too.
            for (j, o) in rects.iter().enumerate() {
                if j == i {
                    continue;
                }
                let (ofixed_a, ofixed_b, olo, ohi) = if axis == 0 {
                    (o.x0, o.x1, o.y0, o.y1)
                } else {
                    (o.y0, o.y1, o.x0, o.x1)
                };
                let touches = (ofixed_a - fixed).abs() < 1e-6 || (ofixed_b - fixed).abs() < 1e-6;
                let (clo, chi) = (lo.max(olo), hi.min(ohi));
                if touches && chi > clo + 1e-6 && !covered.iter().any(|c| c.2 == Some(j)) {
                    covered.push((clo, chi, Some(j)));
                }
            }
            covered.sort_by(|x, y| x.0.total_cmp(&y.0));
            let mut at = lo;
            let mut spans: Vec<(f64, f64, Option<usize>)> = Vec::new();
            for &(clo, chi, other) in &covered {
                if clo > at + 1e-6 {
                    spans.push((at, clo, None));
                }
                spans.push((clo.max(at), chi, other));
                at = at.max(chi);
            }
            if hi > at + 1e-6 {
                spans.push((at, hi, None));
            }
            for (slo, shi, other) in spans {
                // A shared wall is built by the lower-numbered room only.
                if other.is_some_and(|j| j < i) {
                    continue;
                }
                let (start, end) = (slo - t / 2.0, shi + t / 2.0);
                let point = |along: f64| {
                    if axis == 0 {
                        Point2::new(fixed, along)
                    } else {
                        Point2::new(along, fixed)
                    }
                };
                let openings: Vec<Opening> = doors
                    .iter()
                    .filter(|d| {
                        other.is_some_and(|j| {
                            d.rooms == [Some(i), Some(j)] || d.rooms == [Some(j), Some(i)]
                        })
                    })
                    .filter_map(|d| {
                        let (dfixed, dalong) = if axis == 0 {
                            (d.position.x, d.position.y)
                        } else {
                            (d.position.y, d.position.x)
                        };
                        ((dfixed - fixed).abs() < 1e-6 && dalong > slo && dalong < shi).then(|| {
                            Opening {
                                from: dalong - d.width / 2.0 - start,
                                to: dalong + d.width / 2.0 - start,
                                bottom: 0.0,
                                top: DOOR_HEIGHT.min(h),
                            }
                        })
                    })
                    .collect();
                b.wall(
                    point(start),
                    point(end),
                    t,
                    0.0,
                    h,
                    &openings,
                    WALL,
                    STRUCTURE_ID,
                );
            }
        }
    }
}

/// A furniture category: its size ranges and whether it may stand away from the walls.
struct Piece {
    category: &'static str,
    /// Along the wall [m].
    width: (f64, f64),
    /// Out from the wall [m].
    depth: f64,
    height: f64,
}

const fn piece(category: &'static str, width: (f64, f64), depth: f64, height: f64) -> Piece {
    Piece {
        category,
        width,
        depth,
        height,
    }
}

const CATALOGUE: [Piece; 18] = [
    piece("bed", (1.4, 1.8), 2.0, 0.55),
    piece("nightstand", (0.45, 0.5), 0.4, 0.55),
    piece("wardrobe", (1.0, 1.6), 0.6, 2.0),
    piece("dresser", (0.9, 1.2), 0.5, 0.85),
    piece("sofa", (1.8, 2.3), 0.9, 0.85),
    piece("armchair", (0.8, 0.9), 0.85, 0.85),
    piece("tv stand", (1.2, 1.6), 0.45, 0.5),
    piece("bookshelf", (0.8, 1.2), 0.35, 1.9),
    piece("plant", (0.4, 0.5), 0.45, 1.1),
    piece("table", (1.2, 1.6), 0.8, 0.75),
    piece("chair", (0.45, 0.5), 0.45, 0.9),
    piece("fridge", (0.7, 0.75), 0.7, 1.8),
    piece("stove", (0.6, 0.65), 0.6, 0.9),
    piece("cabinet", (0.8, 1.2), 0.5, 0.9),
    piece("sink", (0.6, 0.7), 0.5, 0.85),
    piece("toilet", (0.45, 0.5), 0.7, 0.75),
    piece("bathtub", (1.6, 1.7), 0.75, 0.55),
    piece("desk", (1.2, 1.5), 0.7, 0.75),
];

fn furniture_for(category: &str) -> &'static [&'static str] {
    match category {
        "bedroom" => &["bed", "wardrobe", "nightstand", "dresser", "plant", "chair"],
        "living room" => &[
            "sofa",
            "armchair",
            "tv stand",
            "bookshelf",
            "plant",
            "table",
        ],
        "kitchen" => &["fridge", "stove", "cabinet", "sink", "table", "chair"],
        "bathroom" => &["toilet", "sink", "bathtub", "cabinet"],
        "hall" => &["cabinet", "plant", "bookshelf", "chair"],
        "office" => &["desk", "chair", "bookshelf", "cabinet", "plant"],
        _ => &["table", "chair", "cabinet", "plant", "armchair"],
    }
}

/// Furniture against the walls, clear of the doors and of each other, each in a colour no other
/// piece of its category has, so an instruction naming "the grey sofa" means one sofa.
fn furnish(
    rng: &mut ChaCha8Rng,
    rects: &[Rect],
    rooms: &[Room],
    doors: &[Door],
    cfg: &SceneConfig,
) -> Vec<Object> {
    let t = cfg.wall_thickness_m;
    let mut objects: Vec<Object> = Vec::new();
    let mut used: Vec<(&str, &str)> = Vec::new();
    for (i, (r, room)) in rects.iter().zip(rooms).enumerate() {
        let interior = Rect {
            x0: r.x0 + t / 2.0 + 0.02,
            y0: r.y0 + t / 2.0 + 0.02,
            x1: r.x1 - t / 2.0 - 0.02,
            y1: r.y1 - t / 2.0 - 0.02,
        };
        let keep_out: Vec<Rect> = doors
            .iter()
            .filter(|d| d.rooms.contains(&Some(i)))
            .map(|d| {
                let half = d.width / 2.0 + 0.2;
                Rect {
                    x0: d.position.x - half.max(DOOR_KEEP_OUT),
                    y0: d.position.y - half.max(DOOR_KEEP_OUT),
                    x1: d.position.x + half.max(DOOR_KEEP_OUT),
                    y1: d.position.y + half.max(DOOR_KEEP_OUT),
                }
            })
            .collect();
        let wanted = rng.random_range(cfg.furniture_min..=cfg.furniture_max) as usize;
        let mut choices: Vec<&str> = furniture_for(&room.category).to_vec();
        choices[1..].shuffle(rng);
        let mut placed: Vec<Rect> = Vec::new();
        for &category in choices.iter().take(wanted) {
            let Some(p) = CATALOGUE.iter().find(|p| p.category == category) else {
                continue;
            };
            for _ in 0..40 {
                let w = rng.random_range(p.width.0..=p.width.1);
                let side = rng.random_range(0..4);
                let footprint = against_wall(rng, &interior, side, w, p.depth);
                let Some(f) = footprint else { continue };
                if !f.inside(&interior)
                    || keep_out.iter().any(|k| k.overlaps(&f, 0.0))
                    || placed.iter().any(|q| q.overlaps(&f, 0.3))
                {
                    continue;
                }
                placed.push(f);
                let taken: Vec<&str> = used
                    .iter()
                    .filter(|u| u.0 == category)
                    .map(|u| u.1)
                    .collect();
                let mut free: Vec<&str> = COLOURS
                    .iter()
                    .map(|c| c.name)
                    .filter(|n| !taken.contains(n))
                    .collect();
                if free.is_empty() {
                    free = COLOURS.iter().map(|c| c.name).collect();
                }
                let colour = free[rng.random_range(0..free.len())];
                used.push((category, colour));
                objects.push(Object {
                    category: category.to_owned(),
                    colour: colour.to_owned(),
                    min: Point3::new(f.x0, f.y0, 0.0),
                    max: Point3::new(f.x1, f.y1, p.height),
                    room: Some(i),
                });
                break;
            }
        }
    }
    objects
}

/// A footprint `w` wide and `d` deep with its back to side `side` of `interior`.
fn against_wall(
    rng: &mut ChaCha8Rng,
    interior: &Rect,
    side: usize,
    w: f64,
    d: f64,
) -> Option<Rect> {
    let along = if side < 2 {
        interior.width()
    } else {
        interior.depth()
    };
    if along < w {
        return None;
    }
    let start = snap(rng.random_range(0.0..=(along - w)));
    let _ = Vector2::<f64>::zeros();
    Some(match side {
        0 => Rect {
            x0: interior.x0 + start,
            y0: interior.y0,
            x1: interior.x0 + start + w,
            y1: interior.y0 + d,
        },
        1 => Rect {
            x0: interior.x0 + start,
            y0: interior.y1 - d,
            x1: interior.x0 + start + w,
            y1: interior.y1,
        },
        2 => Rect {
            x0: interior.x0,
            y0: interior.y0 + start,
            x1: interior.x0 + d,
            y1: interior.y0 + start + w,
        },
        _ => Rect {
            x0: interior.x1 - d,
            y0: interior.y0 + start,
            x1: interior.x1,
            y1: interior.y0 + start + w,
        },
    })
}

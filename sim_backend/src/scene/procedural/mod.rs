//! Procedural houses: a floor plan of rectangular cells grouped into rooms (L-shaped rooms,
//! corridors with rooms along them, open-plan living rooms), doors of real widths on a spanning
//! tree of the rooms, furniture built in parts against the walls and around tables, and floor
//! textures and wall paints varied per room. Deterministic from a seed.

mod doors;
mod furnish;
mod library;
mod materials;
mod passage;
mod pieces;
mod plan;
mod walls;

use nalgebra::Point3;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use robovln_config::SceneConfig;

pub use self::library::FurnitureLibrary;

use self::furnish::House;
use self::plan::{Plan, Rect, outline, shared_walls};
use super::build::MeshBuilder;
use super::palette::{CEILING, COLOURS, WALL};
use super::{Door, NO_TEXTURE, Room, STRUCTURE_ID, Scene};
use crate::SimError;

/// Largest seed the generator takes.
pub const MAX_SEED: u64 = u32::MAX as u64;

/// Generates the house of `seed`, its furniture built in parts.
pub fn generate(seed: u64, cfg: &SceneConfig) -> Result<Scene, SimError> {
    generate_with(seed, cfg, None)
}

/// Generates the house of `seed`, its furniture drawn from `library`'s catalog models where
/// a category has one and built in parts where not. The layout is the same either way.
pub fn generate_with(
    seed: u64,
    cfg: &SceneConfig,
    library: Option<&FurnitureLibrary>,
) -> Result<Scene, SimError> {
    if seed > MAX_SEED {
        return Err(SimError::SeedOutOfRange {
            seed,
            max: MAX_SEED,
        });
    }
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let wanted = rng.random_range(cfg.rooms_min..=cfg.rooms_max) as usize;
    let plan = plan::draw(&mut rng, wanted);
    let walls = shared_walls(&plan.cells, 0.0);
    let categories = assign_categories(&plan, &walls);
    let widths = (cfg.door_width_min_m, cfg.door_width_m);
    let placed_doors = doors::place(&mut rng, &plan, &walls, &categories, widths);
    let rooms = name_rooms(&plan, &categories);
    let house = House {
        plan: &plan,
        walls: &walls,
        doors: &placed_doors,
        categories: &categories,
        wall_thickness: cfg.wall_thickness_m,
    };
    let per_room = (cfg.furniture_min as usize, cfg.furniture_max as usize);
    let placed = furnish::furnish(&mut rng, &house, cfg.furniture_per_m2, per_room);

    let mut b = MeshBuilder::new();
    let (floors, paints) =
        materials_and_ceilings(&mut rng, &mut b, &plan, &categories, cfg.wall_height_m);
    let spec = walls::WallSpec {
        thickness: cfg.wall_thickness_m,
        height: cfg.wall_height_m,
    };
    walls::build(&mut b, &plan, &walls, &placed_doors, &paints, spec);
    emit_furniture(&mut b, &placed, seed, library);
    build_floors(&mut b, &plan, &floors);
    let doors: Vec<Door> = placed_doors.into_iter().map(|d| d.door).collect();
    Ok(Scene {
        name: format!("procedural-{seed}"),
        mesh: b.finish(),
        floor_z: 0.0,
        rooms,
        objects: placed.iter().map(furnish::Placed::object).collect(),
        doors,
        notes: Vec::new(),
    })
}

/// Draws every placed piece: a catalog model from `library` where its category has one, its
/// parts otherwise. The model is picked by a stream of its own, so the layout does not
/// depend on the library.
fn emit_furniture(
    b: &mut MeshBuilder,
    placed: &[furnish::Placed],
    seed: u64,
    library: Option<&FurnitureLibrary>,
) {
    let mut picks = ChaCha8Rng::seed_from_u64(seed ^ 0x5eed_f00d_ca7a_1065);
    for (k, p) in placed.iter().enumerate() {
        let rgb = COLOURS
            .iter()
            .find(|c| c.name == p.colour)
            .map_or(WALL, |c| c.rgb);
        let (f, height, id) = (&p.footprint, p.piece.height, k as u32 + 1);
        let pick: u64 = picks.random();
        let drawn = library.and_then(|l| l.emit(b, p, rgb, id, pick)).is_some();
        if !drawn {
            pieces::emit(b, p.piece.shape, f, height, p.back, rgb, id);
        }
    }
}

/// A room's floor: the texture it shows, its tint and the metres one copy covers.
struct Floor {
    texture: u32,
    tint: [u8; 3],
    metres: f64,
}

/// Draws each room's floor material and wall paint, adds the floor textures in use, and builds
/// the ceilings; the floors are built last ([`build_floors`]). Only textures some floor shows
/// are added, in the order of [`materials::FLOORS`], as a saved house loads them back.
fn materials_and_ceilings(
    rng: &mut ChaCha8Rng,
    b: &mut MeshBuilder,
    plan: &Plan,
    categories: &[&str],
    height: f64,
) -> (Vec<Floor>, Vec<[u8; 3]>) {
    let mut drawn = Vec::with_capacity(plan.rooms);
    let mut paints = Vec::with_capacity(plan.rooms);
    for category in categories {
        drawn.push(materials::draw_floor(rng, category));
        paints.push(materials::draw_paint(rng));
    }
    let textures: Vec<Option<u32>> = materials::FLOORS
        .iter()
        .enumerate()
        .map(|(kind, k)| {
            let used = drawn.iter().any(|&(d, _)| d == kind);
            used.then(|| b.add_texture(materials::texture(k)))
        })
        .collect();
    let mut floors = Vec::with_capacity(plan.rooms);
    for (room, &(kind, tint)) in drawn.iter().enumerate() {
        floors.push(Floor {
            texture: textures[kind].unwrap_or(NO_TEXTURE),
            tint,
            metres: materials::FLOORS[kind].metres,
        });
        for (_, r) in plan.cells_of(room) {
            let c = |x: f64, y: f64| Point3::new(x, y, height);
            b.quad(
                [c(r.x0, r.y1), c(r.x1, r.y1), c(r.x1, r.y0), c(r.x0, r.y0)],
                CEILING,
                STRUCTURE_ID,
            );
        }
    }
    (floors, paints)
}

/// Every cell's floor, grouped by texture after all untextured triangles, the order GLB export
/// writes them in, so a saved house loads back identical.
fn build_floors(b: &mut MeshBuilder, plan: &Plan, floors: &[Floor]) {
    let mut cells: Vec<(usize, &Rect)> = plan.cells.iter().enumerate().collect();
    cells.sort_by_key(|&(c, _)| (floors[plan.room_of[c]].texture, c));
    for (c, r) in cells {
        let f = &floors[plan.room_of[c]];
        floor_quad(b, r, f.texture, f.tint, f.metres);
    }
}

/// A floor quad over `r` showing `texture` once every `metres`, in world-anchored coordinates
/// so neighbouring cells of one room continue the pattern.
fn floor_quad(b: &mut MeshBuilder, r: &Rect, texture: u32, tint: [u8; 3], metres: f64) {
    let corner = |x: f64, y: f64| {
        (
            Point3::new(x, y, 0.0),
            [(x / metres) as f32, (y / metres) as f32],
        )
    };
    let q = [
        corner(r.x0, r.y0),
        corner(r.x1, r.y0),
        corner(r.x1, r.y1),
        corner(r.x0, r.y1),
    ];
    for [i, j, k] in [[0, 1, 2], [0, 2, 3]] {
        b.textured_triangle(
            [q[i].0, q[j].0, q[k].0],
            [q[i].1, q[j].1, q[k].1],
            texture,
            tint,
            STRUCTURE_ID,
        );
    }
}

/// The corridor is the hall and the room at its end the living room; otherwise the largest
/// room is the living room and, in larger houses, the best-connected of the rest the hall. The
/// smallest room is the bathroom; the others are kitchen, bedroom, office, dining room, then
/// more bedrooms.
fn assign_categories(plan: &Plan, walls: &[plan::Shared]) -> Vec<&'static str> {
    let n = plan.rooms;
    let mut categories = vec![""; n];
    let mut by_area: Vec<usize> = (0..n).collect();
    by_area.sort_by(|&i, &j| {
        plan.room_area(j)
            .total_cmp(&plan.room_area(i))
            .then(i.cmp(&j))
    });
    let living = plan.end_room.unwrap_or(by_area[0]);
    categories[living] = "living room";
    if let Some(c) = plan.corridor {
        categories[c] = "hall";
    }
    if let Some(&bath) = by_area.iter().rev().find(|&&r| categories[r].is_empty()) {
        categories[bath] = "bathroom";
    }
    if n >= 5 && plan.corridor.is_none() {
        let room = |c: usize| plan.room_of[c];
        let degree = |r: usize| {
            walls
                .iter()
                .filter(|s| room(s.a) != room(s.b) && (room(s.a) == r || room(s.b) == r))
                .count()
        };
        if let Some(&hall) = by_area
            .iter()
            .filter(|&&r| categories[r].is_empty())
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

fn name_rooms(plan: &Plan, categories: &[&'static str]) -> Vec<Room> {
    let mut rooms = Vec::with_capacity(plan.rooms);
    for (i, &category) in categories.iter().enumerate() {
        let earlier = categories[..i].iter().filter(|&&c| c == category).count();
        let name = if earlier == 0 {
            category.to_owned()
        } else {
            format!("{category} {}", earlier + 1)
        };
        let cells: Vec<Rect> = plan.cells_of(i).map(|(_, c)| *c).collect();
        rooms.push(Room {
            name,
            category: category.to_owned(),
            polygon: outline(&cells),
        });
    }
    rooms
}

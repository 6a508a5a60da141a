//! The static description of a world: a triangle mesh with per-triangle colour and object id,
//! and the semantics instructions are made of (rooms, objects, doors, the room graph).

mod build;
pub mod catalog;
mod files;
mod fit;
pub mod furniture_model;
pub mod glb;
mod gltf_read;
pub mod habitat;
mod mtl;
mod obj;
mod palette;
pub mod procedural;
mod properties;
pub mod sh3d;
pub mod texture;

use std::path::Path;

use nalgebra::{Point2, Point3};
use serde::{Deserialize, Serialize};

use crate::SimError;

pub use build::MeshBuilder;
pub use palette::{COLOURS, NamedColour};
pub use texture::{Filter, NO_TEXTURE, Texture, Wrap};

/// Reads a scene from any source by its extension: glTF/GLB, or a Sweet Home 3D `.xml` or
/// `.sh3d`.
pub fn load(path: &Path) -> Result<Scene, SimError> {
    let ext = path
        .extension()
        .map(|e| e.to_string_lossy().to_ascii_lowercase());
    match ext.as_deref() {
        Some("glb" | "gltf") => glb::load(path),
        Some("xml" | "sh3d") => sh3d::load(path),
        _ => Err(SimError::format(
            path,
            "unknown scene format; expected .glb, .gltf, a Sweet Home 3D .xml or .sh3d",
        )),
    }
}

/// Object id of structure: walls, floors and ceilings.
pub const STRUCTURE_ID: u32 = 0;

/// A triangle soup in the world frame (z up, metres). Triangle `i` has colour `colours[i]`,
/// belongs to object `object_ids[i]` ([`STRUCTURE_ID`] for structure), and shows texture
/// `texture_ids[i]` ([`NO_TEXTURE`] for none) at its corners' coordinates `uvs[i]`.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Mesh {
    /// Vertex positions [m].
    pub vertices: Vec<Point3<f32>>,
    /// Vertex indices, counter-clockwise seen from the front.
    pub triangles: Vec<[u32; 3]>,
    /// Per-triangle base colour, sRGB; a textured triangle's texels are multiplied by it.
    pub colours: Vec<[u8; 3]>,
    /// Per-triangle object id: an index into [`Scene::objects`] plus one, or [`STRUCTURE_ID`].
    pub object_ids: Vec<u32>,
    /// Per-triangle index into `textures`, or [`NO_TEXTURE`].
    pub texture_ids: Vec<u32>,
    /// Per-triangle texture coordinates of its three corners (u across, v down the image).
    pub uvs: Vec<[[f32; 2]; 3]>,
    /// The base-colour textures the triangles show.
    pub textures: Vec<Texture>,
}

impl Mesh {
    /// The three corners of triangle `i`.
    pub fn corners(&self, i: usize) -> [Point3<f32>; 3] {
        self.triangles[i].map(|v| self.vertices[v as usize])
    }

    /// The texture triangle `i` shows, if any.
    pub fn texture_of(&self, i: usize) -> Option<&Texture> {
        self.textures.get(self.texture_ids[i] as usize)
    }

    /// The same mesh without its textures: every triangle in its base colour alone.
    pub fn untextured(&self) -> Mesh {
        Mesh {
            texture_ids: vec![NO_TEXTURE; self.triangles.len()],
            uvs: vec![[[0.0; 2]; 3]; self.triangles.len()],
            textures: Vec::new(),
            ..self.clone()
        }
    }

    /// The share of the surface area that shows a texture, 0 for a mesh without area.
    pub fn textured_area_share(&self) -> f64 {
        let (mut textured, mut all) = (0.0, 0.0);
        for i in 0..self.triangles.len() {
            let [a, b, c] = self.corners(i);
            let area = f64::from((b - a).cross(&(c - a)).norm()) / 2.0;
            all += area;
            if self.texture_of(i).is_some() {
                textured += area;
            }
        }
        if all > 0.0 { textured / all } else { 0.0 }
    }
}

/// A named room with its floor polygon.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Room {
    /// Unique name within the scene, such as `bedroom 2`.
    pub name: String,
    /// Category, such as `bedroom`, `kitchen` or `living room`.
    pub category: String,
    /// Floor outline in the world's x-y plane, counter-clockwise [m].
    pub polygon: Vec<Point2<f64>>,
}

impl Room {
    /// Floor area of the outline [m²].
    pub fn area(&self) -> f64 {
        polygon_area(&self.polygon).abs()
    }

    /// Centroid of the outline.
    pub fn centroid(&self) -> Point2<f64> {
        let (mut cx, mut cy, mut a2) = (0.0, 0.0, 0.0);
        for (p, q) in self.edges() {
            let cross = p.x * q.y - q.x * p.y;
            a2 += cross;
            cx += (p.x + q.x) * cross;
            cy += (p.y + q.y) * cross;
        }
        if a2.abs() < 1e-12 {
            let n = self.polygon.len().max(1) as f64;
            let s = self
                .polygon
                .iter()
                .fold((0.0, 0.0), |s, p| (s.0 + p.x, s.1 + p.y));
            return Point2::new(s.0 / n, s.1 / n);
        }
        Point2::new(cx / (3.0 * a2), cy / (3.0 * a2))
    }

    /// Whether `p` lies inside the outline (even-odd rule).
    pub fn contains(&self, p: &Point2<f64>) -> bool {
        let mut inside = false;
        for (a, b) in self.edges() {
            if (a.y > p.y) != (b.y > p.y) {
                let x = a.x + (p.y - a.y) / (b.y - a.y) * (b.x - a.x);
                if p.x < x {
                    inside = !inside;
                }
            }
        }
        inside
    }

    fn edges(&self) -> impl Iterator<Item = (&Point2<f64>, &Point2<f64>)> {
        let n = self.polygon.len();
        (0..n).map(move |i| (&self.polygon[i], &self.polygon[(i + 1) % n]))
    }
}

/// Signed area of a polygon, positive when counter-clockwise [m²].
pub fn polygon_area(polygon: &[Point2<f64>]) -> f64 {
    let n = polygon.len();
    (0..n)
        .map(|i| {
            let (p, q) = (polygon[i], polygon[(i + 1) % n]);
            p.x * q.y - q.x * p.y
        })
        .sum::<f64>()
        / 2.0
}

/// A piece of furniture or another named thing in the scene.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Object {
    /// Category, such as `sofa`.
    pub category: String,
    /// Colour name instructions use, such as `grey`.
    pub colour: String,
    /// Axis-aligned bounding box, lower corner [m].
    pub min: Point3<f64>,
    /// Axis-aligned bounding box, upper corner [m].
    pub max: Point3<f64>,
    /// Index of the room it stands in, if any.
    pub room: Option<usize>,
}

impl Object {
    /// Centre of the bounding box on the floor plane.
    pub fn centre(&self) -> Point2<f64> {
        Point2::new(
            (self.min.x + self.max.x) / 2.0,
            (self.min.y + self.max.y) / 2.0,
        )
    }
}

/// A door opening between two rooms, or between a room and the outside (`None`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Door {
    /// Centre of the opening on the floor plane [m].
    pub position: Point2<f64>,
    /// Clear width of the opening [m].
    pub width: f64,
    /// The rooms on either side, as indices into [`Scene::rooms`].
    pub rooms: [Option<usize>; 2],
}

/// A world: its mesh and its semantics. Immutable once made; per-run state lives elsewhere.
#[derive(Debug, Clone, PartialEq)]
pub struct Scene {
    /// Name, such as `procedural-7` or the home's file stem.
    pub name: String,
    /// The geometry.
    pub mesh: Mesh,
    /// Height of the walkable floor [m].
    pub floor_z: f64,
    /// Named rooms.
    pub rooms: Vec<Room>,
    /// Named objects; object id `k` is `objects[k - 1]`.
    pub objects: Vec<Object>,
    /// Doors between rooms.
    pub doors: Vec<Door>,
    /// Notes from the import a user should see, such as "ground level only".
    pub notes: Vec<String>,
}

impl Scene {
    /// The room graph: for each room, the rooms one door away, sorted and without repeats.
    pub fn room_graph(&self) -> Vec<Vec<usize>> {
        let mut graph = vec![Vec::new(); self.rooms.len()];
        for door in &self.doors {
            if let [Some(a), Some(b)] = door.rooms
                && a != b
                && a < graph.len()
                && b < graph.len()
            {
                graph[a].push(b);
                graph[b].push(a);
            }
        }
        for next in &mut graph {
            next.sort_unstable();
            next.dedup();
        }
        graph
    }

    /// The room containing a floor point, if any.
    pub fn room_at(&self, p: &Point2<f64>) -> Option<usize> {
        self.rooms.iter().position(|r| r.contains(p))
    }
}

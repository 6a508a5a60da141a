//! Scenes as GLB: the mesh in glTF's y-up frame so any viewer shows it upright, per-triangle
//! colour as `COLOR_0`, object ids as `_OBJECT_ID`, and rooms, objects and doors in the root's
//! `extras.robovln`, so a saved scene imports back with its semantics. Any other glTF or GLB
//! (Habitat's Matterport3D scenes, say) imports as geometry.

use std::path::Path;

use gltf::Gltf;
use gltf::mesh::Mode;
use nalgebra::{Matrix4, Point3};
use serde::{Deserialize, Serialize};
use serde_json::json;

use super::habitat::{from_y_up, to_y_up};
use super::{Door, Mesh, Object, Room, STRUCTURE_ID, Scene};
use crate::SimError;

/// Version of the `extras.robovln` block.
const SEMANTICS_VERSION: u32 = 1;

/// What `extras.robovln` holds. Its coordinates are the world's (z up), unlike the mesh's.
#[derive(Debug, Serialize, Deserialize)]
struct Semantics {
    version: u32,
    frame: String,
    name: String,
    floor_z: f64,
    rooms: Vec<Room>,
    objects: Vec<Object>,
    doors: Vec<Door>,
    #[serde(default)]
    notes: Vec<String>,
}

/// Writes a scene as GLB bytes; the same scene always gives the same bytes.
pub fn to_bytes(scene: &Scene) -> Vec<u8> {
    let mesh = &scene.mesh;
    let n = mesh.triangles.len() * 3;
    let mut positions = Vec::with_capacity(n * 12);
    let mut normals = Vec::with_capacity(n * 12);
    let mut colours = Vec::with_capacity(n * 4);
    let mut ids = Vec::with_capacity(n * 4);
    let (mut lo, mut hi) = ([f32::MAX; 3], [f32::MIN; 3]);
    for i in 0..mesh.triangles.len() {
        let tri = mesh.corners(i);
        let normal = (tri[1] - tri[0]).cross(&(tri[2] - tri[0]));
        let normal = if normal.norm() > 0.0 {
            normal.normalize()
        } else {
            normal
        };
        let up_normal = to_y_up(&Point3::from(normal.cast::<f64>())).map(|v| v as f32);
        for p in tri {
            // Adding 0 turns -0 into 0, so a scene read back and saved again gives the same bytes.
            let q = to_y_up(&p.cast::<f64>()).map(|v| v as f32 + 0.0);
            for k in 0..3 {
                lo[k] = lo[k].min(q[k]);
                hi[k] = hi[k].max(q[k]);
                positions.extend_from_slice(&q[k].to_le_bytes());
                normals.extend_from_slice(&up_normal[k].to_le_bytes());
            }
            let c = mesh.colours[i];
            colours.extend_from_slice(&[c[0], c[1], c[2], 255]);
            ids.extend_from_slice(&(mesh.object_ids[i] as f32).to_le_bytes());
        }
    }
    let views = [positions.len(), normals.len(), colours.len(), ids.len()];
    let mut bin = Vec::with_capacity(views.iter().sum());
    for chunk in [&positions, &normals, &colours, &ids] {
        bin.extend_from_slice(chunk);
    }
    let mut offset = 0;
    let buffer_views: Vec<_> = views
        .iter()
        .map(|&len| {
            let v = json!({"buffer": 0, "byteOffset": offset, "byteLength": len, "target": 34962});
            offset += len;
            v
        })
        .collect();
    let semantics = Semantics {
        version: SEMANTICS_VERSION,
        frame: "world, z up, metres".into(),
        name: scene.name.clone(),
        floor_z: scene.floor_z,
        rooms: scene.rooms.clone(),
        objects: scene.objects.clone(),
        doors: scene.doors.clone(),
        notes: scene.notes.clone(),
    };
    let root = json!({
        "asset": {"version": "2.0", "generator": "robovln"},
        "extras": {"robovln": semantics},
        "scene": 0,
        "scenes": [{"name": scene.name, "nodes": [0]}],
        "nodes": [{"name": scene.name, "mesh": 0}],
        "meshes": [{"name": scene.name, "primitives": [{
            "attributes": {"POSITION": 0, "NORMAL": 1, "COLOR_0": 2, "_OBJECT_ID": 3},
            "material": 0,
            "mode": 4
        }]}],
        "materials": [{"name": "vertex colour", "pbrMetallicRoughness": {
            "baseColorFactor": [1.0, 1.0, 1.0, 1.0], "metallicFactor": 0.0, "roughnessFactor": 1.0
        }}],
        "accessors": [
            {"bufferView": 0, "componentType": 5126, "count": n, "type": "VEC3", "min": lo, "max": hi},
            {"bufferView": 1, "componentType": 5126, "count": n, "type": "VEC3"},
            {"bufferView": 2, "componentType": 5121, "normalized": true, "count": n, "type": "VEC4"},
            {"bufferView": 3, "componentType": 5126, "count": n, "type": "SCALAR"}
        ],
        "bufferViews": buffer_views,
        "buffers": [{"byteLength": bin.len()}],
    });
    let json = serde_json::to_vec(&root).expect("a JSON value always serialises");
    let glb = gltf::binary::Glb {
        header: gltf::binary::Header {
            magic: *b"glTF",
            version: 2,
            length: 0,
        },
        json: json.into(),
        bin: Some(bin.into()),
    };
    glb.to_vec()
        .expect("a GLB of in-memory chunks always writes")
}

/// Saves a scene as a GLB file.
pub fn save(scene: &Scene, path: &Path) -> Result<(), SimError> {
    std::fs::write(path, to_bytes(scene)).map_err(|e| SimError::io(path, "cannot write", e))
}

/// Loads a glTF or GLB file: a saved scene with its semantics, or any y-up mesh as geometry.
pub fn load(path: &Path) -> Result<Scene, SimError> {
    let bytes = std::fs::read(path).map_err(|e| SimError::io(path, "cannot read", e))?;
    from_bytes(&bytes, path)
}

/// Parses glTF or GLB bytes; `path` names the file in errors and resolves external buffers.
pub fn from_bytes(bytes: &[u8], path: &Path) -> Result<Scene, SimError> {
    let gltf = Gltf::from_slice(bytes)
        .map_err(|e| SimError::format(path, format!("not a glTF/GLB file: {e}")))?;
    let buffers = load_buffers(&gltf, path)?;
    let mut mesh = Mesh::default();
    let scene_root = gltf.default_scene().or_else(|| gltf.scenes().next());
    if let Some(root) = scene_root {
        for node in root.nodes() {
            collect_node(&node, Matrix4::identity(), &buffers, &mut mesh, path)?;
        }
    }
    if mesh.triangles.is_empty() {
        return Err(SimError::NoTriangles {
            path: path.to_owned(),
        });
    }
    let stem = path
        .file_stem()
        .map_or_else(|| "scene".to_owned(), |s| s.to_string_lossy().into_owned());
    let semantics = gltf
        .document
        .as_json()
        .extras
        .as_ref()
        .and_then(|raw| serde_json::from_str::<serde_json::Value>(raw.get()).ok())
        .and_then(|v| v.get("robovln").cloned());
    let Some(semantics) = semantics else {
        let floor_z = estimate_floor(&mesh);
        return Ok(Scene {
            name: stem,
            mesh,
            floor_z,
            rooms: Vec::new(),
            objects: Vec::new(),
            doors: Vec::new(),
            notes: Vec::new(),
        });
    };
    let s: Semantics = serde_json::from_value(semantics)
        .map_err(|e| SimError::format(path, format!("extras.robovln: {e}")))?;
    if s.version != SEMANTICS_VERSION {
        return Err(SimError::format(
            path,
            format!(
                "extras.robovln.version {} is not {SEMANTICS_VERSION}",
                s.version
            ),
        ));
    }
    if let Some(bad) = mesh
        .object_ids
        .iter()
        .find(|&&id| id as usize > s.objects.len())
    {
        return Err(SimError::format(
            path,
            format!(
                "_OBJECT_ID {bad} names no object (the file lists {})",
                s.objects.len()
            ),
        ));
    }
    Ok(Scene {
        name: s.name,
        mesh,
        floor_z: s.floor_z,
        rooms: s.rooms,
        objects: s.objects,
        doors: s.doors,
        notes: s.notes,
    })
}

fn load_buffers(gltf: &Gltf, path: &Path) -> Result<Vec<Vec<u8>>, SimError> {
    gltf.buffers()
        .map(|b| match b.source() {
            gltf::buffer::Source::Bin => gltf
                .blob
                .clone()
                .ok_or_else(|| SimError::format(path, "the GLB has no binary chunk")),
            gltf::buffer::Source::Uri(uri) if uri.starts_with("data:") => Err(SimError::format(
                path,
                "embedded data: URIs are not supported; convert to GLB",
            )),
            gltf::buffer::Source::Uri(uri) => {
                let file = path.parent().unwrap_or(Path::new(".")).join(uri);
                std::fs::read(&file)
                    .map_err(|e| SimError::io(file, "cannot read the glTF buffer", e))
            }
        })
        .collect()
}

fn collect_node(
    node: &gltf::Node<'_>,
    parent: Matrix4<f32>,
    buffers: &[Vec<u8>],
    mesh: &mut Mesh,
    path: &Path,
) -> Result<(), SimError> {
    let local = Matrix4::from_column_slice(&node.transform().matrix().concat());
    let transform = parent * local;
    if let Some(m) = node.mesh() {
        for primitive in m.primitives() {
            if primitive.mode() != Mode::Triangles {
                continue;
            }
            let reader = primitive.reader(|b| buffers.get(b.index()).map(Vec::as_slice));
            let Some(positions) = reader.read_positions() else {
                continue;
            };
            let base = mesh.vertices.len() as u32;
            let mut vertex_colours = Vec::new();
            for p in positions {
                let q = transform.transform_point(&Point3::new(p[0], p[1], p[2]));
                let w = from_y_up([f64::from(q.x), f64::from(q.y), f64::from(q.z)]);
                mesh.vertices
                    .push(Point3::new(w.x as f32, w.y as f32, w.z as f32));
            }
            let count = mesh.vertices.len() as u32 - base;
            if let Some(c) = reader.read_colors(0) {
                vertex_colours = c.into_rgb_u8().collect();
            }
            let factor = primitive
                .material()
                .pbr_metallic_roughness()
                .base_color_factor();
            let material_colour =
                [0, 1, 2].map(|k| (factor[k].clamp(0.0, 1.0) * 255.0).round() as u8);
            let ids: Vec<u32> = primitive
                .attributes()
                .find(|(s, _)| matches!(s, gltf::Semantic::Extras(name) if name == "OBJECT_ID"))
                .and_then(|(_, accessor)| read_f32(&accessor, buffers))
                .map(|v| v.iter().map(|&f| f.max(0.0) as u32).collect())
                .unwrap_or_default();
            let indices: Vec<u32> = match reader.read_indices() {
                Some(i) => i.into_u32().collect(),
                None => (0..count).collect(),
            };
            if let Some(&bad) = indices.iter().find(|&&i| i >= count) {
                return Err(SimError::format(
                    path,
                    format!(
                        "mesh {:?}: index {bad} past its {count} vertices",
                        m.name().unwrap_or("")
                    ),
                ));
            }
            for t in indices.chunks_exact(3) {
                let colour = if vertex_colours.len() == count as usize {
                    let c: Vec<u32> = t.iter().map(|&i| vertex_colours[i as usize]).fold(
                        vec![0; 3],
                        |mut acc, c| {
                            for k in 0..3 {
                                acc[k] += u32::from(c[k]);
                            }
                            acc
                        },
                    );
                    [0, 1, 2].map(|k| (c[k] / 3) as u8)
                } else {
                    material_colour
                };
                mesh.triangles.push([base + t[0], base + t[1], base + t[2]]);
                mesh.colours.push(colour);
                mesh.object_ids
                    .push(ids.get(t[0] as usize).copied().unwrap_or(STRUCTURE_ID));
            }
        }
    }
    for child in node.children() {
        collect_node(&child, transform, buffers, mesh, path)?;
    }
    Ok(())
}

/// A float accessor's values, tightly packed or strided.
fn read_f32(accessor: &gltf::Accessor<'_>, buffers: &[Vec<u8>]) -> Option<Vec<f32>> {
    if accessor.data_type() != gltf::accessor::DataType::F32
        || accessor.dimensions() != gltf::accessor::Dimensions::Scalar
    {
        return None;
    }
    let view = accessor.view()?;
    let data = buffers.get(view.buffer().index())?;
    let stride = view.stride().unwrap_or(4);
    let start = view.offset() + accessor.offset();
    (0..accessor.count())
        .map(|i| {
            let at = start + i * stride;
            data.get(at..at + 4)
                .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
        })
        .collect()
}

/// The floor of a mesh without semantics: the height holding the most upward-facing area, in
/// 5 cm bins, refined to the area-weighted mean height of that bin [m].
fn estimate_floor(mesh: &Mesh) -> f64 {
    let mut bins: std::collections::BTreeMap<i64, (f64, f64)> = std::collections::BTreeMap::new();
    for i in 0..mesh.triangles.len() {
        let t = mesh.corners(i);
        let n = (t[1] - t[0]).cross(&(t[2] - t[0]));
        let area = f64::from(n.norm()) / 2.0;
        if area <= 0.0 || f64::from(n.z) / (2.0 * area) < 0.9 {
            continue;
        }
        let z = f64::from(t[0].z + t[1].z + t[2].z) / 3.0;
        let e = bins.entry((z / 0.05).floor() as i64).or_default();
        e.0 += area;
        e.1 += area * z;
    }
    bins.values()
        .fold(
            (0.0, 0.0),
            |best, &(a, az)| if a > best.0 { (a, az / a) } else { best },
        )
        .1
}

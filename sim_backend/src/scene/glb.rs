//! Scenes as GLB: the mesh in glTF's y-up frame so any viewer shows it upright, per-triangle
//! colour as `COLOR_0`, textures as embedded PNG `baseColorTexture`s at `TEXCOORD_0`, object
//! ids as `_OBJECT_ID`, and rooms, objects and doors in the root's `extras.robovln`, so a saved
//! scene imports back with its semantics. Any other glTF or GLB (Habitat's Matterport3D scenes,
//! say) imports as geometry and textures.

use std::path::Path;

use nalgebra::Point3;
use serde::{Deserialize, Serialize};
use serde_json::json;

use super::habitat::to_y_up;
use super::{Door, Filter, Mesh, NO_TEXTURE, Object, Room, Scene, Texture, Wrap, gltf_read};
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

/// The triangles of one glTF primitive: those showing one texture, or none.
struct Group {
    texture: u32,
    triangles: Vec<usize>,
}

/// The mesh's triangles by texture, untextured first, then by texture index; a mesh without
/// triangles gives one empty untextured group.
fn groups(mesh: &Mesh) -> Vec<Group> {
    let mut by_texture: std::collections::BTreeMap<u32, Vec<usize>> = Default::default();
    for (i, &t) in mesh.texture_ids.iter().enumerate() {
        by_texture.entry(t).or_default().push(i);
    }
    let mut groups: Vec<Group> = by_texture
        .into_iter()
        .map(|(texture, triangles)| Group { texture, triangles })
        .collect();
    groups.sort_by_key(|g| (g.texture != NO_TEXTURE, g.texture));
    if groups.is_empty() {
        groups.push(Group {
            texture: NO_TEXTURE,
            triangles: Vec::new(),
        });
    }
    groups
}

/// The binary chunk and the JSON arrays that describe it, as primitives are written.
#[derive(Default)]
struct Chunks {
    bin: Vec<u8>,
    views: Vec<serde_json::Value>,
    accessors: Vec<serde_json::Value>,
}

impl Chunks {
    /// Appends a buffer view of `bytes` and returns its index.
    fn view(&mut self, bytes: &[u8], vertex_data: bool) -> usize {
        let mut v = json!({"buffer": 0, "byteOffset": self.bin.len(), "byteLength": bytes.len()});
        if vertex_data {
            v["target"] = json!(34962);
        }
        self.bin.extend_from_slice(bytes);
        self.views.push(v);
        self.views.len() - 1
    }

    /// Writes one group's corners and returns its primitive.
    fn primitive(&mut self, mesh: &Mesh, group: &Group) -> serde_json::Value {
        let n = group.triangles.len() * 3;
        let textured = group.texture != NO_TEXTURE;
        let mut positions = Vec::with_capacity(n * 12);
        let mut normals = Vec::with_capacity(n * 12);
        let mut colours = Vec::with_capacity(n * 4);
        let mut ids = Vec::with_capacity(n * 4);
        let mut uvs = Vec::with_capacity(if textured { n * 8 } else { 0 });
        let (mut lo, mut hi) = ([f32::MAX; 3], [f32::MIN; 3]);
        for &i in &group.triangles {
            let tri = mesh.corners(i);
            let normal = (tri[1] - tri[0]).cross(&(tri[2] - tri[0]));
            let normal = if normal.norm() > 0.0 {
                normal.normalize()
            } else {
                normal
            };
            let up_normal = to_y_up(&Point3::from(normal.cast::<f64>())).map(|v| v as f32);
            for (c, p) in tri.iter().enumerate() {
                // Adding 0 turns -0 into 0, so a scene read back and saved again gives the same
                // bytes.
                let q = to_y_up(&p.cast::<f64>()).map(|v| v as f32 + 0.0);
                for k in 0..3 {
                    lo[k] = lo[k].min(q[k]);
                    hi[k] = hi[k].max(q[k]);
                    positions.extend_from_slice(&q[k].to_le_bytes());
                    normals.extend_from_slice(&up_normal[k].to_le_bytes());
                }
                let colour = mesh.colours[i];
                colours.extend_from_slice(&[colour[0], colour[1], colour[2], 255]);
                ids.extend_from_slice(&(mesh.object_ids[i] as f32).to_le_bytes());
                if textured {
                    for v in mesh.uvs[i][c] {
                        uvs.extend_from_slice(&v.to_le_bytes());
                    }
                }
            }
        }
        let first = self.accessors.len();
        let views = [&positions, &normals, &colours, &ids].map(|b| self.view(b, true));
        self.accessors.extend([
            json!({"bufferView": views[0], "componentType": 5126, "count": n, "type": "VEC3", "min": lo, "max": hi}),
            json!({"bufferView": views[1], "componentType": 5126, "count": n, "type": "VEC3"}),
            json!({"bufferView": views[2], "componentType": 5121, "normalized": true, "count": n, "type": "VEC4"}),
            json!({"bufferView": views[3], "componentType": 5126, "count": n, "type": "SCALAR"}),
        ]);
        let mut attributes = json!({"POSITION": first, "NORMAL": first + 1, "COLOR_0": first + 2, "_OBJECT_ID": first + 3});
        let mut material = 0;
        if textured {
            let view = self.view(&uvs, true);
            self.accessors.push(
                json!({"bufferView": view, "componentType": 5126, "count": n, "type": "VEC2"}),
            );
            attributes["TEXCOORD_0"] = json!(first + 4);
            material = group.texture as usize + 1;
        }
        json!({"attributes": attributes, "material": material, "mode": 4})
    }

    /// Writes every texture as an embedded PNG; returns the materials, textures, images and
    /// samplers that describe them.
    fn textures(&mut self, textures: &[Texture]) -> [Vec<serde_json::Value>; 4] {
        let mut out: [Vec<serde_json::Value>; 4] = Default::default();
        for (k, t) in textures.iter().enumerate() {
            let view = self.view(&png_bytes(t), false);
            out[0].push(json!({"name": t.name, "pbrMetallicRoughness": {
                "baseColorFactor": [1.0, 1.0, 1.0, 1.0], "baseColorTexture": {"index": k},
                "metallicFactor": 0.0, "roughnessFactor": 1.0
            }}));
            out[1].push(json!({"sampler": k, "source": k}));
            out[2].push(json!({"name": t.name, "bufferView": view, "mimeType": "image/png"}));
            let filter = match t.filter {
                Filter::Nearest => 9728,
                Filter::Linear => 9729,
            };
            let [s, w] = t.wrap.map(|w| match w {
                Wrap::Repeat => 10497,
                Wrap::ClampToEdge => 33071,
                Wrap::MirroredRepeat => 33648,
            });
            out[3].push(json!({"magFilter": filter, "minFilter": filter, "wrapS": s, "wrapT": w}));
        }
        out
    }
}

/// A texture's texels as PNG bytes.
fn png_bytes(t: &Texture) -> Vec<u8> {
    let mut bytes = Vec::new();
    let mut encoder = png::Encoder::new(&mut bytes, t.width, t.height);
    encoder.set_color(png::ColorType::Rgba);
    encoder.set_depth(png::BitDepth::Eight);
    encoder
        .write_header()
        .and_then(|mut w| w.write_image_data(&t.rgba))
        .expect("a texture's own texels always encode");
    bytes
}

/// Writes a scene as GLB bytes; the same scene always gives the same bytes. Each texture's
/// triangles are a primitive of their own whose material shows it, multiplied by `COLOR_0`
/// as glTF defines it, so any viewer draws the scene as the sensor does.
pub fn to_bytes(scene: &Scene) -> Vec<u8> {
    let mesh = &scene.mesh;
    let mut chunks = Chunks::default();
    let primitives: Vec<_> = groups(mesh)
        .iter()
        .map(|g| chunks.primitive(mesh, g))
        .collect();
    let [texture_materials, textures, images, samplers] = chunks.textures(&mesh.textures);
    let mut materials = vec![json!({"name": "vertex colour", "pbrMetallicRoughness": {
        "baseColorFactor": [1.0, 1.0, 1.0, 1.0], "metallicFactor": 0.0, "roughnessFactor": 1.0
    }})];
    materials.extend(texture_materials);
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
    let mut root = json!({
        "asset": {"version": "2.0", "generator": "robovln"},
        "extras": {"robovln": semantics},
        "scene": 0,
        "scenes": [{"name": scene.name, "nodes": [0]}],
        "nodes": [{"name": scene.name, "mesh": 0}],
        "meshes": [{"name": scene.name, "primitives": primitives}],
        "materials": materials,
    });
    if !textures.is_empty() {
        root["textures"] = json!(textures);
        root["images"] = json!(images);
        root["samplers"] = json!(samplers);
    }
    root["accessors"] = json!(chunks.accessors);
    root["bufferViews"] = json!(chunks.views);
    root["buffers"] = json!([{"byteLength": chunks.bin.len()}]);
    let json = serde_json::to_vec(&root).expect("a JSON value always serialises");
    let glb = gltf::binary::Glb {
        header: gltf::binary::Header {
            magic: *b"glTF",
            version: 2,
            length: 0,
        },
        json: json.into(),
        bin: Some(chunks.bin.into()),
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
    let bytes = super::files::read_capped(path, super::files::MAX_SCENE_FILE_BYTES)?;
    from_bytes(&bytes, path)
}

/// Parses glTF or GLB bytes; `path` names the file in errors and resolves external buffers.
pub fn from_bytes(bytes: &[u8], path: &Path) -> Result<Scene, SimError> {
    let gltf = gltf_read::parse(bytes, path)?;
    let mesh = gltf_read::read_mesh(&gltf, path)?;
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
        let floor_z = gltf_read::estimate_floor(&mesh);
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

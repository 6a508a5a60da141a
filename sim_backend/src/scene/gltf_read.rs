//! Reading any glTF 2.0 or GLB file into a [`Mesh`]: triangle primitives under the default
//! scene's node tree, with their base colour (`baseColorFactor` times `COLOR_0`), their
//! `baseColorTexture` (PNG or JPEG, in a buffer view, a `data:` URI or a file beside the scene)
//! at its `TEXCOORD_n` with the sampler's wrap and filter modes, and `_OBJECT_ID` where a
//! saved scene carries it.

use std::collections::HashMap;
use std::path::Path;

use base64::Engine as _;
use gltf::Gltf;
use gltf::mesh::Mode;
use gltf::texture::{MagFilter, WrappingMode};
use nalgebra::{Matrix4, Point3};

use super::habitat::from_y_up;
use super::texture::{MAX_SCENE_TEXELS, MAX_TEXTURES};
use super::{Filter, Mesh, NO_TEXTURE, STRUCTURE_ID, Texture, Wrap};
use crate::SimError;

/// glTF extensions a file may require and still import: they change nothing the sensor draws.
const REQUIRED_OK: &[&str] = &["KHR_materials_unlit"];

/// Parses and validates glTF or GLB bytes, refusing first, by name, any extension required
/// that robovln cannot read and any texture that has only an extension's image (as HM3D's
/// `KHR_texture_basisu` ones do).
pub(super) fn parse(bytes: &[u8], path: &Path) -> Result<Gltf, SimError> {
    let not_gltf = |e: gltf::Error| SimError::format(path, format!("not a glTF/GLB file: {e}"));
    let raw = Gltf::from_slice_without_validation(bytes).map_err(not_gltf)?;
    let json = raw.document.as_json();
    if let Some(ext) = json
        .extensions_required
        .iter()
        .find(|e| !REQUIRED_OK.contains(&e.as_str()))
    {
        return Err(SimError::format(
            path,
            format!("requires the glTF extension {ext}, which robovln cannot read"),
        ));
    }
    if let Some(k) = json
        .textures
        .iter()
        .position(|t| t.source.value() >= json.images.len())
    {
        let texture_ext = json
            .extensions_used
            .iter()
            .find(|e| e.contains("texture") && e.as_str() != "KHR_texture_transform");
        return Err(SimError::format(
            path,
            match texture_ext {
                Some(ext) => format!(
                    "texture {k} has only a {ext} image, an extension robovln cannot read; \
                     convert its images to PNG or JPEG"
                ),
                None => format!("texture {k} names no image"),
            },
        ));
    }
    if let Some(k) = json
        .images
        .iter()
        .position(|i| i.buffer_view.is_some() && i.mime_type.is_none())
    {
        return Err(SimError::format(
            path,
            format!("image {k} is in a buffer view without a mimeType"),
        ));
    }
    let blob = raw.blob;
    let document = gltf::Document::from_json(raw.document.into_json()).map_err(not_gltf)?;
    Ok(Gltf { document, blob })
}

/// Every triangle primitive under the default scene (or the first), in the world frame.
pub(super) fn read_mesh(gltf: &Gltf, path: &Path) -> Result<Mesh, SimError> {
    let mut reader = Reader {
        path,
        buffers: load_buffers(gltf, path)?,
        textures: HashMap::new(),
        texels: 0,
        mesh: Mesh::default(),
    };
    let scene_root = gltf.default_scene().or_else(|| gltf.scenes().next());
    if let Some(root) = scene_root {
        for node in root.nodes() {
            reader.node(&node, Matrix4::identity())?;
        }
    }
    Ok(reader.mesh)
}

/// A `data:` URI's bytes, or the file a relative URI names beside `path`.
fn uri_bytes(uri: &str, path: &Path, what: &'static str) -> Result<Vec<u8>, SimError> {
    if let Some(rest) = uri.strip_prefix("data:") {
        let Some((_, data)) = rest.split_once(";base64,") else {
            return Err(SimError::format(
                path,
                format!("{what}: a data: URI that is not base64"),
            ));
        };
        return base64::engine::general_purpose::STANDARD
            .decode(data)
            .map_err(|e| SimError::format(path, format!("{what}: a bad base64 data: URI: {e}")));
    }
    let decoded = percent_encoding::percent_decode_str(uri).decode_utf8_lossy();
    let file = path
        .parent()
        .unwrap_or(Path::new("."))
        .join(decoded.as_ref());
    super::files::read_capped(&file, super::files::MAX_SCENE_FILE_BYTES).map_err(|e| match e {
        SimError::Io { source, .. } => SimError::io(file, what, source),
        e => e,
    })
}

fn load_buffers(gltf: &Gltf, path: &Path) -> Result<Vec<Vec<u8>>, SimError> {
    gltf.buffers()
        .map(|b| match b.source() {
            gltf::buffer::Source::Bin => gltf
                .blob
                .clone()
                .ok_or_else(|| SimError::format(path, "the GLB has no binary chunk")),
            gltf::buffer::Source::Uri(uri) => uri_bytes(uri, path, "cannot read the glTF buffer"),
        })
        .collect()
}

fn wrap_of(mode: WrappingMode) -> Wrap {
    match mode {
        WrappingMode::Repeat => Wrap::Repeat,
        WrappingMode::ClampToEdge => Wrap::ClampToEdge,
        WrappingMode::MirroredRepeat => Wrap::MirroredRepeat,
    }
}

/// What reading a file accumulates: its buffers, the mesh, and its textures by glTF index.
struct Reader<'a> {
    path: &'a Path,
    buffers: Vec<Vec<u8>>,
    /// glTF texture index to the mesh's texture index.
    textures: HashMap<usize, u32>,
    texels: u64,
    mesh: Mesh,
}

impl Reader<'_> {
    /// The mesh's index of a glTF texture, decoding its image the first time it is used.
    fn texture(&mut self, texture: &gltf::Texture<'_>) -> Result<u32, SimError> {
        if let Some(&k) = self.textures.get(&texture.index()) {
            return Ok(k);
        }
        let image = texture.source();
        let (bytes, name) = match image.source() {
            gltf::image::Source::View { view, .. } => {
                let data = self.buffers.get(view.buffer().index());
                let bytes = data
                    .and_then(|d| d.get(view.offset()..view.offset() + view.length()))
                    .ok_or_else(|| {
                        SimError::format(
                            self.path,
                            format!(
                                "image {}: its buffer view runs past the buffer",
                                image.index()
                            ),
                        )
                    })?;
                let name = image
                    .name()
                    .map_or_else(|| format!("image {}", image.index()), str::to_owned);
                (bytes.to_vec(), name)
            }
            gltf::image::Source::Uri { uri, .. } => {
                let bytes = uri_bytes(uri, self.path, "cannot read the texture image")?;
                let name = if uri.starts_with("data:") {
                    image
                        .name()
                        .map_or_else(|| format!("image {}", image.index()), str::to_owned)
                } else {
                    uri.to_owned()
                };
                (bytes, name)
            }
        };
        let sampler = texture.sampler();
        let filter = match sampler.mag_filter() {
            Some(MagFilter::Nearest) => Filter::Nearest,
            Some(MagFilter::Linear) | None => Filter::Linear,
        };
        let wrap = [wrap_of(sampler.wrap_s()), wrap_of(sampler.wrap_t())];
        let decoded = Texture::decode(&name, &bytes, wrap, filter)
            .map_err(|e| SimError::format(self.path, format!("texture image {name:?}: {e}")))?;
        self.texels += decoded.texels();
        if self.mesh.textures.len() >= MAX_TEXTURES || self.texels > MAX_SCENE_TEXELS {
            return Err(SimError::Capacity {
                path: self.path.to_owned(),
                part: format!("texture image {name:?}"),
                limit: format!(
                    "{MAX_TEXTURES} textures of {MAX_SCENE_TEXELS} texels in all per scene"
                ),
            });
        }
        self.mesh.textures.push(decoded);
        let k = (self.mesh.textures.len() - 1) as u32;
        self.textures.insert(texture.index(), k);
        Ok(k)
    }

    fn node(&mut self, node: &gltf::Node<'_>, parent: Matrix4<f32>) -> Result<(), SimError> {
        let local = Matrix4::from_column_slice(&node.transform().matrix().concat());
        let transform = parent * local;
        if let Some(m) = node.mesh() {
            for primitive in m.primitives() {
                if primitive.mode() == Mode::Triangles {
                    self.primitive(&primitive, &transform, m.name().unwrap_or(""))?;
                }
            }
        }
        for child in node.children() {
            self.node(&child, transform)?;
        }
        Ok(())
    }

    fn primitive(
        &mut self,
        primitive: &gltf::Primitive<'_>,
        transform: &Matrix4<f32>,
        mesh_name: &str,
    ) -> Result<(), SimError> {
        let buffers = &self.buffers;
        let reader = primitive.reader(|b| buffers.get(b.index()).map(Vec::as_slice));
        let Some(positions) = reader.read_positions() else {
            return Ok(());
        };
        let corners: Vec<Point3<f32>> = positions
            .map(|p| {
                let q = transform.transform_point(&Point3::new(p[0], p[1], p[2]));
                let w = from_y_up([f64::from(q.x), f64::from(q.y), f64::from(q.z)]);
                Point3::new(w.x as f32, w.y as f32, w.z as f32)
            })
            .collect();
        let count = corners.len();
        let vertex_colours: Vec<[u8; 3]> = reader
            .read_colors(0)
            .map(|c| c.into_rgb_u8().collect())
            .unwrap_or_default();
        let ids: Vec<u32> = primitive
            .attributes()
            .find(|(s, _)| matches!(s, gltf::Semantic::Extras(name) if name == "OBJECT_ID"))
            .and_then(|(_, accessor)| read_f32(&accessor, buffers))
            .map(|v| v.iter().map(|&f| f.max(0.0) as u32).collect())
            .unwrap_or_default();
        let indices: Vec<u32> = match reader.read_indices() {
            Some(i) => i.into_u32().collect(),
            None => (0..count as u32).collect(),
        };
        if let Some(&bad) = indices.iter().find(|&&i| i as usize >= count) {
            return Err(SimError::format(
                self.path,
                format!("mesh {mesh_name:?}: index {bad} past its {count} vertices"),
            ));
        }
        let pbr = primitive.material().pbr_metallic_roughness();
        let factor = pbr.base_color_factor();
        let (texture, uvs) = match pbr.base_color_texture() {
            Some(info) => {
                let uvs = tex_coords(&reader, info.tex_coord(), count)
                    .map_err(|e| SimError::format(self.path, format!("mesh {mesh_name:?}: {e}")))?;
                (self.texture(&info.texture())?, uvs)
            }
            None => (NO_TEXTURE, Vec::new()),
        };
        let base = self.mesh.vertices.len() as u32;
        self.mesh.vertices.extend(corners);
        for t in indices.chunks_exact(3) {
            let vertex = if vertex_colours.len() == count {
                mean_colour(t.iter().map(|&i| vertex_colours[i as usize]))
            } else {
                [255; 3]
            };
            let colour =
                [0, 1, 2].map(|k| (factor[k].clamp(0.0, 1.0) * f32::from(vertex[k])).round() as u8);
            self.mesh
                .triangles
                .push([base + t[0], base + t[1], base + t[2]]);
            self.mesh.colours.push(colour);
            self.mesh
                .object_ids
                .push(ids.get(t[0] as usize).copied().unwrap_or(STRUCTURE_ID));
            self.mesh.texture_ids.push(texture);
            self.mesh.uvs.push(if uvs.is_empty() {
                [[0.0; 2]; 3]
            } else {
                [0, 1, 2].map(|c| uvs[t[c] as usize])
            });
        }
        Ok(())
    }
}

/// The `TEXCOORD_{set}` of a primitive's `count` vertices, which its material's texture reads.
fn tex_coords<'a, 's, F>(
    reader: &gltf::mesh::Reader<'a, 's, F>,
    set: u32,
    count: usize,
) -> Result<Vec<[f32; 2]>, String>
where
    F: Clone + Fn(gltf::Buffer<'a>) -> Option<&'s [u8]>,
{
    let uvs: Vec<[f32; 2]> = reader
        .read_tex_coords(set)
        .map(|t| t.into_f32().collect())
        .unwrap_or_default();
    if let Some(k) = uvs
        .iter()
        .position(|t| !t[0].is_finite() || !t[1].is_finite())
    {
        Err(format!(
            "TEXCOORD_{set} of vertex {k} is not finite: {:?}",
            uvs[k]
        ))
    } else if uvs.len() == count {
        Ok(uvs)
    } else {
        Err(format!(
            "its material's texture reads TEXCOORD_{set}, which the primitive lacks"
        ))
    }
}

/// The mean of three corner colours, rounded down per channel.
fn mean_colour(corners: impl Iterator<Item = [u8; 3]>) -> [u8; 3] {
    let mut sum = [0u32; 3];
    for c in corners {
        for k in 0..3 {
            sum[k] += u32::from(c[k]);
        }
    }
    sum.map(|s| (s / 3) as u8)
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
pub(super) fn estimate_floor(mesh: &Mesh) -> f64 {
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

//! A furniture model with its materials resolved: the OBJ, each material's colour from its MTL
//! library (or from the words of its name when there is none) and its `map_Kd` texture. Sweet
//! Home 3D's homes and its furniture catalogs both read models through this.

use nalgebra::Point3;

use super::build::MeshBuilder;
use super::mtl;
use super::obj::{self, ObjModel};
use super::texture::{Filter, NO_TEXTURE, Texture, Wrap};

/// A model file and what its materials draw.
#[derive(Debug, Clone, Default)]
pub struct FurnitureModel {
    /// The geometry.
    pub obj: ObjModel,
    /// Per entry of `obj.materials`: the colour its MTL gives, if any.
    pub colours: Vec<Option<[u8; 3]>>,
    /// Per entry of `obj.materials`: an index into `textures`, if its MTL names one.
    pub texture_of: Vec<Option<usize>>,
    /// The decoded textures, each once.
    pub textures: Vec<Texture>,
    /// What was left out in loading, such as a texture the model's files do not hold.
    pub notes: Vec<String>,
}

/// Reads a file beside the model, by a path relative to the model's directory (`/`-separated).
pub type ReadFile<'a> = dyn FnMut(&str) -> Result<Vec<u8>, String> + 'a;

/// What a failed load blames: the file inside the model's tree, and what is wrong with it.
#[derive(Debug, Clone, PartialEq)]
pub struct ModelError {
    /// The file, relative to the model's directory.
    pub file: String,
    /// What is wrong.
    pub message: String,
}

impl FurnitureModel {
    /// Loads the OBJ `name` through `read`, then its MTL libraries and their textures. A
    /// missing MTL leaves its materials to the name rule. A texture the files do not hold (the
    /// catalogs name some by a path on their author's disk) leaves its material in its colour
    /// and a note, as Sweet Home 3D shows it; a texture that is there but corrupt is an error.
    pub fn load(name: &str, read: &mut ReadFile<'_>) -> Result<Self, ModelError> {
        let fail = |file: &str, message: String| ModelError {
            file: file.to_owned(),
            message,
        };
        let bytes = read(name).map_err(|e| fail(name, e))?;
        let text = String::from_utf8_lossy(&bytes);
        let obj = obj::parse(&text).map_err(|e| fail(name, e))?;
        let dir = name.rsplit_once('/').map_or("", |(d, _)| d);
        let mut model = Self {
            colours: vec![None; obj.materials.len()],
            texture_of: vec![None; obj.materials.len()],
            obj,
            textures: Vec::new(),
            notes: Vec::new(),
        };
        for library in model.obj.libraries.clone() {
            let path = join(dir, &library);
            let Ok(bytes) = read(&path) else { continue };
            let materials =
                mtl::parse(&String::from_utf8_lossy(&bytes)).map_err(|e| fail(&path, e))?;
            model.resolve(&materials, dir, read)?;
        }
        Ok(model)
    }

    /// Takes the colours and textures of the materials this model uses from an MTL library.
    fn resolve(
        &mut self,
        materials: &[mtl::MtlMaterial],
        dir: &str,
        read: &mut ReadFile<'_>,
    ) -> Result<(), ModelError> {
        for (k, used) in self.obj.materials.iter().enumerate() {
            let Some(m) = materials.iter().find(|m| m.name == *used) else {
                continue;
            };
            self.colours[k] = m.diffuse.map(mtl::colour_bytes);
            if let Some(image) = &m.texture {
                let path = join(dir, image);
                let at = match self.textures.iter().position(|t| t.name == path) {
                    Some(at) => at,
                    None => {
                        let bytes = match read(&path) {
                            Ok(bytes) => bytes,
                            Err(why) => {
                                self.notes.push(format!(
                                    "material {used:?}: texture {image:?} ({why}); shown in its colour"
                                ));
                                continue;
                            }
                        };
                        let texture = Texture::decode(
                            &path,
                            &bytes,
                            [Wrap::Repeat, Wrap::Repeat],
                            Filter::Linear,
                        )
                        .map_err(|message| ModelError {
                            file: path.clone(),
                            message,
                        })?;
                        self.textures.push(texture);
                        self.textures.len() - 1
                    }
                };
                self.texture_of[k] = Some(at);
                // Sweet Home 3D shows a texture in place of the diffuse colour, not tinted.
                self.colours[k] = Some([255; 3]);
            }
        }
        Ok(())
    }

    /// Emits the model's triangles at the placed positions `world` into `b`, tagged `id`.
    /// `colour_of` overrides a material's colour (by its index, `None` for a face without
    /// one); `fallback` colours a material neither the override nor the MTL gives. Returns the
    /// bounds and the area-weighted mean colour.
    pub fn emit(
        &self,
        world: &[Point3<f64>],
        colour_of: &dyn Fn(Option<usize>) -> Option<[u8; 3]>,
        fallback: &dyn Fn(Option<&str>) -> [u8; 3],
        id: u32,
        b: &mut MeshBuilder,
    ) -> Emitted {
        // Textures are added on first use, so a model drawn in override colours adds none.
        let mut textures: Vec<Option<u32>> = vec![None; self.textures.len()];
        let mut out = Emitted::default();
        for (t, (material, uvs)) in self
            .obj
            .triangles
            .iter()
            .zip(self.obj.material.iter().zip(&self.obj.corner_uvs))
        {
            let corners = t.map(|i| world[i as usize]);
            let k = material.map(usize::from);
            let override_colour = colour_of(k);
            let colour = override_colour
                .or_else(|| k.and_then(|k| self.colours[k]))
                .unwrap_or_else(|| fallback(k.map(|k| self.obj.materials[k].as_str())));
            let texture = k
                .and_then(|k| self.texture_of[k])
                .filter(|_| override_colour.is_none());
            match (texture, uvs) {
                (Some(at), Some(uv)) => {
                    // OBJ counts v up from the image's bottom; the renderers count it down.
                    let uv = uv.map(|i| {
                        let [u, v] = self.obj.uvs[i as usize];
                        [u, 1.0 - v]
                    });
                    let texture = *textures[at]
                        .get_or_insert_with(|| b.add_texture(self.textures[at].clone()));
                    b.textured_triangle(corners, uv, texture, colour, id);
                    out.textured += 1;
                }
                _ => b.textured_triangle(corners, [[0.0; 2]; 3], NO_TEXTURE, colour, id),
            }
            out.add(&corners, colour);
        }
        out
    }
}

/// What [`FurnitureModel::emit`] drew.
#[derive(Debug, Clone, Copy)]
pub struct Emitted {
    /// Lower corner of the placed triangles' bounds.
    pub min: Point3<f64>,
    /// Upper corner.
    pub max: Point3<f64>,
    /// Triangles drawn with a texture.
    pub textured: usize,
    colour_sum: [f64; 3],
    area: f64,
}

impl Default for Emitted {
    fn default() -> Self {
        Self {
            min: Point3::new(f64::MAX, f64::MAX, f64::MAX),
            max: Point3::new(f64::MIN, f64::MIN, f64::MIN),
            textured: 0,
            colour_sum: [0.0; 3],
            area: 0.0,
        }
    }
}

impl Emitted {
    fn add(&mut self, corners: &[Point3<f64>; 3], colour: [u8; 3]) {
        let area = (corners[1] - corners[0])
            .cross(&(corners[2] - corners[0]))
            .norm()
            / 2.0;
        for (sum, &c) in self.colour_sum.iter_mut().zip(&colour) {
            *sum += f64::from(c) * area;
        }
        self.area += area;
        for p in corners {
            self.min = self.min.inf(p);
            self.max = self.max.sup(p);
        }
    }

    /// The area-weighted mean colour; grey for a model without area.
    pub fn mean_colour(&self) -> [u8; 3] {
        if self.area > 0.0 {
            self.colour_sum.map(|v| (v / self.area).round() as u8)
        } else {
            [170; 3]
        }
    }
}

/// `relative` beside `dir`, with `./` and `../` steps resolved.
fn join(dir: &str, relative: &str) -> String {
    let relative = relative.replace('\\', "/");
    let mut parts: Vec<&str> = dir.split('/').filter(|p| !p.is_empty()).collect();
    for part in relative.split('/') {
        match part {
            "" | "." => {}
            ".." => {
                parts.pop();
            }
            p => parts.push(p),
        }
    }
    parts.join("/")
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::texture::solid_png;
    use std::collections::BTreeMap;

    fn files() -> BTreeMap<&'static str, Vec<u8>> {
        BTreeMap::from([
            (
                "chair/chair.obj",
                b"mtllib chair.mtl\nv 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0 0\nvt 1 0\nvt 0 1\nusemtl seat\nf 1/1 2/2 3/3\nusemtl legs\nf 1 2 3\nusemtl bare\nf 1 2 3\n".to_vec(),
            ),
            (
                "chair/chair.mtl",
                b"newmtl seat\nmap_Kd ../textures/red.png\nnewmtl legs\nKd 0 0 1\n".to_vec(),
            ),
            ("textures/red.png", solid_png([200, 10, 10])),
        ])
    }

    #[test]
    fn mtl_colours_and_textures_reach_the_mesh() {
        let files = files();
        let mut read = |p: &str| files.get(p).cloned().ok_or_else(|| "not found".to_owned());
        let model = FurnitureModel::load("chair/chair.obj", &mut read).unwrap();
        assert_eq!(model.textures.len(), 1);
        assert_eq!(model.textures[0].name, "textures/red.png");
        let world: Vec<Point3<f64>> = model
            .obj
            .positions
            .iter()
            .map(|p| Point3::new(p[0], p[1], p[2]))
            .collect();
        let mut b = MeshBuilder::new();
        let drawn = model.emit(&world, &|_| None, &|_| [9, 9, 9], 7, &mut b);
        assert_eq!(drawn.textured, 1);
        let mesh = b.finish();
        assert_eq!(mesh.colours, vec![[255, 255, 255], [0, 0, 255], [9, 9, 9]]);
        assert_eq!(mesh.texture_ids[0], 0);
        assert_eq!(mesh.uvs[0][2], [0.0, 0.0], "v flipped to count down");
        assert_eq!(mesh.texture_ids[1], NO_TEXTURE);
    }

    #[test]
    fn a_missing_texture_leaves_a_note_and_a_corrupt_one_names_its_file() {
        let mut files = files();
        files.remove("textures/red.png");
        let mut read = |p: &str| files.get(p).cloned().ok_or_else(|| "not found".to_owned());
        let model = FurnitureModel::load("chair/chair.obj", &mut read).unwrap();
        assert!(model.textures.is_empty() && model.texture_of[0].is_none());
        assert_eq!(model.notes.len(), 1);
        assert!(
            model.notes[0].contains("\"../textures/red.png\""),
            "{:?}",
            model.notes
        );

        let mut files = self::files();
        files.insert("textures/red.png", b"\x89PNG not really".to_vec());
        let mut read = |p: &str| files.get(p).cloned().ok_or_else(|| "not found".to_owned());
        let err = FurnitureModel::load("chair/chair.obj", &mut read).unwrap_err();
        assert_eq!(err.file, "textures/red.png");
    }

    #[test]
    fn paths_resolve_beside_the_model() {
        assert_eq!(join("a/b", "../c/d.png"), "a/c/d.png");
        assert_eq!(join("", "./x.mtl"), "x.mtl");
    }
}

//! Sweet Home 3D homes: `Home.xml` (or a `.sh3d` zip holding one) with its furniture OBJ files.
//!
//! Plans are in centimetres with y pointing down; the world is in metres with y up, so a plan
//! point (x, y) is (x / 100, -y / 100) and a plan angle a is a world yaw of -a. Walls become
//! boxes with doors and windows cut through them, rooms become floors (and ceilings), furniture
//! is its model scaled to the piece's size, mirrored and turned as the home says. Only one level
//! is imported: the visible level nearest the ground.

use std::collections::BTreeMap;
use std::io::Read;
use std::path::{Path, PathBuf};

use nalgebra::{Point2, Point3, Vector2};
use roxmltree::{Document, Node};

use super::build::{MeshBuilder, Opening};
use super::fit::{self, Fit, NO_ROTATION};
use super::furniture_model::FurnitureModel;
use super::palette::{CEILING, WALL, floor_for, nearest_name};
use super::{Door, Object, Room, STRUCTURE_ID, Scene};
use crate::SimError;

/// Where Sweet Home 3D's example homes sit inside its jar's tree, as `robovln assets fetch`
/// unpacks it; their model paths are relative to the tree's root.
pub const EXAMPLES_DIR: &str = "com/eteks/sweethome3d/io/resources/examples";

/// Where the furniture models are: a directory tree, or the entries of a `.sh3d` zip.
enum Models {
    Dir(PathBuf),
    Zip(BTreeMap<String, Vec<u8>>),
}

/// Imports a home from `Home.xml` or a `.sh3d` file.
pub fn load(path: &Path) -> Result<Scene, SimError> {
    let is_zip = path
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("sh3d"));
    let (xml, models) = if is_zip {
        let entries = read_zip(path)?;
        let xml = entries.get("Home.xml").ok_or_else(|| {
            SimError::format(
                path,
                "no Home.xml inside: the file was saved by a Sweet Home 3D older than 5.3",
            )
        })?;
        let xml = String::from_utf8(xml.clone())
            .map_err(|_| SimError::format(path, "Home.xml is not UTF-8"))?;
        (xml, Models::Zip(entries))
    } else {
        let xml = String::from_utf8(super::catalog::read_file(path)?)
            .map_err(|_| SimError::format(path, "not UTF-8"))?;
        // Absolute, so the search can climb past the directory the user named.
        let absolute = std::fs::canonicalize(path).unwrap_or_else(|_| path.to_owned());
        (
            xml,
            Models::Dir(absolute.parent().unwrap_or(Path::new("/")).to_owned()),
        )
    };
    let doc =
        Document::parse(&xml).map_err(|e| SimError::format(path, format!("malformed XML: {e}")))?;
    Importer {
        path,
        doc: &doc,
        models,
        cache: BTreeMap::new(),
        level: None,
    }
    .run()
}

fn read_zip(path: &Path) -> Result<BTreeMap<String, Vec<u8>>, SimError> {
    let file = std::fs::File::open(path).map_err(|e| SimError::io(path, "cannot read", e))?;
    let mut archive = zip::ZipArchive::new(file)
        .map_err(|e| SimError::format(path, format!("not a .sh3d zip: {e}")))?;
    let mut entries = BTreeMap::new();
    for i in 0..archive.len() {
        let mut entry = archive
            .by_index(i)
            .map_err(|e| SimError::format(path, format!("broken zip entry: {e}")))?;
        if entry.is_dir() {
            continue;
        }
        let name = entry
            .name()
            .map_err(|e| SimError::format(path, format!("zip entry {i} has a bad name: {e}")))?
            .into_owned();
        let mut bytes = Vec::new();
        entry
            .read_to_end(&mut bytes)
            .map_err(|e| SimError::format(path, format!("broken zip entry {name}: {e}")))?;
        entries.insert(name, bytes);
    }
    Ok(entries)
}

struct Importer<'a, 'd> {
    path: &'a Path,
    doc: &'a Document<'d>,
    models: Models,
    cache: BTreeMap<String, std::rc::Rc<FurnitureModel>>,
    /// The imported level's id; `None` for a home without levels.
    level: Option<String>,
}

/// A door or window: where it cuts the walls.
struct Cut {
    centre: Point2<f64>,
    /// Unit vector along its width, world frame.
    along: Vector2<f64>,
    width: f64,
    depth: f64,
    bottom: f64,
    top: f64,
    is_door: bool,
}

fn plan(x: f64, y: f64) -> Point2<f64> {
    Point2::new(x / 100.0, -y / 100.0)
}

impl<'a, 'd> Importer<'a, 'd> {
    fn run(mut self) -> Result<Scene, SimError> {
        let root = self.doc.root_element();
        if root.tag_name().name() != "home" {
            return Err(self.error(root, "the root element is not <home>"));
        }
        let wall_height = self.num_or(root, "wallHeight", 250.0)?;
        let (level, mut notes) = self.pick_level()?;
        let (elevation, level_height) = level.as_ref().map_or((0.0, wall_height), |l| (l.1, l.2));
        self.level = level.map(|l| l.0);
        let floor_z = elevation / 100.0;

        let mut b = MeshBuilder::new();
        let mut rooms = Vec::new();
        let doc = self.doc;
        for n in doc
            .descendants()
            .filter(|n| n.has_tag_name("room") && self.on_level(*n, None))
        {
            rooms.push(self.room(n, floor_z, level_height, &mut b, rooms.len())?);
        }
        unique_names(&mut rooms);

        let mut cuts = Vec::new();
        let mut pieces = Vec::new();
        self.furniture(root, None, &mut cuts, &mut pieces)?;

        for n in doc
            .descendants()
            .filter(|n| n.has_tag_name("wall") && self.on_level(*n, None))
        {
            self.wall(n, floor_z, wall_height, &cuts, &mut b)?;
        }

        let mut objects = Vec::new();
        for n in pieces {
            if let Some(o) = self.piece(n, floor_z, &rooms, objects.len() as u32 + 1, &mut b)? {
                objects.push(o);
            }
        }
        for (name, model) in &self.cache {
            notes.extend(model.notes.iter().map(|n| format!("model {name}: {n}")));
        }
        let doors = cuts
            .iter()
            .filter(|c| c.is_door)
            .map(|c| {
                let normal = Vector2::new(-c.along.y, c.along.x) * (c.depth / 2.0 + 0.25);
                let side = |p: Point2<f64>| rooms.iter().position(|r: &Room| r.contains(&p));
                Door {
                    position: c.centre,
                    width: c.width,
                    rooms: [side(c.centre + normal), side(c.centre - normal)],
                }
            })
            .collect();
        let name = self
            .path
            .file_stem()
            .map_or_else(|| "home".to_owned(), |s| s.to_string_lossy().into_owned());
        Ok(Scene {
            name,
            mesh: b.finish(),
            floor_z,
            rooms,
            objects,
            doors,
            notes,
        })
    }

    fn error(&self, n: Node<'_, '_>, message: impl std::fmt::Display) -> SimError {
        let pos = self.doc.text_pos_at(n.range().start);
        SimError::format(
            self.path,
            format!("line {}: <{}>: {message}", pos.row, n.tag_name().name()),
        )
    }

    fn num(&self, n: Node<'_, '_>, key: &str) -> Result<Option<f64>, SimError> {
        n.attribute(key)
            .map(|v| {
                v.trim()
                    .parse::<f64>()
                    .ok()
                    .filter(|x| x.is_finite())
                    .ok_or_else(|| self.error(n, format!("{key}={v:?} is not a number")))
            })
            .transpose()
    }

    fn num_or(&self, n: Node<'_, '_>, key: &str, default: f64) -> Result<f64, SimError> {
        Ok(self.num(n, key)?.unwrap_or(default))
    }

    fn need(&self, n: Node<'_, '_>, key: &str) -> Result<f64, SimError> {
        self.num(n, key)?
            .ok_or_else(|| self.error(n, format!("missing attribute {key}")))
    }

    /// The visible level nearest the ground: `(id, elevation, height)`, or `None` for a home
    /// without levels; and a note when other levels were left out.
    #[allow(clippy::type_complexity)]
    fn pick_level(&self) -> Result<(Option<(String, f64, f64)>, Vec<String>), SimError> {
        let mut levels = Vec::new();
        for n in self.doc.descendants().filter(|n| n.has_tag_name("level")) {
            let id = n
                .attribute("id")
                .ok_or_else(|| self.error(n, "missing attribute id"))?
                .to_owned();
            let name = n.attribute("name").unwrap_or(&id).to_owned();
            let visible = n.attribute("visible") != Some("false");
            levels.push((
                id,
                name,
                self.num_or(n, "elevation", 0.0)?,
                self.num_or(n, "height", 250.0)?,
                visible,
            ));
        }
        let chosen = levels
            .iter()
            .filter(|l| l.4)
            .min_by(|a, b| a.2.abs().total_cmp(&b.2.abs()).then(a.2.total_cmp(&b.2)))
            .or(levels.first());
        let Some(l) = chosen else {
            return Ok((None, Vec::new()));
        };
        let mut notes = Vec::new();
        if levels.len() > 1 {
            notes.push(format!(
                "the home has {} levels; imported the ground level {:?} (elevation {} m) only",
                levels.len(),
                l.1,
                l.2 / 100.0
            ));
        }
        Ok((Some((l.0.clone(), l.2, l.3)), notes))
    }

    fn room(
        &self,
        n: Node<'_, '_>,
        floor_z: f64,
        height: f64,
        b: &mut MeshBuilder,
        index: usize,
    ) -> Result<Room, SimError> {
        let mut polygon = Vec::new();
        for p in n.children().filter(|c| c.has_tag_name("point")) {
            polygon.push(plan(self.need(p, "x")?, self.need(p, "y")?));
        }
        if polygon.len() < 3 {
            return Err(self.error(n, "a room needs at least three points"));
        }
        // The y flip turns the plan's order around; keep outlines counter-clockwise.
        if super::polygon_area(&polygon) < 0.0 {
            polygon.reverse();
        }
        let name = n
            .attribute("name")
            .map_or_else(|| format!("room {}", index + 1), |s| s.trim().to_owned());
        let category = category_of(&name);
        let flat: Vec<[f64; 2]> = polygon.iter().map(|p| [p.x, p.y]).collect();
        let mut triangles: Vec<u32> = Vec::new();
        earcut::Earcut::new().earcut(flat.iter().copied(), &[] as &[u32], &mut triangles);
        let floor_colour =
            colour_attr(n.attribute("floorColor")).unwrap_or_else(|| floor_for(&category));
        let ceiling_colour = colour_attr(n.attribute("ceilingColor")).unwrap_or(CEILING);
        let at = |i: u32, z: f64| Point3::new(flat[i as usize][0], flat[i as usize][1], z);
        for t in triangles.chunks_exact(3) {
            if n.attribute("floorVisible") != Some("false") {
                b.triangle(
                    [at(t[0], floor_z), at(t[1], floor_z), at(t[2], floor_z)],
                    floor_colour,
                    STRUCTURE_ID,
                );
            }
            if n.attribute("ceilingVisible") != Some("false") {
                let z = floor_z + height / 100.0;
                b.triangle(
                    [at(t[0], z), at(t[2], z), at(t[1], z)],
                    ceiling_colour,
                    STRUCTURE_ID,
                );
            }
        }
        Ok(Room {
            name,
            category,
            polygon,
        })
    }

    /// Whether an element (or the group it sits in) is on the imported level.
    fn on_level(&self, n: Node<'_, '_>, inherited: Option<&str>) -> bool {
        self.level
            .as_deref()
            .is_none_or(|id| n.attribute("level").or(inherited) == Some(id))
    }

    /// Collects doors and windows (as cuts) and the other pieces, descending into groups.
    fn furniture(
        &self,
        parent: Node<'a, 'd>,
        level: Option<&'a str>,
        cuts: &mut Vec<Cut>,
        pieces: &mut Vec<Node<'a, 'd>>,
    ) -> Result<(), SimError> {
        for n in parent.children().filter(Node::is_element) {
            match n.tag_name().name() {
                "furnitureGroup" => {
                    self.furniture(n, n.attribute("level").or(level), cuts, pieces)?;
                }
                "doorOrWindow" if self.on_level(n, level) => {
                    let a = self.num_or(n, "angle", 0.0)?;
                    let bottom = self.num_or(n, "elevation", 0.0)? / 100.0;
                    let name = n.attribute("name").unwrap_or("").to_ascii_lowercase();
                    cuts.push(Cut {
                        centre: plan(self.need(n, "x")?, self.need(n, "y")?),
                        along: Vector2::new(a.cos(), -a.sin()),
                        width: self.need(n, "width")? / 100.0,
                        depth: self.num_or(n, "depth", 20.0)? / 100.0,
                        bottom,
                        top: bottom + self.need(n, "height")? / 100.0,
                        is_door: bottom < 0.3 && !name.contains("window"),
                    });
                }
                "pieceOfFurniture" | "light"
                    if self.on_level(n, level) && n.attribute("visible") != Some("false") =>
                {
                    pieces.push(n);
                }
                _ => {}
            }
        }
        Ok(())
    }

    /// A wall, straight or round, as boxes with every door and window along it cut out.
    fn wall(
        &self,
        n: Node<'_, '_>,
        floor_z: f64,
        default_height: f64,
        cuts: &[Cut],
        b: &mut MeshBuilder,
    ) -> Result<(), SimError> {
        let start = plan(self.need(n, "xStart")?, self.need(n, "yStart")?);
        let end = plan(self.need(n, "xEnd")?, self.need(n, "yEnd")?);
        let thickness = self.num_or(n, "thickness", 10.0)? / 100.0;
        let height = self.num_or(n, "height", default_height)?;
        // A sloping top is built at its mean height.
        let height = (height + self.num_or(n, "heightAtEnd", height)?) / 200.0;
        let colour = colour_attr(n.attribute("leftSideColor"))
            .or_else(|| colour_attr(n.attribute("rightSideColor")))
            .unwrap_or(WALL);
        let arc = self.num_or(n, "arcExtent", 0.0)?;
        // The plan's y flip mirrors the arc's sense.
        let points = arc_points(start, end, -arc);
        for pair in points.windows(2) {
            let (a, c) = (pair[0], pair[1]);
            let length = (c - a).norm();
            if length < 1e-6 {
                continue;
            }
            let dir = (c - a) / length;
            let openings: Vec<Opening> = cuts
                .iter()
                .filter_map(|cut| {
                    let rel = cut.centre - a;
                    let along = rel.dot(&dir);
                    let across = (rel - dir * along).norm();
                    let parallel = cut.along.perp(&dir).abs() < 0.26;
                    (parallel
                        && across <= thickness / 2.0 + cut.depth / 2.0 + 0.05
                        && along > -cut.width / 2.0
                        && along < length + cut.width / 2.0)
                        .then(|| Opening {
                            from: along - cut.width / 2.0,
                            to: along + cut.width / 2.0,
                            bottom: cut.bottom,
                            top: cut.top,
                        })
                })
                .collect();
            b.wall(
                a,
                c,
                thickness,
                floor_z,
                height,
                &openings,
                colour,
                STRUCTURE_ID,
            );
        }
        Ok(())
    }

    /// A piece of furniture: its model fitted to the piece's box, mirrored and turned; `None`
    /// for a model without triangles.
    fn piece(
        &mut self,
        n: Node<'_, '_>,
        floor_z: f64,
        rooms: &[Room],
        id: u32,
        b: &mut MeshBuilder,
    ) -> Result<Option<Object>, SimError> {
        let model_path = n
            .attribute("model")
            .ok_or_else(|| self.error(n, "missing attribute model"))?;
        let model = self.model(model_path)?;
        if model.obj.triangles.is_empty() {
            return Ok(None);
        }
        let centre = plan(self.need(n, "x")?, self.need(n, "y")?);
        let size = [
            self.need(n, "width")?,
            self.need(n, "height")?,
            self.need(n, "depth")?,
        ]
        .map(|v| v / 100.0);
        let angle = self.num_or(n, "angle", 0.0)?;
        let bottom = floor_z + self.num_or(n, "elevation", 0.0)? / 100.0;
        let mirrored = n.attribute("modelMirrored") == Some("true");
        let rotation = match n.attribute("modelRotation") {
            Some(r) => model_rotation(r)
                .ok_or_else(|| self.error(n, format!("modelRotation={r:?} is not 9 numbers")))?,
            None => NO_ROTATION,
        };
        let world = fit::place(
            &model.obj,
            &Fit {
                centre,
                // The plan's y points down, so its clockwise angle turns the world backwards.
                yaw: -angle,
                size: [size[0], size[2], size[1]],
                bottom,
                mirrored,
                rotation,
            },
        );
        let piece_colour = colour_attr(n.attribute("color"));
        let overrides: BTreeMap<&str, [u8; 3]> = n
            .children()
            .filter(|m| m.has_tag_name("material"))
            .filter_map(|m| Some((m.attribute("name")?, colour_attr(m.attribute("color"))?)))
            .collect();
        let override_of = |k: Option<usize>| {
            piece_colour
                .or_else(|| k.and_then(|k| overrides.get(model.obj.materials[k].as_str()).copied()))
        };
        let fallback = |name: Option<&str>| name.map_or([170, 170, 170], material_colour);
        let drawn = model.emit(&world, &override_of, &fallback, id, b);
        let (min, max) = (drawn.min, drawn.max);
        let mean = drawn.mean_colour();
        let category = n
            .attribute("name")
            .map_or_else(|| "object".to_owned(), |s| s.trim().to_lowercase());
        Ok(Some(Object {
            category,
            colour: nearest_name(mean).to_owned(),
            min,
            max,
            room: rooms.iter().position(|r| r.contains(&centre)),
        }))
    }

    /// Loads (once) the model at a path as the home writes it, with its MTL colours and
    /// textures: beside the home file, then in each parent directory, so the jar's tree
    /// unpacked anywhere imports as it is.
    fn model(&mut self, model: &str) -> Result<std::rc::Rc<FurnitureModel>, SimError> {
        if let Some(m) = self.cache.get(model) {
            return Ok(m.clone());
        }
        let missing = || SimError::MissingModel {
            home: self.path.to_owned(),
            model: model.to_owned(),
        };
        let relative = model.trim_start_matches('/');
        let loaded = match &self.models {
            Models::Dir(dir) => {
                let base = dir
                    .ancestors()
                    .find(|d| d.join(relative).is_file())
                    .ok_or_else(missing)?;
                let mut read =
                    |p: &str| super::catalog::read_file(&base.join(p)).map_err(|e| e.to_string());
                FurnitureModel::load(relative, &mut read)
                    .map_err(|e| SimError::format(base.join(&e.file), e.message))?
            }
            Models::Zip(entries) => {
                // A multi-part model is a directory of entries with its OBJ inside.
                let name = if entries.contains_key(relative) {
                    relative.to_owned()
                } else {
                    entries
                        .keys()
                        .find(|k| k.starts_with(&format!("{relative}/")) && k.ends_with(".obj"))
                        .cloned()
                        .ok_or_else(missing)?
                };
                let mut read = |p: &str| {
                    entries
                        .get(p)
                        .cloned()
                        .ok_or_else(|| "not in the file".to_owned())
                };
                FurnitureModel::load(&name, &mut read).map_err(|e| {
                    SimError::format(self.path, format!("{}: {}", e.file, e.message))
                })?
            }
        };
        let loaded = std::rc::Rc::new(loaded);
        self.cache.insert(model.to_owned(), loaded.clone());
        Ok(loaded)
    }
}

/// A `modelRotation` value: nine finite numbers, row-major.
pub(crate) fn model_rotation(text: &str) -> Option<[f64; 9]> {
    let m: Vec<f64> = text
        .split_whitespace()
        .map(|v| v.parse().ok().filter(|v: &f64| v.is_finite()))
        .collect::<Option<_>>()?;
    m.try_into().ok()
}

/// Points along a wall from `a` to `b`: the two ends for a straight wall, or the arc of
/// `extent` radians through them in steps of at most 10°.
fn arc_points(a: Point2<f64>, b: Point2<f64>, extent: f64) -> Vec<Point2<f64>> {
    if extent.abs() < 1e-3 {
        return vec![a, b];
    }
    let chord = b - a;
    let half = chord.norm() / 2.0;
    let radius = half / (extent / 2.0).sin().abs();
    let to_centre = (radius * radius - half * half).max(0.0).sqrt();
    let normal = Vector2::new(-chord.y, chord.x).normalize();
    let centre = a
        + chord / 2.0
        + normal
            * (to_centre
                * extent.signum()
                * if extent.abs() > std::f64::consts::PI {
                    -1.0
                } else {
                    1.0
                });
    let angle_of = |p: Point2<f64>| (p - centre).y.atan2((p - centre).x);
    let start = angle_of(a);
    // The sweep that actually ends at `b` from this centre: the short way round for arcs up to a
    // half turn, the long way for larger ones.
    let mut sweep = (angle_of(b) - start).rem_euclid(std::f64::consts::TAU);
    if (sweep > std::f64::consts::PI) != (extent.abs() > std::f64::consts::PI) {
        sweep -= std::f64::consts::TAU;
    }
    let steps = (extent.abs() / 10f64.to_radians()).ceil() as usize;
    (0..=steps)
        .map(|i| {
            let t = start + sweep * i as f64 / steps as f64;
            centre + Vector2::new(t.cos(), t.sin()) * radius
        })
        .collect()
}

/// An `AARRGGBB` hex colour as sRGB.
fn colour_attr(value: Option<&str>) -> Option<[u8; 3]> {
    let v = u32::from_str_radix(value?.trim(), 16).ok()?;
    Some([(v >> 16) as u8, (v >> 8) as u8, v as u8])
}

/// A colour for a model material the home gives no colour for, from the words in its name
/// (Sweet Home 3D's models use names like `flgrey`, `ltbrown` or `sand_stone`).
fn material_colour(name: &str) -> [u8; 3] {
    const WORDS: [(&str, [u8; 3]); 24] = [
        ("black", [30, 30, 30]),
        ("white", [240, 240, 240]),
        ("grey", [140, 140, 140]),
        ("gray", [140, 140, 140]),
        ("silver", [190, 190, 195]),
        ("charcoal", [60, 60, 60]),
        ("red", [190, 40, 40]),
        ("pink", [230, 140, 170]),
        ("orange", [230, 130, 40]),
        ("amber", [230, 160, 40]),
        ("yellow", [230, 210, 60]),
        ("mustard", [200, 170, 40]),
        ("gold", [210, 170, 60]),
        ("brass", [180, 150, 70]),
        ("bronze", [150, 100, 50]),
        ("green", [50, 140, 60]),
        ("lime", [140, 200, 60]),
        ("olive", [110, 120, 50]),
        ("teal", [30, 130, 130]),
        ("aqua", [60, 190, 200]),
        ("blue", [50, 80, 190]),
        ("iris", [40, 50, 120]),
        ("purple", [120, 60, 150]),
        ("brown", [120, 80, 45]),
    ];
    let lower = name.to_ascii_lowercase();
    let base = WORDS
        .iter()
        .find(|(w, _)| lower.contains(w))
        .map(|(_, c)| *c)
        .or_else(|| {
            ["sand", "tan", "blond", "beige", "wood", "bone", "flesh"]
                .iter()
                .any(|w| lower.contains(w))
                .then_some([200, 170, 120])
        })
        .unwrap_or([170, 170, 170]);
    let shade = |k: f64| base.map(|c| (f64::from(c) * k).clamp(0.0, 255.0) as u8);
    if lower.starts_with("dk") || lower.contains("dark") {
        shade(0.6)
    } else if lower.starts_with("lt") || lower.contains("light") {
        base.map(|c| c + (255 - c) / 2)
    } else {
        shade(1.0)
    }
}

/// A room category from its name: lower case, numbering dropped, common words mapped onto the
/// generator's categories ("Bedroom #3" is a bedroom, "Lounge" a living room).
fn category_of(name: &str) -> String {
    let lower = name.to_lowercase();
    let stem =
        lower.trim_end_matches(|c: char| c.is_ascii_digit() || c == '#' || c.is_whitespace());
    const MAP: [(&str, &str); 12] = [
        ("living", "living room"),
        ("lounge", "living room"),
        ("kitchen", "kitchen"),
        ("bath", "bathroom"),
        ("shower", "bathroom"),
        ("bedroom", "bedroom"),
        ("hall", "hall"),
        ("corridor", "hall"),
        ("entrance", "hall"),
        ("office", "office"),
        ("study", "office"),
        ("dining", "dining room"),
    ];
    MAP.iter().find(|(w, _)| stem.contains(w)).map_or_else(
        || {
            if stem.is_empty() {
                "room".to_owned()
            } else {
                stem.to_owned()
            }
        },
        |(_, c)| (*c).to_owned(),
    )
}

/// Makes room names unique by numbering repeats: a second "Bathroom" is "Bathroom 2".
fn unique_names(rooms: &mut [Room]) {
    for i in 0..rooms.len() {
        let earlier = rooms[..i]
            .iter()
            .filter(|r| r.name == rooms[i].name)
            .count();
        if earlier > 0 {
            rooms[i].name = format!("{} {}", rooms[i].name, earlier + 1);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn colours_and_categories() {
        assert_eq!(colour_attr(Some("FF00376B")), Some([0x00, 0x37, 0x6B]));
        assert_eq!(category_of("Bedroom #3"), "bedroom");
        assert_eq!(category_of("Living room"), "living room");
        assert_eq!(category_of("Terrace"), "terrace");
        assert!(material_colour("dkgrey")[0] < material_colour("ltgrey")[0]);
    }

    #[test]
    fn a_quarter_arc_keeps_its_ends_and_radius() {
        let pts = arc_points(
            Point2::new(1.0, 0.0),
            Point2::new(0.0, 1.0),
            std::f64::consts::FRAC_PI_2,
        );
        assert!((pts[0] - Point2::new(1.0, 0.0)).norm() < 1e-9);
        assert!(
            (pts.last().unwrap() - Point2::new(0.0, 1.0)).norm() < 1e-9,
            "{pts:?}"
        );
        let c = Point2::new(0.0, 0.0);
        assert!(
            pts.iter().all(|p| ((p - c).norm() - 1.0).abs() < 1e-9)
                || pts
                    .iter()
                    .all(|p| ((p - Point2::new(1.0, 1.0)).norm() - 1.0).abs() < 1e-9)
        );
    }
}

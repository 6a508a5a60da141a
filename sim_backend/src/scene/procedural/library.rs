//! Catalog furniture for procedural houses: the Sweet Home 3D catalog models that stand for
//! each of the generator's furniture categories, chosen by name, loaded once with their
//! meshes, and drawn into a placed piece's footprint in place of its parts.

use std::collections::BTreeMap;

use nalgebra::Point2;

use super::furnish::Placed;
use super::pieces::{Back, Piece};
use super::plan::Rect;
use crate::SimError;
use crate::scene::build::MeshBuilder;
use crate::scene::catalog::{Catalog, CatalogEntry};
use crate::scene::fit::{self, Fit};
use crate::scene::furniture_model::FurnitureModel;

/// The catalog names (lower case) each generator category takes its models from. A name
/// matches an entry of any catalog source that is not a door or window.
const NAMES: [(&str, &[&str]); 24] = [
    (
        "bed",
        &[
            "bed",
            "bed 140x190",
            "bed 90x190",
            "iron bed",
            "day bed",
            "captain's bed",
        ],
    ),
    ("nightstand", &["bedside table"]),
    ("wardrobe", &["wardrobe", "cupboard"]),
    (
        "dresser",
        &["dresser", "dresser with drawers", "dressing table"],
    ),
    (
        "sofa",
        &[
            "sofa",
            "sofa 2 seats",
            "sofa 3 seats",
            "couch",
            "clear sofa",
            "burlap sofa",
            "winchester sofa",
        ],
    ),
    (
        "armchair",
        &["armchair", "modern armchair", "winchester armchair"],
    ),
    ("tv stand", &["tv stand", "tv unit", "television cabinet"]),
    (
        "bookshelf",
        &[
            "bookcase",
            "filled bookcase",
            "full bookcase",
            "shelves",
            "vertical shelves",
        ],
    ),
    (
        "plant",
        &[
            "plant",
            "indoor plant",
            "ficus",
            "yucca",
            "bamboo",
            "spathiphyllum",
            "decorative plant",
        ],
    ),
    (
        "table",
        &[
            "table",
            "oak table",
            "square table",
            "round table",
            "glass table",
            "wooden table",
            "black table",
        ],
    ),
    ("coffee table", &["coffee table"]),
    (
        "chair",
        &[
            "chair",
            "oak chair",
            "chair with cushion",
            "osaka chair",
            "plastic chair",
            "folding chair",
        ],
    ),
    (
        "fridge",
        &["fridge", "refrigerator", "fridge & freezer", "large fridge"],
    ),
    ("stove", &["stove", "cooker", "large stove"]),
    (
        "cabinet",
        &[
            "lower cabinet",
            "kitchen cabinet",
            "drawers cabinet",
            "glass door cabinet",
            "filing cabinet",
        ],
    ),
    (
        "sink",
        &[
            "sink",
            "washbasin",
            "washbasin with cabinet",
            "vanity",
            "sink cabinet",
        ],
    ),
    ("toilet", &["toilet unit", "toilets unit"]),
    ("bathtub", &["bath", "fitted bath"]),
    ("desk", &["desk", "wooden desk", "desk table"]),
    ("floor lamp", &["lamp", "floor uplight"]),
    ("stool", &["stool", "bar stool"]),
    ("chest", &["chest", "trunck"]),
    (
        "washing machine",
        &[
            "washing machine",
            "clothes washing machine",
            "clothes washer",
        ],
    ),
    ("shower", &["shower stall"]),
];

/// Of the models nearest a footprint's proportions, how many a piece draws among.
const NEAREST: usize = 3;

/// Most triangles a model may have to furnish procedural houses, so a house of some forty
/// pieces stays near the homes' triangle counts (a few catalog plants have 100,000).
pub const MAX_MODEL_TRIANGLES: usize = 6000;

/// One catalog model a category draws from.
#[derive(Debug)]
struct LibraryModel {
    /// Its catalog name, which [`FurnitureLibrary::emit`] returns.
    name: String,
    /// Width, depth and height [m], as the catalog gives them.
    size: [f64; 3],
    /// Its own rotation, row-major.
    rotation: [f64; 9],
    model: FurnitureModel,
}

/// The catalog models of each generator category.
#[derive(Debug, Default)]
pub struct FurnitureLibrary {
    by_category: BTreeMap<&'static str, Vec<LibraryModel>>,
}

impl FurnitureLibrary {
    /// Loads every catalog model [`NAMES`] matches. A model that fails to load is an error
    /// naming its catalog, entry and file; one without triangles or with more than
    /// [`MAX_MODEL_TRIANGLES`] is left out.
    pub fn from_catalog(catalog: &Catalog) -> Result<Self, SimError> {
        let mut by_category: BTreeMap<&'static str, Vec<LibraryModel>> = BTreeMap::new();
        for entry in catalog.entries.iter().filter(|e| !e.door_or_window) {
            let Some(category) = category_of(entry) else {
                continue;
            };
            let model = catalog.model(entry)?;
            if model.obj.triangles.is_empty() || model.obj.triangles.len() > MAX_MODEL_TRIANGLES {
                continue;
            }
            by_category.entry(category).or_default().push(LibraryModel {
                name: entry.name.clone(),
                size: entry.size,
                rotation: entry.rotation,
                model,
            });
        }
        if by_category.is_empty() {
            let first = catalog
                .sources
                .first()
                .map(|s| s.path())
                .unwrap_or_default();
            return Err(SimError::format(
                first,
                "no catalog model matches a furniture category of the procedural houses",
            ));
        }
        Ok(Self { by_category })
    }

    /// How many models each category has, by category.
    pub fn counts(&self) -> Vec<(&'static str, usize)> {
        self.by_category
            .iter()
            .map(|(c, m)| (*c, m.len()))
            .collect()
    }

    /// Draws placed piece `p` as one of its category's models filling its footprint and
    /// height, its back to its wall, every material in `colour`, tagged `id`; `pick` chooses
    /// among the models nearest the footprint's proportions. Returns the model's name, or
    /// `None` when the category has no model.
    pub fn emit(
        &self,
        b: &mut MeshBuilder,
        p: &Placed,
        colour: [u8; 3],
        id: u32,
        pick: u64,
    ) -> Option<&str> {
        let (piece, f, height) = (p.piece, &p.footprint, p.piece.height);
        let models = self.by_category.get(piece.category)?;
        let (yaw, along, out) = orientation(piece, f, p.back);
        let target = [along, out, height];
        let mut ranked: Vec<(f64, usize)> = models
            .iter()
            .enumerate()
            .map(|(k, m)| (distortion(&m.size, &target), k))
            .collect();
        ranked.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
        let nearest = ranked.len().min(NEAREST);
        let chosen = &models[ranked[(pick % nearest as u64) as usize].1];
        let world = fit::place(
            &chosen.model.obj,
            &Fit {
                centre: Point2::new((f.x0 + f.x1) / 2.0, (f.y0 + f.y1) / 2.0),
                yaw,
                size: target,
                bottom: 0.0,
                mirrored: false,
                rotation: chosen.rotation,
            },
        );
        chosen
            .model
            .emit(&world, &|_| Some(colour), &|_| colour, id, b);
        Some(&chosen.name)
    }
}

/// The generator category a catalog entry stands for, by its name.
fn category_of(entry: &CatalogEntry) -> Option<&'static str> {
    let name = entry.name.trim().to_lowercase();
    NAMES
        .iter()
        .find(|(_, names)| names.contains(&name.as_str()))
        .map(|(category, _)| *category)
}

/// The turn that puts a model's front away from the wall at `back`, and the footprint's
/// extent along the model's width and its depth. At yaw 0 a model's front faces -y, so its
/// back is on the high-y side (side 1). A table stands with its width along the footprint's
/// longer side, whichever way it was placed.
fn orientation(piece: &Piece, f: &Rect, back: Back) -> (f64, f64, f64) {
    use std::f64::consts::{FRAC_PI_2, PI};
    let (w, d) = (f.width(), f.depth());
    let free_standing = piece.category.ends_with("table") && back == 0;
    if free_standing {
        return if w >= d {
            (0.0, w, d)
        } else {
            (FRAC_PI_2, d, w)
        };
    }
    match back {
        0 => (PI, w, d),
        1 => (0.0, w, d),
        2 => (FRAC_PI_2, d, w),
        _ => (-FRAC_PI_2, d, w),
    }
}

/// How far a model of `size` is stretched to fill `target`: the sum of the absolute log
/// ratios of width, depth and height.
fn distortion(size: &[f64; 3], target: &[f64; 3]) -> f64 {
    size.iter()
        .zip(target)
        .map(|(s, t)| (t / s.max(1e-3)).ln().abs())
        .sum()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_named_category_is_a_generator_category() {
        for (category, _) in NAMES {
            assert!(super::super::pieces::find(category).is_some(), "{category}");
        }
    }

    #[test]
    fn a_piece_faces_away_from_its_wall() {
        use nalgebra::Vector2;
        let piece = super::super::pieces::find("sofa").unwrap();
        let f = Rect {
            x0: 0.0,
            y0: 0.0,
            x1: 2.0,
            y1: 1.0,
        };
        // The model's front at yaw 0 is -y; turned by yaw it is (sin yaw, -cos yaw).
        let front = |yaw: f64| Vector2::new(yaw.sin(), -yaw.cos());
        let away = [
            Vector2::new(0.0, 1.0),
            Vector2::new(0.0, -1.0),
            Vector2::new(1.0, 0.0),
            Vector2::new(-1.0, 0.0),
        ];
        for (back, want) in away.iter().enumerate() {
            let (yaw, _, _) = orientation(piece, &f, back);
            assert!((front(yaw) - want).norm() < 1e-12, "back {back}: yaw {yaw}");
        }
    }

    /// A model whose back is marked: a floor triangle, and one standing up along the back
    /// (the file's low z; its front is +z) to the model's full height.
    fn marked_back() -> FurnitureModel {
        let obj = crate::scene::obj::parse(
            "v 0 0 0\nv 1 0 0\nv 0 0 1\nv 0 0 0\nv 1 0 0\nv 0.5 1 0\nf 1 2 3\nf 4 5 6\n",
        )
        .unwrap();
        FurnitureModel {
            obj,
            ..FurnitureModel::default()
        }
    }

    #[test]
    fn a_drawn_model_stands_its_back_against_the_wall() {
        let piece = super::super::pieces::find("sofa").unwrap();
        let mut library = FurnitureLibrary::default();
        library.by_category.insert(
            "sofa",
            vec![LibraryModel {
                name: "marked".into(),
                size: [2.0, 0.9, 0.85],
                rotation: crate::scene::fit::NO_ROTATION,
                model: marked_back(),
            }],
        );
        let footprint = Rect {
            x0: 1.0,
            y0: 2.0,
            x1: 3.0,
            y1: 2.9,
        };
        for back in 0..4 {
            // Sides 2 and 3 are along y: the same sofa turned a quarter.
            let f = if back < 2 {
                footprint
            } else {
                Rect {
                    x0: 1.0,
                    y0: 2.0,
                    x1: 1.9,
                    y1: 4.0,
                }
            };
            let placed = Placed {
                piece,
                footprint: f,
                back,
                room: 0,
                colour: "grey",
            };
            let mut b = MeshBuilder::new();
            assert_eq!(
                library.emit(&mut b, &placed, [1, 2, 3], 7, 0),
                Some("marked")
            );
            let mesh = b.finish();
            let top = mesh
                .vertices
                .iter()
                .copied()
                .max_by(|p, q| p.z.total_cmp(&q.z))
                .unwrap()
                .cast::<f64>();
            assert!((top.z - piece.height).abs() < 1e-5, "back {back}: {top}");
            let (wall, at) = match back {
                0 => (f.y0, top.y),
                1 => (f.y1, top.y),
                2 => (f.x0, top.x),
                _ => (f.x1, top.x),
            };
            assert!(
                (at - wall).abs() < 1e-5,
                "back {back}: the top {top} is off the wall"
            );
            assert!(mesh.colours.iter().all(|&c| c == [1, 2, 3]));
            assert!(mesh.object_ids.iter().all(|&id| id == 7));
        }
    }

    #[test]
    fn the_nearest_proportions_stretch_least() {
        let target = [1.6, 2.0, 0.55];
        assert!(distortion(&[1.58, 2.08, 0.7], &target) < distortion(&[0.9, 1.9, 0.5], &target));
        assert_eq!(distortion(&target, &target), 0.0);
    }
}

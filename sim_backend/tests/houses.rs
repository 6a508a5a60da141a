#![allow(clippy::unwrap_used)] // a test that cannot unwrap has failed

//! The procedural houses have the shapes of real homes: L-shaped rooms, corridors, open-plan
//! openings, doors of real widths, furniture on legs that still blocks the body, and textured
//! floors.

use nalgebra::Point2;
use robovln_config::Config;
use robovln_sim::Scene;
use robovln_sim::robot::RobotSpec;
use robovln_sim::scene::procedural;

const HOUSES: u64 = 60;

fn houses() -> Vec<Scene> {
    let cfg = Config::default();
    (0..HOUSES)
        .map(|seed| procedural::generate(seed, &cfg.scene).unwrap())
        .collect()
}

#[test]
fn houses_have_l_shaped_rooms_corridors_and_open_plans() {
    let cfg = Config::default();
    let (mut l_shaped, mut corridors, mut open_plans) = (0, 0, 0);
    for scene in houses() {
        l_shaped += scene.rooms.iter().filter(|r| r.polygon.len() == 6).count();
        corridors += scene
            .rooms
            .iter()
            .filter(|r| {
                let (lo, hi) = r.polygon.iter().fold(
                    (
                        Point2::new(f64::MAX, f64::MAX),
                        Point2::new(f64::MIN, f64::MIN),
                    ),
                    |(lo, hi), p| (lo.inf(p), hi.sup(p)),
                );
                let (w, d) = (hi.x - lo.x, hi.y - lo.y);
                r.category == "hall" && w.min(d) <= 1.5 + 1e-9 && w.max(d) >= 4.0
            })
            .count();
        for d in &scene.doors {
            if d.width > cfg.scene.door_width_m + 1e-9 {
                open_plans += 1;
                let categories: Vec<&str> = d
                    .rooms
                    .iter()
                    .map(|r| scene.rooms[r.unwrap()].category.as_str())
                    .collect();
                assert!(
                    categories.contains(&"living room"),
                    "{}: a wide opening between {categories:?}",
                    scene.name
                );
            } else {
                assert!(
                    d.width >= cfg.scene.door_width_min_m - 1e-9,
                    "{}: a door {} m wide",
                    scene.name,
                    d.width
                );
            }
        }
    }
    assert!(
        l_shaped >= 10,
        "{l_shaped} L-shaped rooms in {HOUSES} houses"
    );
    assert!(corridors >= 5, "{corridors} corridors in {HOUSES} houses");
    assert!(
        open_plans >= 5,
        "{open_plans} open-plan openings in {HOUSES} houses"
    );
}

#[test]
fn every_room_has_a_door_and_every_room_of_8_m2_its_furniture() {
    let (mut l_shaped, mut l_furnished) = (0, 0);
    for scene in houses() {
        for (r, room) in scene.rooms.iter().enumerate() {
            let doors = scene
                .doors
                .iter()
                .filter(|d| d.rooms.contains(&Some(r)))
                .count();
            assert!(doors >= 1, "{}: the {} has no door", scene.name, room.name);
            let pieces = scene.objects.iter().filter(|o| o.room == Some(r)).count();
            if room.area() >= 8.0 {
                assert!(
                    pieces >= 1,
                    "{}: the {} ({:.1} m²) is empty",
                    scene.name,
                    room.name,
                    room.area()
                );
            }
            if room.polygon.len() == 6 {
                l_shaped += 1;
                l_furnished += usize::from(pieces >= 2);
            }
        }
    }
    assert!(
        l_furnished * 10 >= l_shaped * 9,
        "{l_furnished} of {l_shaped} L-shaped rooms furnished"
    );
}

#[test]
fn door_widths_vary_within_the_configured_range() {
    let cfg = Config::default();
    let widths: Vec<f64> = houses()
        .iter()
        .flat_map(|s| s.doors.iter().map(|d| d.width))
        .filter(|&w| w <= cfg.scene.door_width_m + 1e-9)
        .collect();
    let narrowest = widths.iter().copied().fold(f64::MAX, f64::min);
    let widest = widths.iter().copied().fold(0.0, f64::max);
    assert!(narrowest < widest - 0.1, "{narrowest}..{widest}");
}

#[test]
fn a_table_top_blocks_the_body_though_only_its_legs_touch_the_floor() {
    let cfg = Config::default();
    let spec = RobotSpec::from_config(&cfg);
    let mut tables = 0;
    for scene in houses().iter().take(20) {
        let grid = spec.nav_grid(scene, cfg.scene.nav_cell_m).unwrap();
        for o in scene
            .objects
            .iter()
            .filter(|o| o.category.ends_with("table"))
        {
            tables += 1;
            let under = o.centre();
            assert!(
                !grid.is_navigable_at(&under),
                "{}: the floor under the {} {} table at {under} is navigable",
                scene.name,
                o.colour,
                o.category
            );
        }
    }
    assert!(tables >= 5, "{tables} tables in 20 houses");
}

#[test]
fn floors_are_textured_and_houses_are_furnished_at_the_configured_density() {
    let per_m2 = Config::default().scene.furniture_per_m2;
    let mut densities = Vec::new();
    let mut varied = false;
    for scene in houses() {
        let share = scene.mesh.textured_area_share();
        assert!(share > 0.1, "{}: textured share {share}", scene.name);
        let kinds = scene.mesh.textures.len();
        assert!(
            (1..=scene.rooms.len().min(3)).contains(&kinds),
            "{}: {kinds}",
            scene.name
        );
        varied |= kinds > 1;
        let floor: f64 = scene.rooms.iter().map(|r| r.area()).sum();
        let density = scene.objects.len() as f64 / floor;
        assert!(
            (0.2..per_m2 * 1.2).contains(&density),
            "{}: {density} pieces per m²",
            scene.name
        );
        densities.push(density);
    }
    // Doors, openings and walkways leave no room for some pieces, so a house holds fewer than
    // asked; the median still holds two thirds of the configured density.
    assert!(varied, "every house shows one floor texture");
    densities.sort_by(f64::total_cmp);
    let median = densities[densities.len() / 2];
    assert!(
        median >= per_m2 / 1.5,
        "median {median} pieces per m², {per_m2} asked"
    );
}

/// A unit box as an OBJ, y up: twelve triangles.
const BOX_OBJ: &str = "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nv 0 0 1\nv 1 0 1\nv 1 1 1\nv 0 1 1\n\
                       f 1 2 3\nf 1 3 4\nf 5 7 6\nf 5 8 7\nf 1 5 6\nf 1 6 2\n\
                       f 4 3 7\nf 4 7 8\nf 1 4 8\nf 1 8 5\nf 2 6 7\nf 2 7 3\n";

/// A catalog tree whose only models are a chair and a sofa, each a box.
fn box_catalog(dir: &std::path::Path) -> robovln_sim::scene::catalog::Catalog {
    use robovln_sim::scene::catalog::{Catalog, DEFAULT_CATALOG};
    let props = dir.join(DEFAULT_CATALOG);
    std::fs::create_dir_all(props.parent().unwrap()).unwrap();
    std::fs::create_dir_all(dir.join("models")).unwrap();
    std::fs::write(dir.join("models/box.obj"), BOX_OBJ).unwrap();
    std::fs::write(
        &props,
        "id#1=t#chair\nname#1=Chair\ncategory#1=Kitchen\nmodel#1=/models/box.obj\n\
         width#1=45\ndepth#1=50\nheight#1=90\n\
         id#2=t#sofa\nname#2=Sofa\ncategory#2=Living room\nmodel#2=/models/box.obj\n\
         width#2=200\ndepth#2=90\nheight#2=85\n",
    )
    .unwrap();
    Catalog::load(dir).unwrap()
}

#[test]
fn catalog_furniture_keeps_the_layout_and_draws_each_piece_as_its_model() {
    use procedural::FurnitureLibrary;
    use robovln_sim::scene::glb;
    let dir = tempfile::tempdir().unwrap();
    let library = FurnitureLibrary::from_catalog(&box_catalog(dir.path())).unwrap();
    assert_eq!(library.counts(), vec![("chair", 1), ("sofa", 1)]);
    let cfg = Config::default();
    let mut drawn = 0;
    for seed in 0..12 {
        let parts = procedural::generate(seed, &cfg.scene).unwrap();
        let scene = procedural::generate_with(seed, &cfg.scene, Some(&library)).unwrap();
        assert_eq!(
            (&scene.rooms, &scene.objects, &scene.doors),
            (&parts.rooms, &parts.objects, &parts.doors)
        );
        for (k, o) in scene.objects.iter().enumerate() {
            let id = k as u32 + 1;
            let mine: Vec<usize> = (0..scene.mesh.triangles.len())
                .filter(|&i| scene.mesh.object_ids[i] == id)
                .collect();
            let theirs = parts.mesh.object_ids.iter().filter(|&&i| i == id).count();
            if matches!(o.category.as_str(), "chair" | "sofa") {
                drawn += 1;
                assert_eq!(
                    mine.len(),
                    12,
                    "{} {}: the box model",
                    scene.name,
                    o.category
                );
                // The box fills the piece's footprint and height.
                for &i in &mine {
                    for c in scene.mesh.corners(i) {
                        let c = c.cast::<f64>();
                        assert!(c.x >= o.min.x - 1e-4 && c.x <= o.max.x + 1e-4, "{c}");
                        assert!(c.y >= o.min.y - 1e-4 && c.y <= o.max.y + 1e-4, "{c}");
                        assert!(c.z >= -1e-4 && c.z <= o.max.z + 1e-4, "{c}");
                    }
                }
            } else {
                assert_eq!(
                    mine.len(),
                    theirs,
                    "{} {}: its parts",
                    scene.name,
                    o.category
                );
            }
        }
        let back = glb::from_bytes(&glb::to_bytes(&scene), std::path::Path::new("s.glb")).unwrap();
        assert!(
            back == scene,
            "{}: a saved house loads back identical",
            scene.name
        );
    }
    assert!(drawn >= 10, "{drawn} chairs and sofas in 12 houses");
}

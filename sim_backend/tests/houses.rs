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
                    (Point2::new(f64::MAX, f64::MAX), Point2::new(f64::MIN, f64::MIN)),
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
    assert!(l_shaped >= 10, "{l_shaped} L-shaped rooms in {HOUSES} houses");
    assert!(corridors >= 5, "{corridors} corridors in {HOUSES} houses");
    assert!(open_plans >= 5, "{open_plans} open-plan openings in {HOUSES} houses");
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
        for o in scene.objects.iter().filter(|o| o.category.ends_with("table")) {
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
        assert!((1..=scene.rooms.len().min(3)).contains(&kinds), "{}: {kinds}", scene.name);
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
    assert!(median >= per_m2 / 1.5, "median {median} pieces per m², {per_m2} asked");
}

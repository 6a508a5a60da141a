//! The nine Sweet Home 3D example homes: they import, name their rooms, and the robot moves
//! through their real furniture meshes without ever ending inside one.

#![allow(clippy::unwrap_used)] // a test that cannot unwrap has failed

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use robovln_config::Config;
use robovln_sim::nav::{GeodesicField, astar};
use robovln_sim::robot::{Robot, RobotSpec, RobotState};
use robovln_sim::scene::sh3d;
use robovln_tests::{robovln, sweethome3d_homes};

#[test]
fn all_nine_homes_import_and_report_their_rooms_by_name() {
    let homes = sweethome3d_homes();
    assert_eq!(homes.len(), 9, "{homes:?}");
    let dir = tempfile::tempdir().unwrap();
    for home in &homes {
        let shown = home.display().to_string();
        let o = robovln(&["scene", "show", &shown, "--json"]);
        assert_eq!(
            o.status.code(),
            Some(0),
            "{shown}: {}",
            String::from_utf8_lossy(&o.stderr)
        );
        let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
        let rooms = v["rooms"].as_array().unwrap();
        assert!(rooms.len() >= 3, "{shown}: {} rooms", rooms.len());
        let named = rooms
            .iter()
            .filter(|r| !r["name"].as_str().unwrap().starts_with("room "))
            .count();
        assert!(named >= 3, "{shown}: rooms by name: {rooms:?}");
        assert!(v["navigable_area_m2"].as_f64().unwrap() > 10.0, "{shown}");
        assert!(v["objects"].as_array().unwrap().len() >= 10, "{shown}");

        let out = dir.path().join("home.glb").display().to_string();
        let o = robovln(&["scene", "import", &shown, "--out", &out]);
        assert_eq!(
            o.status.code(),
            Some(0),
            "{shown}: {}",
            String::from_utf8_lossy(&o.stderr)
        );
    }
}

#[test]
fn homes_with_several_levels_say_so() {
    let home = sweethome3d_homes()
        .into_iter()
        .find(|h| h.ends_with("4BedroomHouse.xml"))
        .unwrap();
    let scene = sh3d::load(&home).unwrap();
    assert!(
        scene
            .notes
            .iter()
            .any(|n| n.contains("2 levels") && n.contains("only")),
        "{:?}",
        scene.notes
    );
}

#[test]
fn random_commands_among_real_furniture_never_end_inside_it() {
    let cfg = Config::default();
    let spec = RobotSpec::from_config(&cfg);
    let home = sweethome3d_homes()
        .into_iter()
        .find(|h| h.ends_with("2BedroomApartment.xml"))
        .unwrap();
    let scene = sh3d::load(&home).unwrap();
    let grid = spec.nav_grid(&scene, cfg.scene.nav_cell_m).unwrap();
    let robot = Robot::new(spec, &scene);
    let cells: Vec<_> = grid.navigable_cells().collect();
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let mut state = RobotState::at(grid.centre(cells[rng.random_range(0..cells.len())]), 0.0);
    let mut touched = 0;
    for _ in 0..10_000 {
        robot.step(
            &mut state,
            rng.random_range(-1.5..1.5),
            rng.random_range(-1.5..1.5),
        );
        assert!(
            !robot.collides(&state.position),
            "inside an obstacle at {:?}",
            state.position
        );
        touched += usize::from(state.collided);
    }
    assert!(touched > 0);
    // A* agrees with the field in a real home too.
    let (s, g) = (grid.centre(cells[0]), grid.centre(cells[cells.len() - 1]));
    let path = astar(&grid, &s, &g).unwrap();
    let field = GeodesicField::toward(&grid, &g).unwrap();
    assert!((path.length_m - field.at_cell(&grid, grid.cell_of(&s).unwrap())).abs() <= grid.cell);
}

#![allow(clippy::unwrap_used)] // a test that cannot unwrap has failed

use nalgebra::{Point2, Vector2};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use robovln_config::Config;
use robovln_sim::nav::{GeodesicField, NavGrid, astar};
use robovln_sim::oracle::{HighLevelAction, Oracle, OracleSpec};
use robovln_sim::robot::{Robot, RobotSpec, RobotState, wrap_angle};
use robovln_sim::scene::procedural;

fn world(seed: u64) -> (robovln_sim::Scene, NavGrid, Robot) {
    let cfg = Config::default();
    let scene = procedural::generate(seed, &cfg.scene).unwrap();
    let spec = RobotSpec::from_config(&cfg);
    let grid = spec.nav_grid(&scene, cfg.scene.nav_cell_m).unwrap();
    let robot = Robot::new(spec, &scene);
    (scene, grid, robot)
}

#[test]
fn procedural_scene_has_rooms_and_floor() {
    let (scene, grid, _) = world(7);
    assert!(scene.rooms.len() >= 3, "{} rooms", scene.rooms.len());
    // Furnished as the homes are, about two fifths of the floor is free to drive on.
    let floor: f64 = scene.rooms.iter().map(|r| r.area()).sum();
    assert!(
        grid.navigable_area_m2() > 0.3 * floor,
        "{} m² of {floor} m²",
        grid.navigable_area_m2()
    );
    let cats: std::collections::BTreeSet<_> =
        scene.objects.iter().map(|o| o.category.as_str()).collect();
    println!(
        "rooms {:?} objects {} cats {cats:?} area {}",
        scene.rooms.iter().map(|r| &r.name).collect::<Vec<_>>(),
        scene.objects.len(),
        grid.navigable_area_m2()
    );
    // Every room is reachable.
    for room in &scene.rooms {
        let reachable = grid
            .navigable_cells()
            .any(|c| room.contains(&grid.centre(c)));
        assert!(reachable, "{} is cut off", room.name);
    }
}

#[test]
fn random_commands_never_end_inside_an_obstacle() {
    let (_, grid, robot) = world(3);
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let cells: Vec<_> = grid.navigable_cells().collect();
    let start = grid.centre(cells[rng.random_range(0..cells.len())]);
    let mut state = RobotState::at(start, 0.0);
    let mut collisions = 0;
    for _ in 0..10_000 {
        let v = rng.random_range(-1.5..1.5);
        let w = rng.random_range(-1.5..1.5);
        for _ in 0..3 {
            robot.step(&mut state, v, w);
            assert!(
                !robot.collides(&state.position),
                "inside an obstacle at {:?}",
                state.position
            );
            collisions += usize::from(state.collided);
        }
    }
    assert!(collisions > 0, "the walk should have touched something");
}

#[test]
fn astar_is_consistent_with_the_field() {
    let (_, grid, _) = world(5);
    let mut rng = ChaCha8Rng::seed_from_u64(2);
    let cells: Vec<_> = grid.navigable_cells().collect();
    for _ in 0..30 {
        let s = grid.centre(cells[rng.random_range(0..cells.len())]);
        let g = grid.centre(cells[rng.random_range(0..cells.len())]);
        let path = astar(&grid, &s, &g).unwrap();
        let field = GeodesicField::toward(&grid, &g).unwrap();
        assert!(path.length_m + 1e-9 >= (g - s).norm());
        let from_field = field.at_cell(&grid, grid.cell_of(&s).unwrap());
        assert!(
            (path.length_m - from_field).abs() <= grid.cell,
            "{} vs {from_field}",
            path.length_m
        );
    }
}

#[test]
fn the_carrot_lies_down_the_field_at_its_reach_in_the_free_space() {
    let (_, grid, _) = world(5);
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let cells: Vec<_> = grid.navigable_cells().collect();
    let mut checked = 0;
    for _ in 0..40 {
        let s = grid.centre(cells[rng.random_range(0..cells.len())]);
        let g = grid.centre(cells[rng.random_range(0..cells.len())]);
        let field = GeodesicField::toward(&grid, &g).unwrap();
        let (from, to) = (field.at(&grid, &s), field.at(&grid, &g));
        let carrot = field.carrot(&grid, &s, 0.4).unwrap();
        let there = field.at(&grid, &carrot);
        assert!(grid.is_navigable_at(&carrot));
        if from <= 0.4 {
            // Within reach of the goal the carrot is the goal.
            assert!((carrot - g).norm() <= grid.cell, "{carrot} vs {g}");
            continue;
        }
        // Going down the field: nearer the goal by about its straight distance from here.
        let reach = (carrot - s).norm();
        assert!(
            (0.4..0.4 + 2.0 * grid.cell).contains(&reach),
            "reach {reach}"
        );
        assert!(there < from - 0.3, "{there} from {from}");
        assert!(there >= to);
        checked += 1;
    }
    assert!(
        checked > 20,
        "{checked} episodes far enough from their goal"
    );
    // Far off the navigable area there is none.
    assert!(
        GeodesicField::toward(&grid, &grid.centre(cells[0]))
            .unwrap()
            .carrot(&grid, &Point2::new(-1e3, -1e3), 0.4)
            .is_none()
    );
}

#[test]
fn oracle_brings_the_robot_to_the_goal() {
    // 1,000 random reachable starts over four apartments, each toward a random goal, executed
    // as discrete moves with collision checking.
    let spec = OracleSpec::default();
    let (mut ok, mut total) = (0, 0);
    for seed in [9, 21, 33, 45] {
        let (_, grid, robot) = world(seed);
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let cells: Vec<_> = grid.navigable_cells().collect();
        for _ in 0..250 {
            let goal = grid.centre(cells[rng.random_range(0..cells.len())]);
            let field = GeodesicField::toward(&grid, &goal).unwrap();
            let oracle = Oracle::new(&grid, &field, spec);
            let mut p: Point2<f64> = grid.centre(cells[rng.random_range(0..cells.len())]);
            let mut yaw = rng.random_range(-std::f64::consts::PI..std::f64::consts::PI);
            let mut prev = None;
            for _ in 0..800 {
                let a = oracle.label(&p, yaw, prev);
                match a {
                    HighLevelAction::Stop => break,
                    HighLevelAction::Forward => {
                        let to = p + Vector2::new(yaw.cos(), yaw.sin()) * spec.forward_m;
                        p = robot.slide(p, to).0;
                    }
                    HighLevelAction::Left => yaw = wrap_angle(yaw + spec.turn_rad),
                    HighLevelAction::Right => yaw = wrap_angle(yaw - spec.turn_rad),
                }
                prev = Some(a);
            }
            total += 1;
            ok += usize::from((p - goal).norm() <= spec.goal_radius_m + 1e-9);
        }
    }
    assert_eq!(total, 1000);
    assert!(ok * 100 >= total * 99, "{ok}/{total} reached the goal");
}

#[test]
fn oracle_labels_follow_the_geometry() {
    let (_, grid, _) = world(9);
    let cells: Vec<_> = grid.navigable_cells().collect();
    // A goal with open floor 0.6 m to its -x side, so the straight approach is the shortest.
    let (goal, behind, field) = cells
        .iter()
        .map(|&c| grid.centre(c))
        .filter(|g| {
            grid.clearance_at(g) > 0.5 && grid.clearance_at(&(g - Vector2::new(0.6, 0.0))) > 0.5
        })
        .find_map(|g| {
            let field = GeodesicField::toward(&grid, &g)?;
            let behind = g - Vector2::new(0.6, 0.0);
            ((field.at(&grid, &behind) - 0.6).abs() < 0.05).then_some((g, behind, field))
        })
        .unwrap();
    let oracle = Oracle::new(&grid, &field, OracleSpec::default());
    assert_eq!(oracle.label(&goal, 0.0, None), HighLevelAction::Stop);
    assert_eq!(oracle.label(&behind, 0.0, None), HighLevelAction::Forward);
    assert_eq!(oracle.label(&behind, 0.5, None), HighLevelAction::Right);
    assert_eq!(oracle.label(&behind, -0.5, None), HighLevelAction::Left);
    // Facing away it turns, and the next label does not reverse the turn.
    let first = oracle.label(&behind, std::f64::consts::PI, None);
    assert!(matches!(
        first,
        HighLevelAction::Left | HighLevelAction::Right
    ));
    let step = if first == HighLevelAction::Left {
        0.26
    } else {
        -0.26
    };
    assert_eq!(
        oracle.label(&behind, std::f64::consts::PI + step, Some(first)),
        first
    );
}

#[test]
fn oracle_brings_a_robot_back_that_drifted_off_the_area_facing_an_obstacle() {
    // A controller can leave the navigable area: the robot is free but closer to an obstacle
    // than the grid allows. From such poses, facing the obstacle, the oracle's labels driven
    // continuously must get it back and to the goal, not push it on into what it touches.
    let spec = OracleSpec::default();
    let (mut ok, mut total) = (0, 0);
    for seed in [12, 40] {
        let (_, grid, robot) = world(seed);
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let navigable: Vec<_> = grid.navigable_cells().collect();
        let off_area: Vec<Point2<f64>> = (0..grid.width * grid.height)
            .map(|i| grid.centre((i % grid.width, i / grid.width)))
            .filter(|p| {
                !grid.is_navigable_at(p)
                    && !robot.collides(p)
                    && grid.nearest_navigable(p, 0.1).is_some()
            })
            .collect();
        assert!(
            off_area.len() > 100,
            "seed {seed}: {} poses off the area",
            off_area.len()
        );
        for _ in 0..40 {
            let start = off_area[rng.random_range(0..off_area.len())];
            // Face where the clearance drops fastest: toward the obstacle.
            let yaw = (0..16)
                .map(|k| f64::from(k) * std::f64::consts::TAU / 16.0)
                .min_by(|a, b| {
                    let ahead =
                        |y: f64| grid.clearance_at(&(start + Vector2::new(y.cos(), y.sin()) * 0.1));
                    ahead(*a).total_cmp(&ahead(*b))
                })
                .unwrap();
            let goal = grid.centre(navigable[rng.random_range(0..navigable.len())]);
            let field = GeodesicField::toward(&grid, &goal).unwrap();
            let oracle = Oracle::new(&grid, &field, spec);
            let mut state = RobotState::at(start, yaw);
            let mut prev = None;
            for _ in 0..3000 {
                let a = oracle.label(&state.position, state.yaw, prev);
                let (v, w) = match a {
                    HighLevelAction::Stop => break,
                    HighLevelAction::Forward => (0.5, 0.0),
                    HighLevelAction::Left => (0.0, 1.0),
                    HighLevelAction::Right => (0.0, -1.0),
                };
                robot.step(&mut state, v, w);
                prev = Some(a);
            }
            total += 1;
            ok += usize::from(field.at(&grid, &state.position) <= spec.goal_radius_m + 1e-9);
        }
    }
    assert!(
        ok * 100 >= total * 95,
        "{ok}/{total} came back and reached the goal"
    );
}

#![allow(clippy::unwrap_used)] // a test that cannot unwrap has failed

use std::collections::BTreeSet;
use std::path::Path;

use nalgebra::{Point2, Point3};
use robovln_config::Config;
use robovln_sim::SimError;
use robovln_sim::nav::NavGrid;
use robovln_sim::scene::{MeshBuilder, Scene, glb, procedural};

fn cfg() -> Config {
    Config::default()
}

fn grid(scene: &Scene) -> Result<NavGrid, SimError> {
    NavGrid::build(scene, 0.1, 1.5, 0.05, 0.05)
}

#[test]
fn glb_round_trips_geometry_and_semantics() {
    let scene = procedural::generate(7, &cfg().scene).unwrap();
    let bytes = glb::to_bytes(&scene);
    let back = glb::from_bytes(&bytes, Path::new("s7.glb")).unwrap();
    assert!(back.mesh == scene.mesh, "mesh differs");
    assert_eq!(back.rooms, scene.rooms);
    assert_eq!(back.objects, scene.objects);
    assert_eq!(back.doors, scene.doors);
    assert_eq!(
        (&back.name, back.floor_z, &back.notes),
        (&scene.name, scene.floor_z, &scene.notes)
    );
    assert!(back == scene);
    assert!(
        glb::to_bytes(&back) == bytes,
        "saving again gives the same bytes"
    );
}

#[test]
fn generation_is_deterministic_and_seeds_differ() {
    let a = glb::to_bytes(&procedural::generate(41, &cfg().scene).unwrap());
    let b = glb::to_bytes(&procedural::generate(41, &cfg().scene).unwrap());
    let c = glb::to_bytes(&procedural::generate(42, &cfg().scene).unwrap());
    assert_eq!(a, b);
    assert_ne!(a, c);
}

#[test]
fn apartments_have_named_rooms_doors_and_varied_furniture() {
    let mut categories = BTreeSet::new();
    let mut colours = BTreeSet::new();
    let mut room_counts = BTreeSet::new();
    for seed in 0..24 {
        let scene = procedural::generate(seed, &cfg().scene).unwrap();
        let n = scene.rooms.len();
        assert!((3..=8).contains(&n), "seed {seed}: {n} rooms");
        room_counts.insert(n);
        let names: BTreeSet<_> = scene.rooms.iter().map(|r| r.name.clone()).collect();
        assert_eq!(names.len(), n, "seed {seed}: room names are unique");
        let graph = scene.room_graph();
        assert!(
            graph.iter().all(|next| !next.is_empty()),
            "seed {seed}: every room has a door"
        );
        let g = grid(&scene).unwrap();
        for room in &scene.rooms {
            assert!(
                g.navigable_cells().any(|c| room.contains(&g.centre(c))),
                "seed {seed}: {} is cut off",
                room.name
            );
        }
        for o in &scene.objects {
            categories.insert(o.category.clone());
            colours.insert(o.colour.clone());
            let same = scene
                .objects
                .iter()
                .filter(|p| p.category == o.category && p.colour == o.colour);
            assert_eq!(
                same.count(),
                1,
                "seed {seed}: two {} {}s",
                o.colour,
                o.category
            );
        }
        // Walls are 2.5 m high.
        let top = scene
            .mesh
            .vertices
            .iter()
            .map(|v| v.z)
            .fold(0.0f32, f32::max);
        assert!((top - 2.5).abs() < 1e-6);
    }
    assert!(categories.len() >= 12, "{categories:?}");
    assert!(colours.len() >= 8, "{colours:?}");
    assert!(room_counts.len() >= 3, "room counts vary: {room_counts:?}");
}

#[test]
fn seed_out_of_range_is_refused() {
    let err = procedural::generate(procedural::MAX_SEED + 1, &cfg().scene).unwrap_err();
    assert!(matches!(err, SimError::SeedOutOfRange { .. }));
    assert!(procedural::generate(procedural::MAX_SEED, &cfg().scene).is_ok());
}

#[test]
fn glb_without_triangles_is_refused() {
    let json = br#"{"asset":{"version":"2.0"},"scenes":[{"nodes":[]}],"scene":0}"#;
    let glb = gltf::binary::Glb {
        header: gltf::binary::Header {
            magic: *b"glTF",
            version: 2,
            length: 0,
        },
        json: json.to_vec().into(),
        bin: None,
    };
    let err = glb::from_bytes(&glb.to_vec().unwrap(), Path::new("empty.glb")).unwrap_err();
    assert!(matches!(err, SimError::NoTriangles { .. }), "{err}");
    assert!(err.to_string().starts_with("empty.glb: "));
}

#[test]
fn malformed_glb_is_refused() {
    let err = glb::from_bytes(b"glTF\x02\x00\x00\x00garbage", Path::new("bad.glb")).unwrap_err();
    assert!(matches!(err, SimError::Format { .. }), "{err}");
    assert!(err.to_string().starts_with("bad.glb: not a glTF/GLB file"));
}

#[test]
fn a_scene_without_floor_has_no_navigable_area() {
    let mut b = MeshBuilder::new();
    b.aabb(
        Point3::new(0.0, 0.0, 0.0),
        Point3::new(0.1, 5.0, 2.5),
        [200; 3],
        0,
    );
    let scene = Scene {
        name: "walls only".into(),
        mesh: b.finish(),
        floor_z: 0.0,
        rooms: vec![],
        objects: vec![],
        doors: vec![],
        notes: vec![],
    };
    let err = grid(&scene).unwrap_err();
    assert!(matches!(err, SimError::NoNavigableFloor { .. }), "{err}");
}

#[test]
fn a_corridor_narrower_than_the_robot_is_not_navigable() {
    // Two floors joined by a 0.15 m gap between walls: the robot (0.2 m wide) cannot pass.
    let mut b = MeshBuilder::new();
    let floor = |b: &mut MeshBuilder, x0: f64, x1: f64| {
        b.quad(
            [
                Point3::new(x0, 0.0, 0.0),
                Point3::new(x1, 0.0, 0.0),
                Point3::new(x1, 3.0, 0.0),
                Point3::new(x0, 3.0, 0.0),
            ],
            [100; 3],
            0,
        )
    };
    floor(&mut b, 0.0, 7.0);
    b.aabb(
        Point3::new(3.0, 0.0, 0.0),
        Point3::new(4.0, 1.4, 2.5),
        [200; 3],
        0,
    );
    b.aabb(
        Point3::new(3.0, 1.55, 0.0),
        Point3::new(4.0, 3.0, 2.5),
        [200; 3],
        0,
    );
    let scene = Scene {
        name: "narrow".into(),
        mesh: b.finish(),
        floor_z: 0.0,
        rooms: vec![],
        objects: vec![],
        doors: vec![],
        notes: vec![],
    };
    let g = grid(&scene).unwrap();
    let left = g.is_navigable_at(&Point2::new(1.5, 1.5));
    let right = g.is_navigable_at(&Point2::new(5.5, 1.5));
    assert!(left != right, "only one side is the largest region");
}

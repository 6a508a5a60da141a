//! Procedural houses furnished from Sweet Home 3D's fetched catalogs: the real models stand in
//! the generator's layout, a table top still blocks the body over free floor between its legs,
//! and the expert still solves the episodes drawn in them.

#![allow(clippy::unwrap_used)] // a test that cannot unwrap has failed

use robovln_config::Config;
use robovln_sim::robot::RobotSpec;
use robovln_sim::scene::catalog::Catalog;
use robovln_sim::scene::procedural::{self, FurnitureLibrary};
use robovln_tests::{assert_refused, assets_dir, robovln};

fn library() -> FurnitureLibrary {
    let root = assets_dir().join("sweethome3d");
    let catalog = Catalog::load(&root).unwrap_or_else(|e| {
        panic!("{e}; fetch the catalogs with `robovln assets fetch` (scripts/test does)")
    });
    FurnitureLibrary::from_catalog(&catalog).unwrap()
}

#[test]
fn catalog_models_stand_in_the_layout_and_table_tops_block_the_body() {
    let library = library();
    let counts = library.counts();
    assert!(counts.len() >= 20, "{counts:?}");
    let cfg = Config::default();
    let spec = RobotSpec::from_config(&cfg);
    let (mut tables, mut beds) = (0, 0);
    for seed in 0..10 {
        let parts = procedural::generate(seed, &cfg.scene).unwrap();
        let scene = procedural::generate_with(seed, &cfg.scene, Some(&library)).unwrap();
        assert_eq!(scene.objects, parts.objects, "{}", scene.name);
        assert!(
            scene.mesh.triangles.len() > 10 * parts.mesh.triangles.len(),
            "{}: {} triangles against the parts' {}",
            scene.name,
            scene.mesh.triangles.len(),
            parts.mesh.triangles.len()
        );
        let grid = spec.nav_grid(&scene, cfg.scene.nav_cell_m).unwrap();
        for o in &scene.objects {
            if o.category.ends_with("table") || o.category == "bed" {
                let under = o.centre();
                assert!(
                    !grid.is_navigable_at(&under),
                    "{}: the floor under the {} {} at {under} is navigable",
                    scene.name,
                    o.colour,
                    o.category
                );
                if o.category == "bed" {
                    beds += 1;
                } else {
                    tables += 1;
                }
            }
        }
    }
    assert!(
        tables >= 5 && beds >= 3,
        "{tables} tables and {beds} beds in 10 houses"
    );
}

#[test]
fn a_benchmark_of_catalog_houses_is_solved_by_the_expert_and_an_unfetched_catalog_exits_2() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("b");
    let assets = format!("run.assets_dir={}", assets_dir().display());
    let o = robovln(&[
        "dataset",
        "build",
        "--out",
        out.to_str().unwrap(),
        "--procedural",
        "4",
        "--set",
        "scene.furniture_models=catalog",
        "--set",
        &assets,
        "--set",
        "dataset.homes_per_scene=0",
        "--set",
        "dataset.train_per_scene=6",
        "--set",
        "dataset.val_seen_per_scene=1",
        "--set",
        "dataset.val_unseen_per_scene=6",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let stats: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("stats.json")).unwrap()).unwrap();
    let kept = stats["kept_share"].as_f64().unwrap();
    assert!(kept >= 0.9, "the expert kept {kept} of the candidates");

    let scene = dir.path().join("s.glb");
    let o = robovln(&[
        "scene",
        "generate",
        "--seed",
        "3",
        "--out",
        scene.to_str().unwrap(),
        "--set",
        "scene.furniture_models=catalog",
        "--set",
        "run.assets_dir=/nonexistent",
    ]);
    assert_refused(&o, &["/nonexistent/sweethome3d", "robovln assets fetch"]);
    assert!(!scene.exists());
}

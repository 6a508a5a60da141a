//! The two renderers agree: the CPU ray caster and wgpu (on lavapipe where there is no GPU)
//! draw the same depth and colour from the same poses.

#![allow(clippy::unwrap_used)] // a test that cannot unwrap has failed

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use robovln_config::{Config, Renderer as RendererChoice, WgpuBackend};
use robovln_sim::Scene;
use robovln_sim::robot::RobotSpec;
use robovln_sim::scene::{procedural, sh3d};
use robovln_sim::sensor::{Camera, CpuRenderer, Frame, GpuRenderer, Renderer, open};
use robovln_tests::sweethome3d_homes;

/// Shares of pixels whose depth agrees within 1 cm and whose colour is identical, over 20
/// random navigable poses.
fn agreement(scene: &Scene, seed: u64) -> (f64, f64) {
    let cfg = Config::default();
    let camera = Camera::from_config(&cfg).with_size(96, 72);
    let spec = RobotSpec::from_config(&cfg);
    let grid = spec.nav_grid(scene, cfg.scene.nav_cell_m).unwrap();
    let cells: Vec<_> = grid.navigable_cells().collect();
    let mut cpu = CpuRenderer::new(scene, camera.clone(), 2, "test");
    let mut gpu = GpuRenderer::new(scene, camera.clone(), WgpuBackend::Auto, "test")
        .unwrap_or_else(|e| {
            panic!("{e}: the parity test needs wgpu (scripts/test installs lavapipe)")
        });
    let n = camera.pixels();
    let (mut rgb_a, mut depth_a, mut rgb_b, mut depth_b) =
        (vec![0; n * 3], vec![0.0; n], vec![0; n * 3], vec![0.0; n]);
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let (mut depth_ok, mut colour_ok, mut hits) = (0, 0, 0);
    for _ in 0..20 {
        let p = grid.centre(cells[rng.random_range(0..cells.len())]);
        let view = camera.view(
            scene.floor_z,
            p.x,
            p.y,
            rng.random_range(-std::f64::consts::PI..std::f64::consts::PI),
        );
        cpu.render(
            &view,
            &mut Frame::new(&camera, &mut rgb_a, &mut depth_a).unwrap(),
        )
        .unwrap();
        gpu.render(
            &view,
            &mut Frame::new(&camera, &mut rgb_b, &mut depth_b).unwrap(),
        )
        .unwrap();
        for i in 0..n {
            depth_ok += usize::from((depth_a[i] - depth_b[i]).abs() <= 0.01);
            colour_ok += usize::from(rgb_a[i * 3..i * 3 + 3] == rgb_b[i * 3..i * 3 + 3]);
            hits += usize::from(depth_a[i] < camera.depth_max_m as f32);
        }
    }
    let total = (20 * n) as f64;
    // Windows and rooms without a ceiling let some rays out; most must hit something.
    assert!(
        hits as f64 > 0.75 * total,
        "most rays should hit something indoors: {hits} of {total}"
    );
    (depth_ok as f64 / total, colour_ok as f64 / total)
}

#[test]
fn cpu_and_wgpu_agree_in_a_procedural_apartment() {
    let scene = procedural::generate(11, &Config::default().scene).unwrap();
    let (depth, colour) = agreement(&scene, 1);
    assert!(depth >= 0.995, "depth agrees on {:.3}%", depth * 100.0);
    assert!(colour >= 0.99, "colour agrees on {:.3}%", colour * 100.0);
}

#[test]
fn cpu_and_wgpu_agree_in_a_sweet_home_3d_home() {
    let home = sweethome3d_homes()
        .into_iter()
        .find(|h| h.ends_with("Studio.xml"))
        .unwrap();
    let scene = sh3d::load(&home).unwrap();
    let (depth, colour) = agreement(&scene, 2);
    assert!(depth >= 0.995, "depth agrees on {:.3}%", depth * 100.0);
    assert!(colour >= 0.99, "colour agrees on {:.3}%", colour * 100.0);
}

#[test]
fn a_door_in_the_map_is_an_opening_in_the_view() {
    // Standing in a room facing one of its doors, the camera sees through the opening into the
    // next room, with wall either side of it at the door's distance.
    let cfg = Config::default();
    let scene = procedural::generate(7, &cfg.scene).unwrap();
    let spec = RobotSpec::from_config(&cfg);
    let grid = spec.nav_grid(&scene, cfg.scene.nav_cell_m).unwrap();
    let camera = Camera::from_config(&cfg).with_size(128, 96);
    let mut cpu = CpuRenderer::new(&scene, camera.clone(), 1, "test");
    let (mut rgb, mut depth) = (vec![0; camera.pixels() * 3], vec![0.0; camera.pixels()]);
    let f = camera.focal_px();
    let mut seen = 0;
    for door in scene
        .doors
        .iter()
        .filter(|d| d.rooms.iter().all(Option::is_some))
    {
        let room = &scene.rooms[door.rooms[0].unwrap()];
        let spot = grid.navigable_cells().map(|c| grid.centre(c)).find(|p| {
            let d = (door.position - p).norm();
            room.contains(p) && (1.2..1.6).contains(&d)
        });
        let Some(p) = spot else { continue };
        let to_door = door.position - p;
        let dist = to_door.norm();
        let view = camera.view(scene.floor_z, p.x, p.y, to_door.y.atan2(to_door.x));
        cpu.render(
            &view,
            &mut Frame::new(&camera, &mut rgb, &mut depth).unwrap(),
        )
        .unwrap();
        let row = camera.height as usize / 2 + 4; // a little below the horizon: under the lintel
        let at = |dx: f64| {
            let u = (f64::from(camera.width) / 2.0 + dx * f).round() as usize;
            depth[row * camera.width as usize + u.min(camera.width as usize - 1)]
        };
        let beside = (door.width / 2.0 + 0.3) / dist;
        let through = f64::from(at(0.0)) > dist + 0.5;
        let wall = |d: f32| (f64::from(d) - dist).abs() < 0.6;
        if through && (wall(at(-beside)) || wall(at(beside))) {
            seen += 1;
        }
    }
    assert!(
        seen >= 1,
        "no door of procedural-7 looked like an opening in a wall"
    );
}

#[test]
fn an_adapter_that_refuses_the_pipeline_is_an_error_and_auto_falls_back_to_the_cpu() {
    // GL on llvmpipe (any machine without Mesa's Vulkan driver, where `cargo run` first
    // runs) offers an adapter and then refuses the depth target's format. That was a panic
    // inside wgpu; now `wgpu` by name reports it and `auto` draws with the ray caster, the
    // same frame the ray caster draws.
    let mut cfg = Config::default();
    cfg.sensor.wgpu_backend = WgpuBackend::Gl;
    cfg.sensor.renderer = RendererChoice::Auto;
    let scene = procedural::generate(11, &cfg.scene).unwrap();
    let camera = Camera::from_config(&cfg);
    let view = camera.view(scene.floor_z, 0.0, 0.0, 0.3);
    let draw = |r: &mut dyn Renderer| {
        let (mut rgb, mut depth) = (vec![0; camera.pixels() * 3], vec![0.0; camera.pixels()]);
        r.render(
            &view,
            &mut Frame::new(&camera, &mut rgb, &mut depth).unwrap(),
        )
        .map(|()| (rgb, depth))
    };
    let mut chosen = open(&scene, &cfg).unwrap();
    let frame = draw(chosen.as_mut()).unwrap();
    match GpuRenderer::new(&scene, camera.clone(), WgpuBackend::Gl, "test") {
        Ok(mut gl) => {
            // This machine's GL takes the pipeline: then `auto` chose it and it draws.
            assert_eq!(chosen.info().backend, "wgpu");
            draw(&mut gl).unwrap();
        }
        Err(e) => {
            assert_eq!(chosen.info().backend, "cpu", "{e}");
            assert!(
                chosen.info().reason.contains(&e.to_string()),
                "{}",
                chosen.info().reason
            );
            let mut cpu = CpuRenderer::new(&scene, camera.clone(), 2, "test");
            assert!(
                draw(&mut cpu).unwrap() == frame,
                "the fallback is the ray caster"
            );
        }
    }
}

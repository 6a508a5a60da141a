//! The two renderers agree: the CPU ray caster and wgpu (on lavapipe where there is no GPU)
//! draw the same depth and colour from the same poses.

#![allow(clippy::unwrap_used)] // a test that cannot unwrap has failed

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use robovln_config::{Config, Renderer as RendererChoice, WgpuBackend};
use robovln_sim::Scene;
use robovln_sim::robot::RobotSpec;
use robovln_sim::scene::{glb, procedural, sh3d};
use robovln_sim::sensor::{Camera, CpuRenderer, Frame, GpuRenderer, Renderer, open};
use robovln_tests::sweethome3d_homes;

/// Shares of pixels whose depth agrees within 1 cm and whose colour is identical, over 20
/// random navigable poses.
fn agreement(scene: &Scene, seed: u64) -> (f64, f64) {
    let (depth, colour, _) = agreement_within(scene, seed, 0);
    (depth, colour)
}

/// Shares of pixels whose depth agrees within 1 cm, whose colour is identical, and whose
/// colour is within `levels` on every channel, over 20 random navigable poses.
fn agreement_within(scene: &Scene, seed: u64, levels: u8) -> (f64, f64, f64) {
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
    let (mut depth_ok, mut colour_ok, mut near_ok, mut hits) = (0, 0, 0, 0);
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
            near_ok +=
                usize::from((0..3).all(|k| rgb_a[i * 3 + k].abs_diff(rgb_b[i * 3 + k]) <= levels));
            hits += usize::from(depth_a[i] < camera.depth_max_m as f32);
        }
    }
    let total = (20 * n) as f64;
    // Windows and rooms without a ceiling let some rays out; most must hit something.
    assert!(
        hits as f64 > 0.75 * total,
        "most rays should hit something indoors: {hits} of {total}"
    );
    (
        depth_ok as f64 / total,
        colour_ok as f64 / total,
        near_ok as f64 / total,
    )
}

fn textured_room() -> Scene {
    let fixture =
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("fixtures/textured_room.glb");
    glb::load(&fixture).unwrap()
}

#[test]
fn cpu_and_wgpu_agree_in_a_textured_room() {
    let scene = textured_room();
    let (depth, colour, near) = agreement_within(&scene, 3, 2);
    assert!(depth >= 0.995, "depth agrees on {:.3}%", depth * 100.0);
    assert!(colour >= 0.99, "colour agrees on {:.3}%", colour * 100.0);
    assert!(
        near >= 0.999,
        "colour within 2 levels on {:.3}%",
        near * 100.0
    );
}

/// Runs of pixels along `row` that are red (red over twice blue) or blue (the other way).
fn stripe_runs(rgb: &[u8], width: usize, row: usize) -> Vec<(bool, usize)> {
    let mut runs: Vec<(bool, usize)> = Vec::new();
    for x in 0..width {
        let p = &rgb[(row * width + x) * 3..(row * width + x) * 3 + 3];
        let (r, b) = (u32::from(p[0]), u32::from(p[2]));
        let red = if r > 2 * b {
            true
        } else if b > 2 * r {
            false
        } else {
            continue;
        };
        match runs.last_mut() {
            Some((colour, n)) if *colour == red => *n += 1,
            _ => runs.push((red, 1)),
        }
    }
    runs
}

#[test]
fn both_renderers_draw_the_fixture_textures_pattern() {
    // From the room's centre, facing a wall 2 m away with a 90° field of view, the camera sees
    // the whole 4 m wall: its texture of eight red and blue stripes, twice, so 16 runs of red
    // and blue across the middle row; below them the floor's checker, green left, yellow right
    // (trimesh writes its v-up texture coordinates flipped, as glTF's v runs down the image).
    let scene = textured_room();
    let cfg = Config::default();
    let camera = Camera::from_config(&cfg).with_size(96, 72);
    let view = camera.view(scene.floor_z, 0.0, 0.0, std::f64::consts::FRAC_PI_2);
    let mut cpu = CpuRenderer::new(&scene, camera.clone(), 1, "test");
    let mut gpu = GpuRenderer::new(&scene, camera.clone(), WgpuBackend::Auto, "test").unwrap();
    let (w, h) = (camera.width as usize, camera.height as usize);
    for renderer in [&mut cpu as &mut dyn Renderer, &mut gpu] {
        let (mut rgb, mut depth) = (vec![0; w * h * 3], vec![0.0; w * h]);
        renderer
            .render(
                &view,
                &mut Frame::new(&camera, &mut rgb, &mut depth).unwrap(),
            )
            .unwrap();
        let backend = renderer.info().backend;
        let runs = stripe_runs(&rgb, w, h / 2);
        assert!(
            (15..=17).contains(&runs.len()),
            "{backend}: {} runs of red and blue: {runs:?}",
            runs.len()
        );
        assert!(
            runs.iter().all(|&(_, n)| (3..=9).contains(&n)),
            "{backend}: stripes of 6 px or so: {runs:?}"
        );
        let px = |x: usize, y: usize| &rgb[(y * w + x) * 3..(y * w + x) * 3 + 3];
        let (left, right) = (px(w / 8, h - 1), px(w - 1 - w / 8, h - 1));
        assert!(
            left[1] > 2 * left[0] && left[1] > 2 * left[2],
            "{backend}: the floor's green square at the left: {left:?}"
        );
        assert!(
            right[0] > 150 && right[1] > 150 && right[2] < 100,
            "{backend}: the floor's yellow square at the right: {right:?}"
        );
        let ceiling = px(w / 2, 0);
        assert!(
            ceiling[0] == ceiling[1] && ceiling[1] == ceiling[2] && ceiling[0] > 60,
            "{backend}: the grey ceiling: {ceiling:?}"
        );
    }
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

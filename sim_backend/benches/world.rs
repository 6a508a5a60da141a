//! Step and navigability benchmarks, until `robovln bench sim` takes them over:
//! `cargo bench -p robovln-sim --bench world`. A step is one robot step (dynamics and
//! collision) plus one oracle query; p50 and p99 are over single steps on one core.

#![allow(clippy::print_stdout, clippy::print_stderr)] // a bench harness reports on the terminal

use std::hint::black_box;
use std::path::PathBuf;
use std::time::Instant;

use robovln_config::Config;
use robovln_sim::Scene;
use robovln_sim::nav::{GeodesicField, NavGrid};
use robovln_sim::oracle::{Oracle, OracleSpec};
use robovln_sim::robot::{Robot, RobotSpec, RobotState};
use robovln_sim::scene::{procedural, sh3d};

fn percentile(sorted: &[f64], p: f64) -> f64 {
    sorted[((sorted.len() - 1) as f64 * p).round() as usize]
}

fn bench(name: &str, scene: &Scene, cfg: &Config) {
    let spec = RobotSpec::from_config(cfg);
    let cell = cfg.scene.nav_cell_m;
    let mut builds = Vec::new();
    let mut grid = None;
    for _ in 0..5 {
        let t = Instant::now();
        grid = Some(
            NavGrid::build(scene, spec.radius, spec.height, spec.step_height, cell)
                .expect("navigable"),
        );
        builds.push(t.elapsed().as_secs_f64());
    }
    let grid = grid.expect("built");
    builds.sort_by(f64::total_cmp);
    let cells: Vec<_> = grid.navigable_cells().collect();
    let goal = grid.centre(cells[cells.len() / 3]);
    let field = GeodesicField::toward(&grid, &goal).expect("goal");
    let oracle = Oracle::new(&grid, &field, OracleSpec::default());
    let robot = Robot::new(spec, scene);
    let mut state = RobotState::at(grid.centre(cells[cells.len() * 2 / 3]), 0.0);
    let mut samples = Vec::with_capacity(20_000);
    let mut previous = None;
    for i in 0..20_000u32 {
        let t = Instant::now();
        let label = oracle.label(&state.position, state.yaw, previous);
        let w = match label as u8 {
            1 => 1.0,
            2 => -1.0,
            _ => 0.0,
        };
        robot.step(
            &mut state,
            if w == 0.0 { 0.8 } else { 0.2 },
            w + 0.3 * f64::from(i % 7) / 7.0,
        );
        samples.push(t.elapsed().as_secs_f64() * 1e6);
        previous = Some(black_box(label));
    }
    samples.sort_by(f64::total_cmp);
    println!(
        "{name:<36} {:>8} tris  step p50 {:>6.2} µs  p99 {:>6.2} µs  max {:>7.1} µs  navgrid {:>7.1} ms",
        scene.mesh.triangles.len(),
        percentile(&samples, 0.5),
        percentile(&samples, 0.99),
        samples[samples.len() - 1],
        builds[builds.len() / 2] * 1e3,
    );
}

fn main() {
    let cfg = Config::default();
    bench(
        "procedural-7",
        &procedural::generate(7, &cfg.scene).expect("seed"),
        &cfg,
    );
    let homes = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../.robovln/assets/sweethome3d")
        .join(sh3d::EXAMPLES_DIR);
    let Ok(entries) = std::fs::read_dir(&homes) else {
        eprintln!(
            "no Sweet Home 3D homes in {}: run `robovln assets fetch`",
            homes.display()
        );
        return;
    };
    let mut paths: Vec<_> = entries.filter_map(Result::ok).map(|e| e.path()).collect();
    paths.sort();
    for path in paths
        .iter()
        .filter(|p| p.extension().is_some_and(|x| x == "xml"))
    {
        let scene = sh3d::load(path).expect("home imports");
        bench(&scene.name.clone(), &scene, &cfg);
    }
}

//! Frames per second of each renderer that exists here, at the sensor sizes that matter, and
//! how closely the renderers agree.

use std::time::Instant;

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use robovln_config::Config;
use robovln_sim::Scene;
use robovln_sim::robot::RobotSpec;
use robovln_sim::sensor::{Camera, CpuRenderer, Frame, GpuRenderer, RenderError, Renderer, View};

use super::Percentiles;

/// Square frame sides measured [px].
pub const SIZES: [u32; 3] = [64, 128, 256];
/// Habitat-Sim's published RGB-D rate at 128×128 on a GPU [frames/s].
pub const HABITAT_SIM_FPS_128: f64 = 2050.0;
/// Poses cycled through while timing; parity is taken over all of them.
const POSES: usize = 16;
/// Timing runs at least this long and this many frames per row.
const MIN_SECONDS: f64 = 0.4;
const MIN_FRAMES: usize = 10;

/// One renderer at one size on one scene.
#[derive(Debug, Clone)]
pub struct RenderRow {
    /// `cpu` or `wgpu`.
    pub backend: &'static str,
    /// The adapter, or the CPU and its threads.
    pub device: String,
    /// Threads of the CPU ray caster; `None` for wgpu.
    pub threads: Option<usize>,
    /// Frame side [px].
    pub size: u32,
    /// Frames per second.
    pub fps: f64,
    /// Per-frame time [µs].
    pub frame: Percentiles,
}

/// How closely wgpu matches the CPU ray caster on the same poses.
#[derive(Debug, Clone, Copy)]
pub struct Parity {
    /// Frame side [px].
    pub size: u32,
    /// Share of pixels whose depths differ by at most 1 cm.
    pub depth_within_1cm: f64,
    /// Share of pixels of identical colour.
    pub colour_identical: f64,
}

/// The frame side texture cost is measured at [px].
pub const TEXTURE_COST_SIZE: u32 = 64;

/// What its textures cost one renderer on a textured scene: its median frame time against
/// the same scene's without textures, in the same run.
#[derive(Debug, Clone)]
pub struct TextureCost {
    /// `cpu×N` or `wgpu`.
    pub renderer: String,
    /// Median frame time, textured [µs].
    pub textured_us: f64,
    /// Median frame time, the same mesh untextured [µs].
    pub untextured_us: f64,
}

impl TextureCost {
    /// Textured over untextured time.
    pub fn ratio(&self) -> f64 {
        self.textured_us / self.untextured_us.max(1e-9)
    }
}

/// Everything measured on one scene.
#[derive(Debug, Clone)]
pub struct SceneRender {
    /// Triangles in the mesh.
    pub triangles: usize,
    /// Every renderer and size measured.
    pub rows: Vec<RenderRow>,
    /// wgpu against the CPU at 128², when wgpu exists.
    pub parity: Option<Parity>,
    /// Why wgpu was not measured, when it was not.
    pub wgpu_missing: Option<String>,
    /// Each renderer's texture cost at [`TEXTURE_COST_SIZE`]², for a scene with textures.
    pub texture_cost: Vec<TextureCost>,
}

/// Times the CPU ray caster on one thread and on `threads`, and wgpu when an adapter exists.
pub fn measure(scene: &Scene, cfg: &Config, threads: usize) -> Result<SceneRender, RenderError> {
    let views = poses(scene, cfg);
    let base = Camera::from_config(cfg);
    let mut rows = Vec::new();
    let mut parity = None;
    let mut wgpu_missing = None;
    for size in SIZES {
        let camera = base.with_size(size, size);
        let mut cpu_counts = vec![1];
        if threads > 1 {
            cpu_counts.push(threads);
        }
        for &t in &cpu_counts {
            let mut cpu = CpuRenderer::new(scene, camera.clone(), t, "bench");
            rows.push(RenderRow {
                threads: Some(t),
                ..time(&mut cpu, &views)?
            });
        }
        match GpuRenderer::new(scene, camera.clone(), cfg.sensor.wgpu_backend, "bench") {
            Ok(mut gpu) => {
                rows.push(time(&mut gpu, &views)?);
                if size == 128 {
                    let mut cpu = CpuRenderer::new(scene, camera.clone(), threads, "bench");
                    parity = Some(agreement(&mut cpu, &mut gpu, &views)?);
                }
            }
            Err(e) => wgpu_missing = Some(e.to_string()),
        }
    }
    let texture_cost = if scene.mesh.textures.is_empty() {
        Vec::new()
    } else {
        texture_cost(scene, cfg, &views, threads)?
    };
    Ok(SceneRender {
        triangles: scene.mesh.triangles.len(),
        rows,
        parity,
        wgpu_missing,
        texture_cost,
    })
}

/// Times each renderer at [`TEXTURE_COST_SIZE`]² on the scene and on its untextured twin,
/// one after the other on the same poses.
fn texture_cost(
    scene: &Scene,
    cfg: &Config,
    views: &[View],
    threads: usize,
) -> Result<Vec<TextureCost>, RenderError> {
    let camera = Camera::from_config(cfg).with_size(TEXTURE_COST_SIZE, TEXTURE_COST_SIZE);
    let plain = Scene {
        mesh: scene.mesh.untextured(),
        ..scene.clone()
    };
    let mut costs = Vec::new();
    let counts = if threads > 1 {
        vec![1, threads]
    } else {
        vec![1]
    };
    for t in counts {
        let mut textured = CpuRenderer::new(scene, camera.clone(), t, "bench");
        let mut untextured = CpuRenderer::new(&plain, camera.clone(), t, "bench");
        costs.push(TextureCost {
            renderer: format!("cpu×{t}"),
            textured_us: time(&mut textured, views)?.frame.p50,
            untextured_us: time(&mut untextured, views)?.frame.p50,
        });
    }
    let backend = cfg.sensor.wgpu_backend;
    if let (Ok(mut textured), Ok(mut untextured)) = (
        GpuRenderer::new(scene, camera.clone(), backend, "bench"),
        GpuRenderer::new(&plain, camera.clone(), backend, "bench"),
    ) {
        costs.push(TextureCost {
            renderer: "wgpu".into(),
            textured_us: time(&mut textured, views)?.frame.p50,
            untextured_us: time(&mut untextured, views)?.frame.p50,
        });
    }
    Ok(costs)
}

/// Random navigable poses with a fixed seed, so every run and renderer sees the same views.
fn poses(scene: &Scene, cfg: &Config) -> Vec<View> {
    let spec = RobotSpec::from_config(cfg);
    let camera = Camera::from_config(cfg);
    let Ok(grid) = spec.nav_grid(scene, cfg.scene.nav_cell_m) else {
        return vec![camera.view(scene.floor_z, 0.0, 0.0, 0.0)];
    };
    let cells: Vec<_> = grid.navigable_cells().collect();
    let mut rng = ChaCha8Rng::seed_from_u64(0);
    (0..POSES)
        .map(|_| {
            let p = grid.centre(cells[rng.random_range(0..cells.len())]);
            camera.view(
                scene.floor_z,
                p.x,
                p.y,
                rng.random_range(-std::f64::consts::PI..std::f64::consts::PI),
            )
        })
        .collect()
}

fn buffers(camera: &Camera) -> (Vec<u8>, Vec<f32>) {
    (vec![0; camera.pixels() * 3], vec![0.0; camera.pixels()])
}

fn time(renderer: &mut dyn Renderer, views: &[View]) -> Result<RenderRow, RenderError> {
    let camera = renderer.camera().clone();
    let (mut rgb, mut depth) = buffers(&camera);
    let mut frame = Frame::new(&camera, &mut rgb, &mut depth)?;
    for view in views.iter().take(3) {
        renderer.render(view, &mut frame)?;
    }
    let mut samples = Vec::new();
    let start = Instant::now();
    while samples.len() < MIN_FRAMES || start.elapsed().as_secs_f64() < MIN_SECONDS {
        let t = Instant::now();
        renderer.render(&views[samples.len() % views.len()], &mut frame)?;
        samples.push(t.elapsed().as_secs_f64() * 1e6);
    }
    let elapsed = start.elapsed().as_secs_f64();
    let frames = samples.len();
    let info = renderer.info();
    Ok(RenderRow {
        backend: info.backend,
        device: info.device.clone(),
        threads: None,
        size: camera.width,
        fps: frames as f64 / elapsed,
        frame: Percentiles::of(&mut samples).unwrap_or(Percentiles {
            p50: 0.0,
            p99: 0.0,
            max: 0.0,
            count: 0,
        }),
    })
}

fn agreement(
    cpu: &mut dyn Renderer,
    gpu: &mut dyn Renderer,
    views: &[View],
) -> Result<Parity, RenderError> {
    let camera = cpu.camera().clone();
    let (mut rgb_a, mut depth_a) = buffers(&camera);
    let (mut rgb_b, mut depth_b) = buffers(&camera);
    let (mut depth_ok, mut colour_ok) = (0usize, 0usize);
    for view in views {
        cpu.render(view, &mut Frame::new(&camera, &mut rgb_a, &mut depth_a)?)?;
        gpu.render(view, &mut Frame::new(&camera, &mut rgb_b, &mut depth_b)?)?;
        depth_ok += depth_a
            .iter()
            .zip(&depth_b)
            .filter(|(a, b)| (*a - *b).abs() <= 0.01)
            .count();
        colour_ok += rgb_a
            .chunks_exact(3)
            .zip(rgb_b.chunks_exact(3))
            .filter(|(a, b)| a == b)
            .count();
    }
    let total = (views.len() * camera.pixels()) as f64;
    Ok(Parity {
        size: camera.width,
        depth_within_1cm: depth_ok as f64 / total,
        colour_identical: colour_ok as f64 / total,
    })
}

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use clap::Subcommand;
use robovln_config::{Config, Override};
use robovln_sim::map::TopDownMap;
use robovln_sim::nav::{self, NavGrid};
use robovln_sim::robot::RobotSpec;
use robovln_sim::scene::{glb, procedural};
use robovln_sim::sensor::{self, Frame, image};
use robovln_sim::{Scene, SimError};
use serde_json::json;

use super::{CliError, ConfigSource, output};

#[derive(Debug, Subcommand)]
pub enum SceneCommand {
    /// Generate a procedural apartment (3 to 8 named rooms, doors, furniture) as GLB.
    ///
    /// The same seed always gives the same file, byte for byte.
    Generate {
        /// Seed of the apartment, 0 to 4294967295.
        #[arg(long)]
        seed: u64,
        /// GLB file to write.
        #[arg(long, value_name = "F.glb")]
        out: PathBuf,
        #[command(flatten)]
        source: ConfigSource,
    },
    /// Import a scene (a Sweet Home 3D Home.xml or .sh3d, or glTF/GLB with y up) and save it
    /// as GLB with its semantics.
    Import {
        /// The scene to import.
        src: PathBuf,
        /// GLB file to write.
        #[arg(long, value_name = "F.glb")]
        out: PathBuf,
        #[command(flatten)]
        source: ConfigSource,
    },
    /// Compare the benchmark's procedural houses with the Sweet Home 3D homes: rooms per scene,
    /// room area, free-floor share, the narrowest passage on expert paths, furniture per m²,
    /// triangles and texture coverage, as quartiles per set and the factor between medians.
    Stats {
        /// Procedural scenes to measure: the benchmark's first N (default: dataset.seen_scenes
        /// + dataset.unseen_scenes).
        #[arg(long, value_name = "N")]
        procedural: Option<u32>,
        /// Directory of Sweet Home 3D homes (default: dataset.homes_dir, else the example homes
        /// of `robovln assets fetch`, when fetched).
        #[arg(long, value_name = "DIR")]
        homes: Option<PathBuf>,
        /// Draw the comparison: one panel per figure, each set's quartiles as a box.
        #[arg(long, value_name = "OUT.png")]
        png: Option<PathBuf>,
        /// Print one JSON object instead of a table.
        #[arg(long)]
        json: bool,
        #[command(flatten)]
        source: ConfigSource,
    },
    /// List the furniture catalog (Sweet Home 3D's default catalog and its `.sh3f` plugin
    /// catalogs) per category: models, how many carry textures, median triangles. Every model
    /// is loaded with its materials and textures; an entry without a mesh, a missing model or a
    /// corrupt texture exits 2 naming the catalog, the entry and the file.
    Catalog {
        /// The catalog's root: the jar's unpacked tree with `furniture/*.sh3f` beside it
        /// (default: `run.assets_dir`/sweethome3d, as `robovln assets fetch` leaves it).
        #[arg(long, value_name = "DIR")]
        dir: Option<PathBuf>,
        /// Print one JSON object (per category, then every model) instead of a table.
        #[arg(long)]
        json: bool,
        #[command(flatten)]
        source: ConfigSource,
    },
    /// Summarise a scene (rooms, objects, triangles, navigable area, a spawn pose) and draw its
    /// top-down map.
    Show {
        /// The scene: a GLB saved by robovln, or any glTF/GLB.
        scene: PathBuf,
        /// Write a top-down map: navigable floor, walls, furniture by category, room names.
        #[arg(long, value_name = "MAP.png")]
        png: Option<PathBuf>,
        /// Print one JSON object instead of a table.
        #[arg(long)]
        json: bool,
        /// Render the robot's first-person view from this pose: `X,Y,YAW` in metres and
        /// radians, as `show --json` gives `spawn`.
        #[arg(long, value_name = "X,Y,YAW", value_parser = parse_view, allow_hyphen_values = true)]
        view: Option<[f64; 3]>,
        /// Write the view's colour image (with --view).
        #[arg(long, value_name = "OUT.png", requires = "view")]
        rgb: Option<PathBuf>,
        /// Write the view's depth as a 16-bit grayscale PNG in millimetres (with --view).
        #[arg(long, value_name = "OUT.png", requires = "view")]
        depth: Option<PathBuf>,
        /// Renderer for the view, over `sensor.renderer`.
        #[arg(long, value_enum, requires = "view")]
        renderer: Option<RendererFlag>,
        /// Image size for the view, over `sensor.width` and `sensor.height`.
        #[arg(long, value_name = "WxH", value_parser = parse_size, requires = "view")]
        size: Option<(u32, u32)>,
        #[command(flatten)]
        source: ConfigSource,
    },
}

/// `--renderer`.
#[derive(Debug, Clone, Copy, clap::ValueEnum)]
pub enum RendererFlag {
    /// wgpu when an adapter exists, else the CPU ray caster.
    Auto,
    /// The CPU ray caster.
    Cpu,
    /// wgpu; an error when no adapter exists.
    Wgpu,
}

fn parse_view(s: &str) -> Result<[f64; 3], String> {
    let parts: Vec<f64> = s
        .split(',')
        .map(|p| {
            p.trim()
                .parse::<f64>()
                .map_err(|_| format!("{p:?} is not a number"))
        })
        .collect::<Result<_, _>>()?;
    match parts[..] {
        [x, y, yaw] if parts.iter().all(|v| v.is_finite()) => Ok([x, y, yaw]),
        _ => Err(format!(
            "expected X,Y,YAW (three finite numbers), got {s:?}"
        )),
    }
}

fn parse_size(s: &str) -> Result<(u32, u32), String> {
    let (w, h) = s
        .split_once(['x', 'X'])
        .ok_or_else(|| format!("expected WxH such as 128x128, got {s:?}"))?;
    let px = |v: &str| {
        v.trim()
            .parse::<u32>()
            .map_err(|_| format!("{v:?} is not a pixel count"))
    };
    Ok((px(w)?, px(h)?))
}

pub fn run(cmd: SceneCommand) -> Result<(), CliError> {
    match cmd {
        SceneCommand::Generate { seed, out, source } => {
            let config = source.load(Vec::new())?;
            let library = crate::dataset::furniture::library(&config)?;
            let scene = procedural::generate_with(seed, &config.scene, library.as_ref())?;
            navigability(&scene, &config, &format!("procedural seed {seed}"))?;
            glb::save(&scene, &out)?;
            tracing::info!(scene = %scene.name, rooms = scene.rooms.len(), out = %out.display(), "scene written");
            Ok(())
        }
        SceneCommand::Stats {
            procedural,
            homes,
            png,
            json,
            source,
        } => {
            let config = source.load(Vec::new())?;
            super::scene_stats_cmd::run(&config, procedural, homes, png, json)
        }
        SceneCommand::Catalog { dir, json, source } => catalog(dir, json, source),
        SceneCommand::Import { src, out, source } => {
            let config = source.load(Vec::new())?;
            let scene = import(&src)?;
            navigability(&scene, &config, &src.display())?;
            for note in &scene.notes {
                tracing::warn!("{}: {note}", src.display());
            }
            glb::save(&scene, &out)?;
            tracing::info!(scene = %scene.name, rooms = scene.rooms.len(), out = %out.display(), "scene written");
            Ok(())
        }
        SceneCommand::Show {
            scene,
            png,
            json,
            view,
            rgb,
            depth,
            renderer,
            size,
            source,
        } => {
            let mut flags = Vec::new();
            if let Some(r) = renderer {
                let name = match r {
                    RendererFlag::Auto => "auto",
                    RendererFlag::Cpu => "cpu",
                    RendererFlag::Wgpu => "wgpu",
                };
                flags.push(Override::new("sensor.renderer", name, "--renderer"));
            }
            if let Some((w, h)) = size {
                flags.push(Override::new("sensor.width", i64::from(w), "--size"));
                flags.push(Override::new("sensor.height", i64::from(h), "--size"));
            }
            let config = source.load(flags)?;
            let loaded = import(&scene)?;
            let grid = navigability(&loaded, &config, &scene.display())?;
            if let Some(png) = &png {
                TopDownMap::new(&loaded, &grid).save(png)?;
            }
            if let Some(pose) = view {
                if rgb.is_none() && depth.is_none() {
                    return Err(CliError::BadInput(
                        "--view needs --rgb OUT.png, --depth OUT.png or both".into(),
                    ));
                }
                first_person(&loaded, &config, pose, rgb.as_deref(), depth.as_deref())?;
            }
            let summary = summarise(&loaded, &grid);
            if json {
                output::json(&summary)
            } else {
                output::stdout(&table(&summary))
            }
        }
    }
}

/// Renders the view from `pose` and writes the images asked for.
fn first_person(
    scene: &Scene,
    config: &Config,
    [x, y, yaw]: [f64; 3],
    rgb: Option<&Path>,
    depth: Option<&Path>,
) -> Result<(), CliError> {
    let mut renderer = sensor::open(scene, config)?;
    let camera = renderer.camera().clone();
    let (mut colour, mut metres) = (vec![0u8; camera.pixels() * 3], vec![0f32; camera.pixels()]);
    let view = camera.view(scene.floor_z, x, y, yaw);
    renderer.render(&view, &mut Frame::new(&camera, &mut colour, &mut metres)?)?;
    if let Some(path) = rgb {
        image::save_rgb(path, camera.width, camera.height, &colour)?;
    }
    if let Some(path) = depth {
        image::save_depth_mm(path, camera.width, camera.height, &metres)?;
    }
    Ok(())
}

/// Reads any scene source by its extension.
pub(super) fn import(path: &Path) -> Result<Scene, CliError> {
    Ok(robovln_sim::scene::load(path)?)
}

/// The scene's navigability grid for the configured robot; a scene without navigable floor is
/// bad input, reported against `origin` (the file, or what made the scene).
pub(super) fn navigability(
    scene: &Scene,
    config: &Config,
    origin: &dyn std::fmt::Display,
) -> Result<NavGrid, CliError> {
    let spec = RobotSpec::from_config(config);
    spec.nav_grid(scene, config.scene.nav_cell_m)
        .map_err(|e| match e {
            SimError::NoNavigableFloor { radius_m, .. } => CliError::BadInput(format!(
                "{origin}: no navigable floor: nowhere is the floor free for a robot of radius \
             {radius_m} m (robot.radius_m)"
            )),
            other => other.into(),
        })
}

/// `scene catalog`: the catalog under `dir`, else the fetched one.
fn catalog(dir: Option<PathBuf>, json: bool, source: ConfigSource) -> Result<(), CliError> {
    let config = source.load(Vec::new())?;
    let root = dir.unwrap_or_else(|| super::assets_cmd::sweethome3d_dir(&config.run.assets_dir));
    let threads = super::dataset_cmd::worker_threads(&config);
    super::scene_catalog_cmd::run(&root, threads, json)
}

fn round(v: f64, digits: i32) -> f64 {
    let k = 10f64.powi(digits);
    (v * k).round() / k
}

fn summarise(scene: &Scene, grid: &NavGrid) -> serde_json::Value {
    let rooms: Vec<_> = scene
        .rooms
        .iter()
        .map(|r| json!({"name": r.name, "category": r.category, "area_m2": round(r.area(), 2)}))
        .collect();
    let objects: Vec<_> = scene
        .objects
        .iter()
        .map(|o| {
            let room = o
                .room
                .and_then(|i| scene.rooms.get(i))
                .map(|r| r.name.clone());
            json!({"category": o.category, "colour": o.colour, "room": room})
        })
        .collect();
    let spawn = nav::spawn(scene, grid).map(|(p, yaw)| json!([round(p.x, 3), round(p.y, 3), yaw]));
    json!({
        "name": scene.name,
        "rooms": rooms,
        "objects": objects,
        "doors": scene.doors.len(),
        "triangles": scene.mesh.triangles.len(),
        "textures": scene.mesh.textures.len(),
        "textured_area_share": round(scene.mesh.textured_area_share(), 3),
        "navigable_area_m2": round(grid.navigable_area_m2(), 2),
        "spawn": spawn,
        "notes": scene.notes,
    })
}

fn table(s: &serde_json::Value) -> String {
    let mut out = String::new();
    let _ = writeln!(
        out,
        "scene              {}",
        s["name"].as_str().unwrap_or("")
    );
    let _ = writeln!(out, "triangles          {}", s["triangles"]);
    let _ = writeln!(
        out,
        "textures           {} (on {}% of the surface)",
        s["textures"],
        s["textured_area_share"].as_f64().unwrap_or(0.0) * 100.0
    );
    let _ = writeln!(out, "navigable area     {} m²", s["navigable_area_m2"]);
    let _ = writeln!(out, "spawn [x, y, yaw]  {}", s["spawn"]);
    let _ = writeln!(out, "doors              {}", s["doors"]);
    let rooms = s["rooms"].as_array().map_or(&[][..], Vec::as_slice);
    let _ = writeln!(out, "rooms              {}", rooms.len());
    for r in rooms {
        let _ = writeln!(
            out,
            "  {:<18} {:<14} {:>7} m²",
            r["name"].as_str().unwrap_or(""),
            r["category"].as_str().unwrap_or(""),
            r["area_m2"]
        );
    }
    let objects = s["objects"].as_array().map_or(&[][..], Vec::as_slice);
    let _ = writeln!(out, "objects            {}", objects.len());
    for o in objects {
        let _ = writeln!(
            out,
            "  {:<18} {:<8} in {}",
            o["category"].as_str().unwrap_or(""),
            o["colour"].as_str().unwrap_or(""),
            o["room"].as_str().unwrap_or("-")
        );
    }
    for note in s["notes"].as_array().map_or(&[][..], Vec::as_slice) {
        let _ = writeln!(out, "note               {}", note.as_str().unwrap_or(""));
    }
    out
}

//! `bench render`'s report: every renderer and size per scene, the parity, the Habitat ratio.

use std::fmt::Write as _;

use serde_json::json;

use super::r2;
use crate::bench::render::{HABITAT_SIM_FPS_128, SceneRender, TEXTURE_COST_SIZE};

pub(super) fn render_json(
    measured: &[(String, SceneRender)],
    notes: &[String],
) -> serde_json::Value {
    let scenes: Vec<_> = measured
        .iter()
        .map(|(name, m)| {
            json!({
                "scene": name,
                "triangles": m.triangles,
                "renderers": m.rows.iter().map(|r| json!({
                    "backend": r.backend,
                    "device": r.device,
                    "threads": r.threads,
                    "size": r.size,
                    "fps": r2(r.fps),
                    "frame": r.frame.to_json(),
                    "vs_habitat_sim_128": (r.size == 128).then(|| r2(r.fps / HABITAT_SIM_FPS_128)),
                })).collect::<Vec<_>>(),
                "texture_cost": m.texture_cost.iter().map(|c| json!({
                    "renderer": c.renderer,
                    "size": TEXTURE_COST_SIZE,
                    "textured_p50_us": r2(c.textured_us),
                    "untextured_p50_us": r2(c.untextured_us),
                    "ratio": r2(c.ratio()),
                })).collect::<Vec<_>>(),
                "parity": m.parity.map(|p| json!({
                    "size": p.size,
                    "depth_within_1cm": (p.depth_within_1cm * 1e5).round() / 1e5,
                    "colour_identical": (p.colour_identical * 1e5).round() / 1e5,
                })),
            })
        })
        .collect();
    json!({
        "scenes": scenes,
        "habitat_sim_fps_128": HABITAT_SIM_FPS_128,
        "habitat_sim_device": "GPU (published figure)",
        "notes": notes,
    })
}

pub(super) fn render_table(measured: &[(String, SceneRender)], notes: &[String]) -> String {
    let mut s = String::new();
    let mut devices: Vec<String> = Vec::new();
    let _ = writeln!(
        s,
        "{:<32} {:>7} {:<8} {:>4} {:>10} {:>10} {:>10} {:>9}",
        "scene", "tris", "renderer", "size", "frames/s", "p50 ms", "p99 ms", "vs Habitat"
    );
    for (name, m) in measured {
        for r in &m.rows {
            let label = match r.threads {
                Some(t) => format!("cpu×{t}"),
                None => r.backend.to_string(),
            };
            if !devices.contains(&r.device) {
                devices.push(r.device.clone());
            }
            let habitat = if r.size == 128 {
                format!("{:.2}×", r.fps / HABITAT_SIM_FPS_128)
            } else {
                String::new()
            };
            let _ = writeln!(
                s,
                "{:<32} {:>7} {:<8} {:>4} {:>10.1} {:>10.3} {:>10.3} {:>9}",
                name,
                m.triangles,
                label,
                r.size,
                r.fps,
                r.frame.p50 / 1e3,
                r.frame.p99 / 1e3,
                habitat
            );
        }
        if let Some(p) = m.parity {
            let _ = writeln!(
                s,
                "{:<32} parity at {}²: depth within 1 cm on {:.2}% of pixels, colour identical on {:.2}%",
                name,
                p.size,
                p.depth_within_1cm * 100.0,
                p.colour_identical * 100.0
            );
        }
    }
    for (name, m) in measured {
        for c in &m.texture_cost {
            let _ = writeln!(
                s,
                "{:<32} textures at {TEXTURE_COST_SIZE}² on {}: p50 {:.3} ms against {:.3} ms untextured, {:.2}×",
                name,
                c.renderer,
                c.textured_us / 1e3,
                c.untextured_us / 1e3,
                c.ratio()
            );
        }
    }
    let _ = writeln!(s, "\ndevices:");
    for d in devices {
        let _ = writeln!(s, "  {d}");
    }
    let _ = writeln!(
        s,
        "'vs Habitat' is frames/s over Habitat-Sim's published {HABITAT_SIM_FPS_128} RGB-D frames/s at 128² on a GPU."
    );
    for n in notes {
        let _ = writeln!(s, "note: {n}");
    }
    s
}

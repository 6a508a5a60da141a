//! `bench sim`'s report: one row per scene, as a table or JSON.

use std::fmt::Write as _;

use serde_json::json;

use super::ratio;
use crate::bench::sim::{self, SimReport};
use crate::cli::{CliError, scene_cmd};

pub(super) fn measure_one(
    name: String,
    scene: &robovln_sim::Scene,
    config: &robovln_config::Config,
    steps: u64,
) -> Result<(String, SimReport), CliError> {
    tracing::info!(scene = %name, triangles = scene.mesh.triangles.len(), "measuring");
    // Refuses a scene the robot cannot drive in, naming it, before timing anything.
    scene_cmd::navigability(scene, config, &name)?;
    let report = sim::measure(scene, config, usize::try_from(steps).unwrap_or(usize::MAX))?;
    if report.collision_disagreements > 0 {
        return Err(CliError::Runtime(format!(
            "{name}: the broad phase disagreed with the exact collision test {} times",
            report.collision_disagreements
        )));
    }
    Ok((name, report))
}

pub(super) fn row_json(name: &str, r: &SimReport) -> serde_json::Value {
    json!({
        "scene": name,
        "triangles": r.triangles,
        "navgrid_build_ms": (r.navgrid_ms * 100.0).round() / 100.0,
        "step": r.step.to_json(),
        "oracle": r.oracle.to_json(),
        "physics": r.physics.to_json(),
        "physics_in_contact": r.physics_in_contact.map(|p| p.to_json()),
        "contact_share": (r.contact_share() * 1e4).round() / 1e4,
        "collision_query": r.collision.to_json(),
        "collision_query_exact_only": r.collision_exact.to_json(),
        "broad_phase_speedup_p50": (ratio(r.collision_exact.p50, r.collision.p50) * 100.0).round() / 100.0,
        "goals_reached": r.goals_reached,
        "goals_attempted": r.goals_attempted,
    })
}

pub(super) fn table(rows: &[(String, SimReport)], notes: &[String]) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "{:<32} {:>7} {:>9} {:>9} {:>9} {:>10} {:>8} {:>11} {:>9} {:>8}",
        "scene",
        "tris",
        "step p50",
        "step p99",
        "step max",
        "contact",
        "in-cont",
        "collide p50",
        "vs exact",
        "navgrid"
    );
    let _ = writeln!(
        s,
        "{:<32} {:>7} {:>9} {:>9} {:>9} {:>10} {:>8} {:>11} {:>9} {:>8}",
        "", "", "µs", "µs", "µs", "of steps", "p99 µs", "µs", "speedup", "ms"
    );
    for (name, r) in rows {
        let _ = writeln!(
            s,
            "{:<32} {:>7} {:>9.2} {:>9.2} {:>9.1} {:>9.2}% {:>8} {:>11.3} {:>8.1}× {:>8.1}",
            name,
            r.triangles,
            r.step.p50,
            r.step.p99,
            r.step.max,
            100.0 * r.contact_share(),
            r.physics_in_contact
                .map_or("-".to_string(), |p| format!("{:.1}", p.p99)),
            r.collision.p50,
            ratio(r.collision_exact.p50, r.collision.p50),
            r.navgrid_ms,
        );
    }
    let _ = writeln!(
        s,
        "\nOne core, one step = oracle query + dynamics + collision while following the oracle \
         between {GOALS} goals; 'in-cont' is physics on steps that touched an obstacle; 'vs exact' is \
         the collision query's p50 with the broad phase against the exact mesh test alone.",
        GOALS = sim::GOALS
    );
    for n in notes {
        let _ = writeln!(s, "note: {n}");
    }
    s
}

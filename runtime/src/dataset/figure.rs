//! `stats.png`, in the style of the paper's comparison with R2R and VLN-CE: the distribution of
//! the oracle's high-level actions per split, and the distribution of expert trajectory lengths
//! with the means of R2R, VLN-CE and Robo-VLN marked.

use std::path::Path;

use robovln_sim::map::draw_text;
use tiny_skia::{Color, PathBuilder, Pixmap, StrokeDash};

use crate::plot::{fill, line, stroke};

use super::DatasetError;
use super::stats::{ACTIONS, BuildStats, SplitTally};

const WIDTH: u32 = 1400;
const HEIGHT: u32 = 560;
/// Split colours, in split order.
const SERIES: [[u8; 3]; 4] = [[52, 101, 164], [115, 210, 22], [245, 121, 0], [204, 0, 0]];
const INK: [u8; 3] = [40, 40, 40];
const GRID: [u8; 3] = [220, 220, 220];
/// Mean trajectory lengths from the paper [steps]: R2R, VLN-CE, Robo-VLN.
const REFERENCE_MEANS: [(&str, f64); 3] = [
    ("R2R 5", 5.0),
    ("VLN-CE 55.8", 55.8),
    ("Robo-VLN 326", 326.0),
];
/// Histogram bins of trajectory length [steps].
const BIN_STEPS: u32 = 50;
const MAX_STEPS: u32 = 1000;

/// One panel's plotting area [px].
#[derive(Debug, Clone, Copy)]
struct Area {
    x: f32,
    y: f32,
    w: f32,
    h: f32,
}

/// Draws the figure of `stats` to `path`.
pub fn save(stats: &BuildStats, path: &Path) -> Result<(), DatasetError> {
    let mut pm = Pixmap::new(WIDTH, HEIGHT)
        .ok_or_else(|| DatasetError::Runtime("cannot allocate the figure".into()))?;
    pm.fill(Color::WHITE);
    let splits: Vec<(usize, &str, &SplitTally)> = stats
        .each()
        .into_iter()
        .enumerate()
        .filter(|(_, (_, t))| t.kept > 0)
        .map(|(i, (s, t))| (i, s.name(), t))
        .collect();

    // Left: oracle action shares, one bar per split in each action's group.
    let left = Area {
        x: 80.0,
        y: 70.0,
        w: 520.0,
        h: 400.0,
    };
    draw_text(&mut pm, left.x, 20.0, "Oracle high-level actions", INK, 2.0);
    axes(&mut pm, left, 1.0, "share", |v| {
        format!("{:.0}%", v * 100.0)
    });
    let group = left.w / ACTIONS.len() as f32;
    let bar = (group * 0.8) / splits.len().max(1) as f32;
    for (a, action) in ACTIONS.iter().enumerate() {
        let gx = left.x + group * a as f32 + group * 0.1;
        for (k, &(i, _, t)) in splits.iter().enumerate() {
            let share = t.oracle_action_shares[a] as f32;
            let h = share * left.h;
            fill(
                &mut pm,
                gx + bar * k as f32,
                left.y + left.h - h,
                bar - 2.0,
                h,
                SERIES[i % 4],
            );
        }
        let label_x = gx + group * 0.4 - action.len() as f32 * 6.0;
        draw_text(&mut pm, label_x, left.y + left.h + 10.0, action, INK, 1.5);
    }

    // Right: trajectory lengths as a share of each split's episodes per bin.
    let right = Area {
        x: 760.0,
        y: 70.0,
        w: 600.0,
        h: 400.0,
    };
    draw_text(
        &mut pm,
        right.x,
        20.0,
        "Expert trajectory length (steps)",
        INK,
        2.0,
    );
    let bins = (MAX_STEPS / BIN_STEPS) as usize;
    let histograms: Vec<Vec<f64>> = splits
        .iter()
        .map(|(_, _, t)| {
            let mut h = vec![0.0; bins];
            for &s in &t.expert_steps_per_episode {
                h[((s / BIN_STEPS) as usize).min(bins - 1)] += 1.0;
            }
            let n = t.expert_steps_per_episode.len().max(1) as f64;
            h.iter().map(|c| c / n).collect()
        })
        .collect();
    let top = histograms
        .iter()
        .flatten()
        .fold(0.0f64, |m, &v| m.max(v))
        .max(0.05);
    let top = (top * 10.0).ceil() / 10.0;
    axes(&mut pm, right, top, "episodes", |v| {
        format!("{:.0}%", v * 100.0)
    });
    let x_of = |steps: f64| right.x + (steps / f64::from(MAX_STEPS)) as f32 * right.w;
    for (k, h) in histograms.iter().enumerate() {
        let mut path = PathBuilder::new();
        for (b, &v) in h.iter().enumerate() {
            let x = x_of((b as f64 + 0.5) * f64::from(BIN_STEPS));
            let y = right.y + right.h - (v / top) as f32 * right.h;
            if b == 0 {
                path.move_to(x, y);
            } else {
                path.line_to(x, y);
            }
        }
        if let Some(p) = path.finish() {
            stroke(&mut pm, &p, SERIES[splits[k].0 % 4], 3.0, None);
        }
    }
    for (n, (label, mean)) in REFERENCE_MEANS.iter().enumerate() {
        let x = x_of(*mean);
        if let Some(p) = line(x, right.y, x, right.y + right.h) {
            stroke(&mut pm, &p, INK, 1.5, StrokeDash::new(vec![6.0, 4.0], 0.0));
        }
        draw_text(
            &mut pm,
            x + 4.0,
            right.y + 6.0 + 16.0 * n as f32,
            label,
            INK,
            1.5,
        );
    }
    for s in (0..=MAX_STEPS).step_by(200) {
        let label = s.to_string();
        draw_text(
            &mut pm,
            x_of(f64::from(s)) - label.len() as f32 * 6.0,
            right.y + right.h + 10.0,
            &label,
            INK,
            1.5,
        );
    }

    // Legend: the splits with their size and mean length.
    let mut x = 80.0;
    for &(i, name, t) in &splits {
        fill(&mut pm, x, HEIGHT as f32 - 40.0, 24.0, 16.0, SERIES[i % 4]);
        let label = format!("{name} n={} mean {:.0}", t.kept, t.expert_steps_mean);
        draw_text(&mut pm, x + 32.0, HEIGHT as f32 - 38.0, &label, INK, 1.5);
        x += 32.0 + label.len() as f32 * 12.0 + 40.0;
    }

    crate::plot::save_png(&pm, path).map_err(DatasetError::Runtime)
}

/// The frame of a panel with five horizontal grid lines up to `top`.
fn axes(pm: &mut Pixmap, a: Area, top: f64, unit: &str, label: impl Fn(f64) -> String) {
    for k in 0..=5 {
        let v = top * f64::from(k) / 5.0;
        let y = a.y + a.h - a.h * k as f32 / 5.0;
        if let Some(p) = line(a.x, y, a.x + a.w, y) {
            stroke(pm, &p, if k == 0 { INK } else { GRID }, 1.0, None);
        }
        let text = label(v);
        draw_text(
            pm,
            a.x - 12.0 - text.len() as f32 * 12.0,
            y - 6.0,
            &text,
            INK,
            1.5,
        );
    }
    if let Some(p) = line(a.x, a.y, a.x, a.y + a.h) {
        stroke(pm, &p, INK, 1.0, None);
    }
    draw_text(pm, a.x - 60.0, a.y - 24.0, unit, INK, 1.5);
}

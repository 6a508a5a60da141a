//! The picture of `robovln scene stats`: one panel per figure, each set's quartiles as a box
//! with its median marked, on a shared axis from zero.

use std::path::Path;

use robovln_sim::map::draw_text;
use tiny_skia::{Color, Pixmap};

use crate::plot::{fill, line, save_png, stroke};

use super::DatasetError;
use super::world_stats::{FIGURES, SetStats};

const PANEL_W: f32 = 420.0;
const PANEL_H: f32 = 150.0;
const COLUMNS: usize = 2;
const MARGIN: f32 = 30.0;
const LABEL_W: f32 = 110.0;
/// Set colours, in set order.
const SERIES: [[u8; 3]; 2] = [[52, 101, 164], [245, 121, 0]];
const INK: [u8; 3] = [40, 40, 40];
const GRID: [u8; 3] = [220, 220, 220];

/// Draws `sets` side by side, figure by figure, to `path`.
pub fn save(sets: &[SetStats], path: &Path) -> Result<(), DatasetError> {
    let rows = FIGURES.len().div_ceil(COLUMNS);
    let width = (MARGIN + COLUMNS as f32 * (PANEL_W + MARGIN)) as u32;
    let height = (70.0 + rows as f32 * (PANEL_H + MARGIN)) as u32;
    let mut pm = Pixmap::new(width, height)
        .ok_or_else(|| DatasetError::Runtime("cannot allocate the figure".into()))?;
    pm.fill(Color::WHITE);
    draw_text(&mut pm, MARGIN, 14.0, "Scenes compared", INK, 2.0);
    let mut x = MARGIN + 260.0;
    for (k, set) in sets.iter().enumerate() {
        let rgb = SERIES[k % SERIES.len()];
        fill(&mut pm, x, 18.0, 14.0, 10.0, rgb);
        let label = format!("{} ({} scenes)", set.name, set.scenes);
        draw_text(&mut pm, x + 20.0, 16.0, &label, INK, 1.5);
        x += 40.0 + 12.5 * label.len() as f32;
    }
    for (i, (name, unit)) in FIGURES.iter().enumerate() {
        let px = MARGIN + (i % COLUMNS) as f32 * (PANEL_W + MARGIN);
        let py = 60.0 + (i / COLUMNS) as f32 * (PANEL_H + MARGIN);
        panel(&mut pm, px, py, i, name, unit, sets);
    }
    save_png(&pm, path).map_err(DatasetError::Runtime)
}

/// One figure's panel at (`px`, `py`): a title, an axis from zero to the largest third
/// quartile, and a box per set.
fn panel(pm: &mut Pixmap, px: f32, py: f32, i: usize, name: &str, unit: &str, sets: &[SetStats]) {
    let title = if unit.is_empty() {
        name.to_owned()
    } else {
        format!("{name} [{unit}]")
    };
    draw_text(pm, px, py, &title, INK, 1.5);
    let top = sets
        .iter()
        .map(|s| s.figures[i].p75.max(s.figures[i].median))
        .fold(0.0, f64::max);
    let top = if top > 0.0 { top * 1.15 } else { 1.0 };
    let (ax, aw) = (px + LABEL_W, PANEL_W - LABEL_W - 10.0);
    let at = |v: f64| ax + (v / top) as f32 * aw;
    let (ay, ah) = (py + 24.0, PANEL_H - 50.0);
    for t in 0..=4 {
        let v = top * f64::from(t) / 4.0;
        if let Some(l) = line(at(v), ay, at(v), ay + ah) {
            stroke(pm, &l, GRID, 1.0, None);
        }
        draw_text(pm, at(v) - 12.0, ay + ah + 6.0, &short(v), INK, 1.0);
    }
    let row_h = ah / sets.len().max(1) as f32;
    for (k, set) in sets.iter().enumerate() {
        let s = set.figures[i];
        let rgb = SERIES[k % SERIES.len()];
        let y = ay + k as f32 * row_h + row_h * 0.2;
        let h = row_h * 0.6;
        draw_text(pm, px, y + h / 2.0 - 4.0, &set.name, INK, 1.0);
        fill(pm, at(s.p25), y, at(s.p75) - at(s.p25), h, rgb);
        if let Some(l) = line(at(s.median), y - 3.0, at(s.median), y + h + 3.0) {
            stroke(pm, &l, INK, 2.5, None);
        }
        draw_text(
            pm,
            at(s.p75) + 6.0,
            y + h / 2.0 - 4.0,
            &short(s.median),
            INK,
            1.0,
        );
    }
}

/// A value in three significant figures or so.
fn short(v: f64) -> String {
    if v == 0.0 {
        "0".into()
    } else if v.abs() >= 10_000.0 {
        format!("{:.0}k", v / 1000.0)
    } else if v.abs() >= 100.0 {
        format!("{v:.0}")
    } else if v.abs() >= 1.0 {
        format!("{v:.1}")
    } else {
        format!("{v:.2}")
    }
}

//! `latency.png`: per stage of the control loop, its p50, p90, p99, p99.9 and max on a log
//! scale, with the stage's warn and fail budgets marked.

use std::path::Path;

use robovln_sim::map::draw_text;
use serde_json::Value;
use tiny_skia::{Color, Pixmap, StrokeDash};

use crate::plot::{fill, line, save_png, stroke};
use crate::roles::control::STAGES;

const WIDTH: u32 = 1100;
const ROW: f32 = 70.0;
const LEFT: f32 = 170.0;
const PLOT_W: f32 = 860.0;
const TOP: f32 = 70.0;
const INK: [u8; 3] = [40, 40, 40];
/// The x axis: 0.1 µs to 100 ms.
const DECADES: (i32, i32) = (-1, 5);
const MARKS: [(&str, &str, [u8; 3]); 5] = [
    ("p50_us", "p50", [52, 101, 164]),
    ("p90_us", "p90", [115, 210, 22]),
    ("p99_us", "p99", [245, 121, 0]),
    ("p999_us", "p99.9", [204, 0, 0]),
    ("max_us", "max", [92, 53, 102]),
];

fn x_of(us: f64) -> f32 {
    let (lo, hi) = DECADES;
    let v = us.max(10f64.powi(lo)).log10();
    LEFT + ((v - f64::from(lo)) / f64::from(hi - lo)) as f32 * PLOT_W
}

/// Draws the figure from `latency_us` (stage → summary) and `budgets` (stage → warn/fail µs).
pub fn save(latency: &Value, budgets: &Value, path: &Path) -> Result<(), String> {
    let height = (TOP + ROW * STAGES.len() as f32 + 90.0) as u32;
    let mut pm = Pixmap::new(WIDTH, height).ok_or("cannot allocate the figure")?;
    pm.fill(Color::WHITE);
    draw_text(
        &mut pm,
        LEFT,
        20.0,
        "Control-loop latency per stage (us, log scale)",
        INK,
        2.0,
    );
    let bottom = TOP + ROW * STAGES.len() as f32;
    for d in DECADES.0..=DECADES.1 {
        let x = x_of(10f64.powi(d));
        if let Some(p) = line(x, TOP - 10.0, x, bottom) {
            stroke(&mut pm, &p, [225, 225, 225], 1.0, None);
        }
        let label = if d < 0 {
            "0.1".to_owned()
        } else {
            format!("{}", 10u64.pow(d as u32))
        };
        draw_text(
            &mut pm,
            x - label.len() as f32 * 6.0,
            bottom + 8.0,
            &label,
            INK,
            1.5,
        );
    }
    for (i, stage) in STAGES.iter().enumerate() {
        let y = TOP + ROW * i as f32 + ROW / 2.0;
        draw_text(&mut pm, 10.0, y - 6.0, stage, INK, 1.5);
        let h = &latency[*stage];
        if let (Some(p50), Some(max)) = (h["p50_us"].as_f64(), h["max_us"].as_f64())
            && h["count"].as_u64() != Some(0)
        {
            fill(
                &mut pm,
                x_of(p50),
                y - 2.0,
                x_of(max) - x_of(p50),
                4.0,
                [180, 180, 180],
            );
        }
        for (key, _, rgb) in MARKS {
            if let Some(v) = h[key].as_f64() {
                fill(&mut pm, x_of(v) - 3.0, y - 14.0, 6.0, 28.0, rgb);
            }
        }
        for (key, rgb) in [("warn_us", [245, 121, 0]), ("fail_us", [204, 0, 0])] {
            if let Some(v) = budgets[*stage][key].as_f64().filter(|v| *v > 0.0) {
                let x = x_of(v);
                if let Some(p) = line(x, y - 24.0, x, y + 24.0) {
                    stroke(&mut pm, &p, rgb, 2.0, StrokeDash::new(vec![4.0, 3.0], 0.0));
                }
            }
        }
    }
    let mut x = LEFT;
    for (_, name, rgb) in MARKS {
        fill(&mut pm, x, height as f32 - 40.0, 14.0, 14.0, rgb);
        draw_text(&mut pm, x + 20.0, height as f32 - 38.0, name, INK, 1.5);
        x += 40.0 + name.len() as f32 * 12.0;
    }
    draw_text(
        &mut pm,
        x + 20.0,
        height as f32 - 38.0,
        "dashed: warn / fail budget",
        INK,
        1.5,
    );
    save_png(&pm, path)
}

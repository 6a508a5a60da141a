//! `loss.png`: the train and val_seen losses per epoch, with the best epoch marked.

use std::path::Path;

use robovln_sim::map::draw_text;
use tiny_skia::{Color, Pixmap, StrokeDash};

use super::TrainLog;
use crate::plot::{fill, line, save_png, stroke};

const W: f32 = 800.0;
const H: f32 = 480.0;
const LEFT: f32 = 80.0;
const RIGHT: f32 = 30.0;
const TOP: f32 = 60.0;
const BOTTOM: f32 = 60.0;
const INK: [u8; 3] = [40, 40, 40];
const TRAIN: [u8; 3] = [40, 120, 220];
const VAL: [u8; 3] = [220, 90, 40];

/// Draws the curve of `log` into `path`.
pub fn draw(log: &TrainLog, path: &Path) -> Result<(), String> {
    let mut pm = Pixmap::new(W as u32, H as u32).ok_or("cannot allocate the figure")?;
    pm.fill(Color::WHITE);
    draw_text(
        &mut pm,
        LEFT,
        20.0,
        &format!("{} ({}): loss per epoch", log.agent, log.stage),
        INK,
        1.5,
    );
    let values: Vec<f64> = log
        .epochs
        .iter()
        .flat_map(|e| [e.train_loss, e.val_seen_loss])
        .filter(|v| v.is_finite())
        .collect();
    let top = values.iter().copied().fold(f64::MIN, f64::max).max(1e-9);
    let n = log.epochs.len().max(2) as f32 - 1.0;
    let (pw, ph) = (W - LEFT - RIGHT, H - TOP - BOTTOM);
    let x_of = |i: usize| LEFT + pw * i as f32 / n;
    let y_of = |v: f64| TOP + ph * (1.0 - (v / top) as f32);
    if let Some(p) = line(LEFT, TOP, LEFT, TOP + ph) {
        stroke(&mut pm, &p, INK, 1.0, None);
    }
    if let Some(p) = line(LEFT, TOP + ph, LEFT + pw, TOP + ph) {
        stroke(&mut pm, &p, INK, 1.0, None);
    }
    draw_text(&mut pm, 10.0, TOP - 4.0, &format!("{top:.3}"), INK, 1.0);
    draw_text(&mut pm, 10.0, TOP + ph - 4.0, "0", INK, 1.0);
    draw_text(&mut pm, LEFT + pw / 2.0 - 20.0, H - 24.0, "epoch", INK, 1.0);
    for i in 0..log.epochs.len() {
        let label = (i + 1).to_string();
        draw_text(&mut pm, x_of(i) - 4.0, TOP + ph + 10.0, &label, INK, 1.0);
    }
    for (colour, pick) in [
        (
            TRAIN,
            (|e: &super::EpochLog| e.train_loss) as fn(&super::EpochLog) -> f64,
        ),
        (VAL, |e| e.val_seen_loss),
    ] {
        for (i, pair) in log.epochs.windows(2).enumerate() {
            if let Some(p) = line(
                x_of(i),
                y_of(pick(&pair[0])),
                x_of(i + 1),
                y_of(pick(&pair[1])),
            ) {
                stroke(&mut pm, &p, colour, 2.0, None);
            }
        }
        for (i, e) in log.epochs.iter().enumerate() {
            fill(
                &mut pm,
                x_of(i) - 3.0,
                y_of(pick(e)) - 3.0,
                6.0,
                6.0,
                colour,
            );
        }
    }
    if let Some(best) = log.best_epoch {
        let x = x_of(best as usize - 1);
        if let Some(p) = line(x, TOP, x, TOP + ph) {
            let dash = StrokeDash::new(vec![6.0, 4.0], 0.0);
            stroke(&mut pm, &p, [120, 120, 120], 1.0, dash);
        }
    }
    // The legend sits under the title, which a long stage name stretches across the top.
    fill(&mut pm, LEFT, 38.0, 12.0, 12.0, TRAIN);
    draw_text(&mut pm, LEFT + 18.0, 40.0, "train", INK, 1.0);
    fill(&mut pm, LEFT + 90.0, 38.0, 12.0, 12.0, VAL);
    draw_text(&mut pm, LEFT + 108.0, 40.0, "val_seen", INK, 1.0);
    if log.best_epoch.is_some() {
        draw_text(
            &mut pm,
            LEFT + 200.0,
            40.0,
            "- - best epoch",
            [120, 120, 120],
            1.0,
        );
    }
    save_png(&pm, path)
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]

    use super::*;

    fn log() -> TrainLog {
        let epoch = |k: u32, train: f64, val: f64| super::super::EpochLog {
            epoch: k,
            train_loss: train,
            val_seen_loss: val,
            val_seen_parts: Default::default(),
            steps: 100,
            steps_per_second: 10.0,
            final_learning_rate: None,
            recipe: Default::default(),
        };
        TrainLog {
            agent: "hcm".into(),
            stage: "encoders, high level and low level".into(),
            dataset_sha256: String::new(),
            demos_renderers: Vec::new(),
            seed: 0,
            epochs: vec![epoch(1, 1.6, 1.4), epoch(2, 1.3, 1.3), epoch(3, 1.2, 1.25)],
            best_epoch: Some(3),
            best_val_seen_loss: Some(1.25),
            stopped: "max_epochs".into(),
            init: None,
            trainable: Vec::new(),
        }
    }

    /// Pixels of `rgb` in rows `rows` of `pm`.
    fn count(pm: &Pixmap, rows: std::ops::Range<u32>, rgb: [u8; 3]) -> usize {
        rows.flat_map(|y| (0..pm.width()).map(move |x| (x, y)))
            .filter(|&(x, y)| {
                let p = pm.pixel(x, y).unwrap();
                [p.red(), p.green(), p.blue()] == rgb
            })
            .count()
    }

    #[test]
    fn the_legend_keeps_clear_of_the_title_and_both_curves_are_drawn() {
        let dir = tempfile::tempdir().unwrap();
        let file = dir.path().join("loss.png");
        draw(&log(), &file).unwrap();
        let pm = Pixmap::load_png(&file).unwrap();
        assert_eq!((pm.width(), pm.height()), (W as u32, H as u32));
        // The title's band holds ink and no legend swatch.
        assert!(count(&pm, 10..32, INK) > 0);
        assert_eq!(count(&pm, 10..32, TRAIN) + count(&pm, 10..32, VAL), 0);
        // Both swatches sit under it, and both curves lie in the plot.
        for colour in [TRAIN, VAL] {
            assert!(count(&pm, 36..52, colour) >= 100, "{colour:?}");
            assert!(count(&pm, TOP as u32..(H - BOTTOM) as u32, colour) > 100);
        }
    }
}

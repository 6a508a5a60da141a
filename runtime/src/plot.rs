//! Drawing helpers the project's PNG figures share (pixel coordinates, tiny-skia), beside the
//! bitmap text of `robovln_sim::map::draw_text`.

use std::path::Path;

use tiny_skia::{Paint, PathBuilder, Pixmap, Rect, Stroke, StrokeDash, Transform};

/// An opaque paint.
pub fn paint(rgb: [u8; 3]) -> Paint<'static> {
    let mut p = Paint::default();
    p.set_color_rgba8(rgb[0], rgb[1], rgb[2], 255);
    p
}

/// Fills a rectangle, at least a pixel wide.
pub fn fill(pm: &mut Pixmap, x: f32, y: f32, w: f32, h: f32, rgb: [u8; 3]) {
    if let Some(r) = Rect::from_xywh(x, y, w.max(1.0), h.max(0.5)) {
        pm.fill_rect(r, &paint(rgb), Transform::identity(), None);
    }
}

/// A straight segment.
pub fn line(x0: f32, y0: f32, x1: f32, y1: f32) -> Option<tiny_skia::Path> {
    let mut b = PathBuilder::new();
    b.move_to(x0, y0);
    b.line_to(x1, y1);
    b.finish()
}

/// Strokes a path `width` pixels wide, dashed when `dash` is given.
pub fn stroke(
    pm: &mut Pixmap,
    p: &tiny_skia::Path,
    rgb: [u8; 3],
    width: f32,
    dash: Option<StrokeDash>,
) {
    let s = Stroke {
        width,
        dash,
        ..Stroke::default()
    };
    pm.stroke_path(p, &paint(rgb), &s, Transform::identity(), None);
}

/// Encodes a pixmap as PNG into `path`.
pub fn save_png(pm: &Pixmap, path: &Path) -> Result<(), String> {
    let png = pm
        .encode_png()
        .map_err(|e| format!("cannot encode {}: {e}", path.display()))?;
    std::fs::write(path, png).map_err(|e| format!("{}: cannot write: {e}", path.display()))
}

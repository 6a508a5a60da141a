//! Top-down maps as PNG: the navigable area, walls, furniture coloured by category, room names,
//! and on top whatever a caller draws (paths, goals).

use std::path::Path;

use nalgebra::Point2;
use tiny_skia::{Color, FillRule, Paint, PathBuilder, Pixmap, Rect, Stroke, Transform};

use crate::nav::NavGrid;
use crate::scene::STRUCTURE_ID;
use crate::{Scene, SimError};

/// Border around the plan [px].
const MARGIN_PX: f64 = 12.0;
/// Scale of the 8×8 font.
const TEXT_SCALE: f32 = 2.0;

/// A top-down picture of a scene to draw on.
#[derive(Debug)]
pub struct TopDownMap {
    pixmap: Pixmap,
    origin: Point2<f64>,
    px_per_m: f64,
    plan_height_px: f64,
}

impl TopDownMap {
    /// The map of a scene: navigable floor, and the walls and furniture that block the robot
    /// as the grid saw them, room names, and a legend of furniture categories.
    pub fn new(scene: &Scene, grid: &NavGrid) -> Self {
        let extent = Point2::new(
            grid.width as f64 * grid.cell,
            grid.height as f64 * grid.cell,
        );
        let px_per_m = (1200.0 / extent.x.max(extent.y)).clamp(10.0, 60.0);
        let plan_w = (extent.x * px_per_m + 2.0 * MARGIN_PX).ceil() as u32;
        let plan_h = (extent.y * px_per_m + 2.0 * MARGIN_PX).ceil() as u32;
        let categories = categories(scene);
        let legend_h = (categories.len() as u32 + 2) * 20 + 20;
        let longest = categories
            .iter()
            .map(|c| c.chars().count())
            .max()
            .unwrap_or(9)
            .max(9);
        let legend_w = 40 + longest as u32 * (8.0 * TEXT_SCALE) as u32;
        let mut pixmap = Pixmap::new(plan_w + legend_w, plan_h.max(legend_h))
            .unwrap_or_else(|| Pixmap::new(1, 1).expect("a 1×1 pixmap always exists"));
        pixmap.fill(Color::WHITE);
        let mut map = Self {
            pixmap,
            origin: grid.origin,
            px_per_m,
            plan_height_px: f64::from(plan_h),
        };

        let side = (grid.cell * px_per_m) as f32 + 0.5;
        let occupant = fill_enclosed(grid);
        for y in 0..grid.height {
            for x in 0..grid.width {
                let i = grid.index((x, y));
                let colour = match occupant[i] {
                    NavGrid::NO_OCCUPANT if grid.navigable[i] => [205, 235, 205],
                    NavGrid::NO_OCCUPANT => continue,
                    STRUCTURE_ID => [70, 70, 75],
                    id => scene
                        .objects
                        .get(id as usize - 1)
                        .map_or([150, 150, 150], |o| category_colour(&o.category)),
                };
                let corner = map.to_px(&Point2::new(
                    grid.origin.x + x as f64 * grid.cell,
                    grid.origin.y + (y + 1) as f64 * grid.cell,
                ));
                if let Some(r) = Rect::from_xywh(corner.0, corner.1, side, side) {
                    map.pixmap
                        .fill_rect(r, &paint(colour), Transform::identity(), None);
                }
            }
        }
        for room in &scene.rooms {
            let c = room.centroid();
            let (x, y) = map.to_px(&c);
            map.text_centred(x, y, &room.name, [20, 20, 20]);
        }
        let x0 = plan_w as f32 + 10.0;
        map.text(x0, 12.0, "furniture", [20, 20, 20]);
        for (k, category) in categories.iter().enumerate() {
            let y = 36.0 + k as f32 * 20.0;
            if let Some(r) = Rect::from_xywh(x0, y, 14.0, 14.0) {
                map.pixmap.fill_rect(
                    r,
                    &paint(category_colour(category)),
                    Transform::identity(),
                    None,
                );
            }
            map.text(x0 + 20.0, y, category, [20, 20, 20]);
        }
        map
    }

    fn to_px(&self, p: &Point2<f64>) -> (f32, f32) {
        let x = (p.x - self.origin.x) * self.px_per_m + MARGIN_PX;
        let y = self.plan_height_px - ((p.y - self.origin.y) * self.px_per_m + MARGIN_PX);
        (x as f32, y as f32)
    }

    fn path(&self, points: &[Point2<f64>], close: bool) -> Option<tiny_skia::Path> {
        let mut b = PathBuilder::new();
        for (i, p) in points.iter().enumerate() {
            let (x, y) = self.to_px(p);
            if i == 0 {
                b.move_to(x, y)
            } else {
                b.line_to(x, y)
            }
        }
        if close {
            b.close();
        }
        b.finish()
    }

    /// Fills a floor-plane polygon.
    pub fn fill_polygon(&mut self, points: &[Point2<f64>], rgb: [u8; 3]) {
        if let Some(path) = self.path(points, true) {
            self.pixmap.fill_path(
                &path,
                &paint(rgb),
                FillRule::Winding,
                Transform::identity(),
                None,
            );
        }
    }

    /// Draws a floor-plane polyline `width_px` wide.
    pub fn stroke(&mut self, points: &[Point2<f64>], rgb: [u8; 3], width_px: f32, close: bool) {
        if let Some(path) = self.path(points, close) {
            let stroke = Stroke {
                width: width_px,
                ..Stroke::default()
            };
            self.pixmap
                .stroke_path(&path, &paint(rgb), &stroke, Transform::identity(), None);
        }
    }

    /// Draws a circle of `radius_m` around a floor point.
    pub fn circle(&mut self, centre: &Point2<f64>, radius_m: f64, rgb: [u8; 3], width_px: f32) {
        let (x, y) = self.to_px(centre);
        if let Some(path) = PathBuilder::from_circle(x, y, (radius_m * self.px_per_m) as f32) {
            let stroke = Stroke {
                width: width_px,
                ..Stroke::default()
            };
            self.pixmap
                .stroke_path(&path, &paint(rgb), &stroke, Transform::identity(), None);
        }
    }

    /// Writes `text` with its top-left corner at pixel (x, y).
    pub fn text(&mut self, x: f32, y: f32, text: &str, rgb: [u8; 3]) {
        draw_text(&mut self.pixmap, x, y, text, rgb, TEXT_SCALE);
    }

    /// Writes `text` centred on pixel (x, y), on a white box so it reads over anything.
    pub fn text_centred(&mut self, x: f32, y: f32, text: &str, rgb: [u8; 3]) {
        let w = text.chars().count() as f32 * 8.0 * TEXT_SCALE;
        let h = 8.0 * TEXT_SCALE;
        if let Some(r) = Rect::from_xywh(x - w / 2.0 - 3.0, y - h / 2.0 - 3.0, w + 6.0, h + 6.0) {
            self.pixmap
                .fill_rect(r, &paint([255, 255, 255]), Transform::identity(), None);
        }
        self.text(x - w / 2.0, y - h / 2.0, text, rgb);
    }

    /// Encodes the map as PNG.
    pub fn to_png(&self) -> Vec<u8> {
        self.pixmap.encode_png().unwrap_or_default()
    }

    /// Writes the map to a PNG file.
    pub fn save(&self, path: &Path) -> Result<(), SimError> {
        std::fs::write(path, self.to_png()).map_err(|e| SimError::io(path, "cannot write", e))
    }
}

/// The grid's occupants with enclosed gaps filled: the grid marks where surfaces cross the
/// robot's height band, so the inside of a closed box (a wall, a fridge) is empty. A region of
/// such cells that touches neither navigable floor nor the grid's edge takes the occupant most
/// of its neighbours have.
fn fill_enclosed(grid: &NavGrid) -> Vec<u32> {
    let mut occupant = grid.occupant.clone();
    let empty = |i: usize| grid.occupant[i] == NavGrid::NO_OCCUPANT && !grid.navigable[i];
    let mut seen = vec![false; occupant.len()];
    for start in 0..occupant.len() {
        if seen[start] || !empty(start) {
            continue;
        }
        let (mut region, mut stack) = (Vec::new(), vec![start]);
        let (mut open, mut votes) = (false, std::collections::BTreeMap::<u32, usize>::new());
        seen[start] = true;
        while let Some(i) = stack.pop() {
            region.push(i);
            let (x, y) = (i % grid.width, i / grid.width);
            if x == 0 || y == 0 || x + 1 == grid.width || y + 1 == grid.height {
                open = true;
                continue;
            }
            for j in [i - 1, i + 1, i - grid.width, i + grid.width] {
                if grid.navigable[j] {
                    open = true;
                } else if grid.occupant[j] != NavGrid::NO_OCCUPANT {
                    *votes.entry(grid.occupant[j]).or_default() += 1;
                } else if !seen[j] {
                    seen[j] = true;
                    stack.push(j);
                }
            }
        }
        let winner = votes
            .iter()
            .max_by_key(|&(id, n)| (*n, std::cmp::Reverse(*id)));
        if let (false, Some((&id, _))) = (open, winner) {
            for i in region {
                occupant[i] = id;
            }
        }
    }
    occupant
}

/// Writes `text` in the 8×8 bitmap font, each font pixel `scale` pixels square, with its
/// top-left corner at pixel (x, y). Plots and maps share it, so no font file is needed.
pub fn draw_text(pixmap: &mut Pixmap, x: f32, y: f32, text: &str, rgb: [u8; 3], scale: f32) {
    let p = paint(rgb);
    for (i, ch) in text.chars().enumerate() {
        let glyph = font8x8::legacy::BASIC_LEGACY
            .get(ch as usize)
            .copied()
            .unwrap_or([0; 8]);
        for (row, bits) in glyph.iter().enumerate() {
            for col in 0..8 {
                if bits & (1 << col) != 0 {
                    let gx = x + (i as f32 * 8.0 + col as f32) * scale;
                    let gy = y + row as f32 * scale;
                    if let Some(r) = Rect::from_xywh(gx, gy, scale, scale) {
                        pixmap.fill_rect(r, &p, Transform::identity(), None);
                    }
                }
            }
        }
    }
}

fn paint(rgb: [u8; 3]) -> Paint<'static> {
    let mut p = Paint::default();
    p.set_color_rgba8(rgb[0], rgb[1], rgb[2], 255);
    p.anti_alias = false;
    p
}

/// Furniture categories of a scene, sorted.
fn categories(scene: &Scene) -> Vec<String> {
    let mut c: Vec<String> = scene.objects.iter().map(|o| o.category.clone()).collect();
    c.sort();
    c.dedup();
    c
}

/// A stable colour per category: its name hashed to a hue, at fixed saturation and value.
pub fn category_colour(category: &str) -> [u8; 3] {
    let hash = category.bytes().fold(0xcbf2_9ce4_8422_2325u64, |h, b| {
        (h ^ u64::from(b)).wrapping_mul(0x100_0000_01b3)
    });
    let hue = (hash % 360) as f64;
    let (s, v) = (0.65, 0.85);
    let c = v * s;
    let x = c * (1.0 - ((hue / 60.0) % 2.0 - 1.0).abs());
    let (r, g, b) = match (hue / 60.0) as u32 {
        0 => (c, x, 0.0),
        1 => (x, c, 0.0),
        2 => (0.0, c, x),
        3 => (0.0, x, c),
        4 => (x, 0.0, c),
        _ => (c, 0.0, x),
    };
    let m = v - c;
    [r, g, b].map(|k| ((k + m) * 255.0).round() as u8)
}

//! Floor and wall materials of procedural houses: small generated textures (wood planks, tiles,
//! carpet) tinted per room, and a wall paint per room.

use rand::RngExt;
use rand_chacha::ChaCha8Rng;

use crate::scene::texture::{Filter, Texture, Wrap};

/// Side of a generated texture [px].
const SIDE: u32 = 32;

/// A floor material: which texture, the metres one copy of it covers, and its base tints.
#[derive(Debug, Clone, Copy)]
pub struct FloorKind {
    pub name: &'static str,
    pub metres: f64,
    tints: [[u8; 3]; 3],
}

pub const PLANKS: FloorKind = FloorKind {
    name: "planks",
    metres: 1.6,
    tints: [[185, 135, 85], [150, 105, 65], [205, 170, 120]],
};
pub const TILES: FloorKind = FloorKind {
    name: "tiles",
    metres: 1.2,
    tints: [[200, 205, 210], [190, 180, 165], [160, 170, 180]],
};
pub const CARPET: FloorKind = FloorKind {
    name: "carpet",
    metres: 0.8,
    tints: [[130, 140, 155], [160, 130, 120], [120, 135, 115]],
};
/// Every floor kind, in texture order.
pub const FLOORS: [FloorKind; 3] = [PLANKS, TILES, CARPET];

/// Wall paints: off-whites and pale tints, none close to a furniture colour.
const PAINTS: [[u8; 3]; 6] = [
    [215, 208, 195],
    [225, 222, 212],
    [205, 212, 200],
    [200, 208, 218],
    [222, 205, 190],
    [212, 212, 212],
];

/// The floor kinds a room category draws from.
pub fn floors_for(category: &str) -> &'static [FloorKind] {
    match category {
        "kitchen" | "bathroom" => &[TILES],
        "bedroom" | "office" => &[PLANKS, CARPET],
        "hall" => &[PLANKS, TILES],
        _ => &[PLANKS, PLANKS, CARPET],
    }
}

/// A floor for a room of `category`: its kind's texture index and a tint.
pub fn draw_floor(rng: &mut ChaCha8Rng, category: &str) -> (usize, [u8; 3]) {
    let kinds = floors_for(category);
    let kind = kinds[rng.random_range(0..kinds.len())];
    let index = FLOORS.iter().position(|k| k.name == kind.name).unwrap_or(0);
    let tint = kind.tints[rng.random_range(0..kind.tints.len())];
    (index, tint)
}

/// A wall paint.
pub fn draw_paint(rng: &mut ChaCha8Rng) -> [u8; 3] {
    PAINTS[rng.random_range(0..PAINTS.len())]
}

/// The texture of a floor kind: grey levels near white, so the room's tint sets the colour.
pub fn texture(kind: &FloorKind) -> Texture {
    let mut rgba = Vec::with_capacity((SIDE * SIDE * 4) as usize);
    for y in 0..SIDE {
        for x in 0..SIDE {
            let level = match kind.name {
                "planks" => plank_level(x, y),
                "tiles" => tile_level(x, y),
                _ => carpet_level(x, y),
            };
            rgba.extend_from_slice(&[level, level, level, 255]);
        }
    }
    Texture {
        name: format!("procedural {}", kind.name),
        width: SIDE,
        height: SIDE,
        rgba,
        wrap: [Wrap::Repeat; 2],
        filter: Filter::Linear,
    }
}

/// A hash of a texel position, for deterministic grain.
fn hash(x: u32, y: u32) -> u32 {
    let mut h = x.wrapping_mul(0x9E37_79B1) ^ y.wrapping_mul(0x85EB_CA77);
    h ^= h >> 15;
    h = h.wrapping_mul(0xC2B2_AE3D);
    h ^ (h >> 13)
}

/// Four planks across, each its own shade, with a dark seam and ends staggered by row.
fn plank_level(x: u32, y: u32) -> u8 {
    let plank = x / 8;
    if x.is_multiple_of(8) {
        return 150;
    }
    let offset = (plank * 11) % SIDE;
    if (y + offset).is_multiple_of(SIDE) {
        return 160;
    }
    let shade = 215 + (hash(plank, 0) % 30) as u8;
    shade - (hash(x, y) % 8) as u8
}

/// Two by two tiles with grout lines.
fn tile_level(x: u32, y: u32) -> u8 {
    if x.is_multiple_of(16) || y.is_multiple_of(16) {
        170
    } else {
        240 - (hash(x / 16, y / 16) % 12) as u8
    }
}

/// Fine speckle.
fn carpet_level(x: u32, y: u32) -> u8 {
    225 + (hash(x, y) % 30) as u8
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn floor_textures_have_a_pattern_and_stay_light() {
        for kind in &FLOORS {
            let t = texture(kind);
            assert_eq!(t.rgba.len(), (SIDE * SIDE * 4) as usize);
            let levels: Vec<u8> = t.rgba.chunks(4).map(|p| p[0]).collect();
            let (lo, hi) = (levels.iter().min().unwrap(), levels.iter().max().unwrap());
            assert!(*lo >= 140 && hi - lo >= 15, "{}: {lo}..{hi}", kind.name);
        }
    }
}

//! Colour under one directional light, computed once per triangle here so both renderers use
//! the same numbers: an untextured triangle's flat sRGB colour, and a textured one's tint, the
//! factor its texels are multiplied by. Two-sided, so a wall seen from behind shades as from
//! the front.

use crate::Scene;

/// Light direction (toward the light), unnormalised: from above, a little to the side, so walls
/// facing different ways shade differently.
const LIGHT: [f32; 3] = [0.4, 0.25, 0.88];
/// Brightness of a surface edge-on to the light.
const AMBIENT: f32 = 0.45;

/// One triangle's shading.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Shade {
    /// The lit colour of an untextured triangle, sRGB.
    pub flat: [u8; 3],
    /// What a textured triangle's texels (0–255) are multiplied by: its base colour over 255
    /// times the light.
    pub tint: [f32; 3],
}

/// The shading of every triangle of the scene.
pub fn shades(scene: &Scene) -> Vec<Shade> {
    let norm = LIGHT.iter().map(|c| c * c).sum::<f32>().sqrt();
    let light = LIGHT.map(|c| c / norm);
    (0..scene.mesh.triangles.len())
        .map(|i| {
            let [a, b, c] = scene.mesh.corners(i);
            let n = (b - a).cross(&(c - a));
            let len = n.norm();
            let lambert = if len > 0.0 {
                ((n.x * light[0] + n.y * light[1] + n.z * light[2]) / len).abs()
            } else {
                0.0
            };
            let k = AMBIENT + (1.0 - AMBIENT) * lambert;
            let base = scene.mesh.colours[i];
            Shade {
                flat: base.map(|ch| (f32::from(ch) * k).round().clamp(0.0, 255.0) as u8),
                tint: base.map(|ch| f32::from(ch) / 255.0 * k),
            }
        })
        .collect()
}

/// A texel (0–255 values) under a tint, as an sRGB colour: rounded half up, as `render.wgsl`
/// rounds it (`floor(x + 0.5)`; the cast truncates, which is the floor of a value ≥ 0).
pub fn tinted(texel: [f32; 3], tint: [f32; 3]) -> [u8; 3] {
    [0, 1, 2].map(|k| ((texel[k] * tint[k]).clamp(0.0, 255.0) + 0.5) as u8)
}

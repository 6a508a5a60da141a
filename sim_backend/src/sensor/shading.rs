//! Flat colour: each triangle's own colour under one directional light, the same for both
//! renderers because it is computed once, here. No textures: enough to tell a red sofa from a
//! grey wall.

use crate::Scene;

/// Light direction (toward the light), unnormalised: from above, a little to the side, so walls
/// facing different ways shade differently.
const LIGHT: [f32; 3] = [0.4, 0.25, 0.88];
/// Brightness of a surface edge-on to the light.
const AMBIENT: f32 = 0.45;

/// The shaded sRGB colour of every triangle; two-sided, so a wall seen from behind shades as
/// from the front.
pub fn shaded_colours(scene: &Scene) -> Vec<[u8; 3]> {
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
            scene.mesh.colours[i].map(|ch| (f32::from(ch) * k).round().clamp(0.0, 255.0) as u8)
        })
        .collect()
}

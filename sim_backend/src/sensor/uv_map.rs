//! Where a ray's hit falls on its triangle's texture: each textured triangle's texture
//! coordinate as an affine function of the point on its plane, made once per scene, so a hit
//! costs six multiply-adds instead of a barycentric solve.

use nalgebra::{Point3, Vector3};

use crate::scene::{Mesh, NO_TEXTURE, Texture};

/// `u = gu·p + cu`, `v = gv·p + cv` for points `p` on one triangle's plane.
#[derive(Debug, Clone, Copy)]
struct Affine {
    gradient: [Vector3<f64>; 2],
    offset: [f64; 2],
}

/// The texture maps of a mesh's textured triangles, and the textures.
#[derive(Debug, Clone, Default)]
pub struct TextureMaps {
    /// Per triangle, its slot in `maps`, or [`NO_TEXTURE`].
    slot: Vec<u32>,
    /// Per textured triangle, its texture's index and its map.
    maps: Vec<(u32, Affine)>,
    textures: Vec<Texture>,
}

impl TextureMaps {
    /// The maps of every textured triangle of `mesh`.
    pub fn new(mesh: &Mesh) -> Self {
        let mut slot = vec![NO_TEXTURE; mesh.triangles.len()];
        let mut maps = Vec::new();
        for (i, s) in slot.iter_mut().enumerate() {
            if mesh.texture_of(i).is_some() {
                *s = maps.len() as u32;
                let corners = mesh.corners(i).map(|c| c.cast::<f64>());
                maps.push((mesh.texture_ids[i], affine(corners, mesh.uvs[i])));
            }
        }
        Self {
            slot,
            maps,
            textures: mesh.textures.clone(),
        }
    }

    /// The texture triangle `tri` shows and the texture coordinate at point `p` on it, if the
    /// triangle is textured.
    pub fn at(&self, tri: usize, p: &Point3<f64>) -> Option<(&Texture, [f32; 2])> {
        let slot = *self.slot.get(tri)?;
        let (texture, map) = self.maps.get(slot as usize)?;
        let uv = [0, 1].map(|k| (map.gradient[k].dot(&p.coords) + map.offset[k]) as f32);
        Some((&self.textures[*texture as usize], uv))
    }
}

/// The affine texture map of triangle `a b c` with corner coordinates `uvs`: through the dual
/// basis of its edges, so it returns each corner's coordinate at that corner. A degenerate
/// triangle maps everywhere to its first corner's coordinate.
fn affine([a, b, c]: [Point3<f64>; 3], uvs: [[f32; 2]; 3]) -> Affine {
    let (e1, e2) = (b - a, c - a);
    let (d11, d12, d22) = (e1.dot(&e1), e1.dot(&e2), e2.dot(&e2));
    let det = d11 * d22 - d12 * d12;
    let uv = uvs.map(|t| t.map(f64::from));
    if det.abs() <= 1e-12 * d11.max(d22).powi(2) {
        return Affine {
            gradient: [Vector3::zeros(); 2],
            offset: uv[0],
        };
    }
    let g1 = (e1 * d22 - e2 * d12) / det;
    let g2 = (e2 * d11 - e1 * d12) / det;
    let gradient = [0, 1].map(|k| g1 * (uv[1][k] - uv[0][k]) + g2 * (uv[2][k] - uv[0][k]));
    let offset = [0, 1].map(|k| uv[0][k] - gradient[k].dot(&a.coords));
    Affine { gradient, offset }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_map_returns_each_corners_coordinate_and_interpolates_between() {
        let corners = [
            Point3::new(1.0, 2.0, 0.5),
            Point3::new(3.0, 2.5, 0.5),
            Point3::new(1.5, 4.0, 2.0),
        ];
        let uvs = [[0.0, 0.0], [2.0, 0.25], [0.5, 1.0]];
        let map = affine(corners, uvs);
        let at = |p: &Point3<f64>| [0, 1].map(|k| map.gradient[k].dot(&p.coords) + map.offset[k]);
        for (p, uv) in corners.iter().zip(uvs) {
            let got = at(p);
            for k in 0..2 {
                assert!((got[k] - f64::from(uv[k])).abs() < 1e-12, "{got:?} {uv:?}");
            }
        }
        let mid = Point3::from((corners[0].coords + corners[1].coords + corners[2].coords) / 3.0);
        let got = at(&mid);
        assert!((got[0] - 2.5 / 3.0).abs() < 1e-12 && (got[1] - 1.25 / 3.0).abs() < 1e-12);
    }
}

use nalgebra::{Point2, Point3, Vector2};

use super::{Mesh, NO_TEXTURE, Texture};

/// An opening cut through a wall: a door or a window, along the wall from its start [m] and
/// above the floor [m].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Opening {
    /// Start along the wall [m].
    pub from: f64,
    /// End along the wall [m].
    pub to: f64,
    /// Sill height above the floor; 0 for a door [m].
    pub bottom: f64,
    /// Lintel height above the floor [m].
    pub top: f64,
}

/// Accumulates a [`Mesh`] out of triangles, quads, boxes and walls.
#[derive(Debug, Default)]
pub struct MeshBuilder {
    mesh: Mesh,
}

impl MeshBuilder {
    /// An empty builder.
    pub fn new() -> Self {
        Self::default()
    }

    /// Triangles so far.
    pub fn triangle_count(&self) -> usize {
        self.mesh.triangles.len()
    }

    /// One triangle, counter-clockwise seen from its front.
    pub fn triangle(&mut self, corners: [Point3<f64>; 3], colour: [u8; 3], id: u32) {
        self.textured_triangle(corners, [[0.0; 2]; 3], NO_TEXTURE, colour, id);
    }

    /// Adds a texture for [`Self::textured_triangle`] to refer to, and returns its index; a
    /// texture equal to one added before shares that one's index.
    pub fn add_texture(&mut self, texture: Texture) -> u32 {
        if let Some(at) = self.mesh.textures.iter().position(|t| *t == texture) {
            return at as u32;
        }
        self.mesh.textures.push(texture);
        (self.mesh.textures.len() - 1) as u32
    }

    /// Textures added so far.
    pub fn textures(&self) -> &[Texture] {
        &self.mesh.textures
    }

    /// One triangle showing texture `texture` ([`NO_TEXTURE`] for none) at the corners'
    /// coordinates `uvs`, multiplied by `colour`.
    pub fn textured_triangle(
        &mut self,
        corners: [Point3<f64>; 3],
        uvs: [[f32; 2]; 3],
        texture: u32,
        colour: [u8; 3],
        id: u32,
    ) {
        let base = self.mesh.vertices.len() as u32;
        self.mesh.vertices.extend(
            corners
                .iter()
                .map(|p| Point3::new(p.x as f32, p.y as f32, p.z as f32)),
        );
        self.mesh.triangles.push([base, base + 1, base + 2]);
        self.mesh.colours.push(colour);
        self.mesh.object_ids.push(id);
        self.mesh.texture_ids.push(texture);
        self.mesh.uvs.push(uvs);
    }

    /// A planar quad `a b c d`, counter-clockwise seen from its front.
    pub fn quad(&mut self, q: [Point3<f64>; 4], colour: [u8; 3], id: u32) {
        self.triangle([q[0], q[1], q[2]], colour, id);
        self.triangle([q[0], q[2], q[3]], colour, id);
    }

    /// A box standing on the floor plane: footprint centre, half extents along its own x and y,
    /// yaw [rad], bottom and top heights [m]. Faces point outward.
    pub fn oriented_box(
        &mut self,
        centre: Point2<f64>,
        half: Vector2<f64>,
        yaw: f64,
        z: [f64; 2],
        colour: [u8; 3],
        id: u32,
    ) {
        let (s, c) = yaw.sin_cos();
        let corner = |sx: f64, sy: f64, z: f64| {
            let (lx, ly) = (sx * half.x, sy * half.y);
            Point3::new(centre.x + c * lx - s * ly, centre.y + s * lx + c * ly, z)
        };
        let ring = [(-1.0, -1.0), (1.0, -1.0), (1.0, 1.0), (-1.0, 1.0)];
        let low: Vec<_> = ring.iter().map(|&(x, y)| corner(x, y, z[0])).collect();
        let high: Vec<_> = ring.iter().map(|&(x, y)| corner(x, y, z[1])).collect();
        self.quad([high[0], high[1], high[2], high[3]], colour, id);
        self.quad([low[3], low[2], low[1], low[0]], colour, id);
        for i in 0..4 {
            let j = (i + 1) % 4;
            self.quad([low[i], low[j], high[j], high[i]], colour, id);
        }
    }

    /// An axis-aligned box between two corners.
    pub fn aabb(&mut self, min: Point3<f64>, max: Point3<f64>, colour: [u8; 3], id: u32) {
        let centre = Point2::new((min.x + max.x) / 2.0, (min.y + max.y) / 2.0);
        let half = Vector2::new((max.x - min.x) / 2.0, (max.y - min.y) / 2.0);
        self.oriented_box(centre, half, 0.0, [min.z, max.z], colour, id);
    }

    /// A straight wall from `a` to `b` on the floor plane, `thickness` wide and centred on the
    /// line, from `z0` up `height`, with `openings` cut through it.
    #[allow(clippy::too_many_arguments)]
    pub fn wall(
        &mut self,
        a: Point2<f64>,
        b: Point2<f64>,
        thickness: f64,
        z0: f64,
        height: f64,
        openings: &[Opening],
        colour: [u8; 3],
        id: u32,
    ) {
        let along = b - a;
        let length = along.norm();
        if length < 1e-6 {
            return;
        }
        let dir = along / length;
        let yaw = dir.y.atan2(dir.x);
        let mut piece = |from: f64, to: f64, bottom: f64, top: f64| {
            if to - from > 1e-6 && top - bottom > 1e-6 {
                let centre = a + dir * ((from + to) / 2.0);
                let half = Vector2::new((to - from) / 2.0, thickness / 2.0);
                self.oriented_box(centre, half, yaw, [z0 + bottom, z0 + top], colour, id);
            }
        };
        let mut cuts: Vec<Opening> = openings
            .iter()
            .map(|o| Opening {
                from: o.from.clamp(0.0, length),
                to: o.to.clamp(0.0, length),
                bottom: o.bottom.clamp(0.0, height),
                top: o.top.clamp(0.0, height),
            })
            .filter(|o| o.to > o.from)
            .collect();
        cuts.sort_by(|x, y| x.from.total_cmp(&y.from));
        let mut at = 0.0;
        for o in &cuts {
            piece(at, o.from.max(at), 0.0, height);
            let from = o.from.max(at);
            piece(from, o.to, 0.0, o.bottom);
            piece(from, o.to, o.top, height);
            at = at.max(o.to);
        }
        piece(at, length, 0.0, height);
    }

    /// The mesh built.
    pub fn finish(self) -> Mesh {
        self.mesh
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn box_faces_point_outward() {
        let mut b = MeshBuilder::new();
        b.aabb(
            Point3::new(0.0, 0.0, 0.0),
            Point3::new(1.0, 2.0, 3.0),
            [1, 2, 3],
            4,
        );
        let mesh = b.finish();
        assert_eq!(mesh.triangles.len(), 12);
        let centre = Point3::new(0.5f32, 1.0, 1.5);
        for i in 0..12 {
            let [p, q, r] = mesh.corners(i);
            let normal = (q - p).cross(&(r - p));
            let mid = Point3::from((p.coords + q.coords + r.coords) / 3.0);
            assert!(
                normal.dot(&(mid - centre)) > 0.0,
                "triangle {i} faces inward"
            );
        }
    }

    #[test]
    fn a_door_leaves_a_gap_and_a_lintel() {
        let mut b = MeshBuilder::new();
        let door = Opening {
            from: 1.0,
            to: 2.0,
            bottom: 0.0,
            top: 2.0,
        };
        b.wall(
            Point2::new(0.0, 0.0),
            Point2::new(3.0, 0.0),
            0.1,
            0.0,
            2.5,
            &[door],
            [0; 3],
            0,
        );
        let mesh = b.finish();
        // Two full-height pieces and a lintel, 12 triangles each.
        assert_eq!(mesh.triangles.len(), 36);
        let in_gap_low = mesh
            .vertices
            .iter()
            .any(|v| v.x > 1.05 && v.x < 1.95 && v.z < 1.9);
        assert!(
            !in_gap_low,
            "nothing below the lintel inside the door opening"
        );
    }
}

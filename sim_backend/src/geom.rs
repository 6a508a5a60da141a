//! The one boundary between the project's math type (nalgebra, z up) and parry3d's (glam).
//!
//! parry's cylinder stands on its local y axis, so the collision world is kept y-up: a world
//! point (x, y, z) is (x, z, -y) there. Nothing outside this module sees a glam or parry type.

use nalgebra::{Point2, Point3, Vector2};
use parry3d::math::{Pose, Vector};
use parry3d::query;
use parry3d::shape::{Cylinder, TriMesh};

use crate::Scene;

fn to_parry(p: &Point3<f64>) -> Vector {
    Vector::new(p.x as f32, p.z as f32, -p.y as f32)
}

/// The horizontal part of a parry direction, in the world frame.
fn floor_part(v: Vector) -> Vector2<f64> {
    Vector2::new(f64::from(v.x), -f64::from(v.z))
}

/// The robot's body against the scene: a vertical cylinder from step height to the robot's
/// height, tested against every triangle that reaches into that slab.
#[derive(Debug, Clone)]
pub struct BodyCollider {
    obstacles: Option<TriMesh>,
    body: Cylinder,
    centre_z: f64,
}

impl BodyCollider {
    /// Keeps the triangles between `floor_z + step` and `floor_z + height`.
    pub fn new(scene: &Scene, radius: f64, height: f64, step: f64) -> Self {
        let (lo, hi) = (scene.floor_z + step, scene.floor_z + height);
        let mesh = &scene.mesh;
        let triangles: Vec<[u32; 3]> = (0..mesh.triangles.len())
            .filter(|&i| {
                let zs = mesh.corners(i).map(|p| f64::from(p.z));
                zs.iter().cloned().fold(f64::MAX, f64::min) < hi
                    && zs.iter().cloned().fold(f64::MIN, f64::max) > lo
            })
            .map(|i| mesh.triangles[i])
            .collect();
        let vertices = mesh
            .vertices
            .iter()
            .map(|v| Vector::new(v.x, v.z, -v.y))
            .collect();
        let obstacles = if triangles.is_empty() {
            None
        } else {
            TriMesh::new(vertices, triangles).ok()
        };
        Self {
            obstacles,
            body: Cylinder::new(((hi - lo) / 2.0) as f32, radius as f32),
            centre_z: (lo + hi) / 2.0,
        }
    }

    fn pose(&self, p: &Point2<f64>) -> Pose {
        Pose::from_translation(to_parry(&Point3::new(p.x, p.y, self.centre_z)))
    }

    /// Whether the body centred at `p` touches an obstacle.
    pub fn collides(&self, p: &Point2<f64>) -> bool {
        let Some(mesh) = &self.obstacles else {
            return false;
        };
        query::intersection_test(&self.pose(p), &self.body, &Pose::IDENTITY, mesh)
            .is_ok_and(|r| r.intersecting)
    }

    /// The floor-plane direction from the obstacle toward the body at `p`, if they touch.
    pub fn push_out(&self, p: &Point2<f64>) -> Option<Vector2<f64>> {
        let mesh = self.obstacles.as_ref()?;
        let contact =
            query::contact(&self.pose(p), &self.body, &Pose::IDENTITY, mesh, 0.0).ok()??;
        // normal1 points from the body toward the obstacle.
        let n = -floor_part(contact.normal1);
        (n.norm() > 1e-6).then(|| n.normalize())
    }
}

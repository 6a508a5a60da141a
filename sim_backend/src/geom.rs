//! The one boundary between the project's math type (nalgebra, z up) and parry3d's (glam).
//!
//! parry's cylinder stands on its local y axis, so the collision world is kept y-up: a world
//! point (x, y, z) is (x, z, -y) there. Nothing outside this module sees a glam or parry type.

use nalgebra::{Point2, Point3, Vector2, Vector3};
use parry3d::math::{Pose, Vector};
use parry3d::query::{self, Ray, RayCast};
use parry3d::shape::{CompositeShapeRef, Cylinder, TriMesh};

use crate::Scene;
use crate::nav::FreeSpace;

fn to_parry(p: &Point3<f64>) -> Vector {
    Vector::new(p.x as f32, p.z as f32, -p.y as f32)
}

fn direction_to_parry(v: &Vector3<f64>) -> Vector {
    Vector::new(v.x as f32, v.z as f32, -v.y as f32)
}

/// The whole scene mesh under parry's BVH, for the sensor's rays.
#[derive(Debug, Clone)]
pub struct SceneRays {
    mesh: Option<TriMesh>,
}

impl SceneRays {
    /// Builds the BVH over every triangle of the scene.
    pub fn new(scene: &Scene) -> Self {
        let vertices = scene
            .mesh
            .vertices
            .iter()
            .map(|v| Vector::new(v.x, v.z, -v.y))
            .collect();
        let mesh = (!scene.mesh.triangles.is_empty())
            .then(|| TriMesh::new(vertices, scene.mesh.triangles.clone()).ok())
            .flatten();
        Self { mesh }
    }

    /// The first triangle along `origin + t·dir` for `t` up to `max_t`, either side of it, as
    /// `(t, triangle index)`; `t` is in units of `dir`'s length.
    ///
    /// `hint` is a triangle the ray probably hits, such as the neighbouring pixel's: it is tested
    /// first, and a hit bounds the BVH search to what lies nearer, which prunes most of it. The
    /// answer is the same with or without a hint.
    pub fn first_hit(
        &self,
        origin: &Point3<f64>,
        dir: &Vector3<f64>,
        max_t: f64,
        hint: Option<usize>,
    ) -> Option<(f64, usize)> {
        let mesh = self.mesh.as_ref()?;
        let ray = Ray::new(to_parry(origin), direction_to_parry(dir));
        let mut bound = max_t as f32;
        let mut best = None;
        let hinted = hint
            .and_then(|h| u32::try_from(h).ok())
            .filter(|&h| (h as usize) < mesh.indices().len())
            .and_then(|h| Some((mesh.triangle(h).cast_local_ray(&ray, bound, true)?, h)));
        if let Some((t, h)) = hinted {
            bound = t;
            best = Some((f64::from(t), h as usize));
        }
        CompositeShapeRef(mesh)
            .cast_local_ray(&ray, bound, true)
            .map(|(triangle, t)| (f64::from(t), triangle as usize))
            .or(best)
    }
}

/// The horizontal part of a parry direction, in the world frame.
fn floor_part(v: Vector) -> Vector2<f64> {
    Vector2::new(f64::from(v.x), -f64::from(v.z))
}

/// The robot's body against the scene: a vertical cylinder from step height to the robot's
/// height, tested against every triangle that reaches into that slab wherever the broad phase
/// cannot rule contact out.
#[derive(Debug, Clone)]
pub struct BodyCollider {
    free: FreeSpace,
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
            free: FreeSpace::new(scene, radius, lo, hi),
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
        !self.free.certainly_free(p) && self.touches_mesh(p)
    }

    /// The exact test, without the broad phase.
    pub fn touches_mesh(&self, p: &Point2<f64>) -> bool {
        let Some(mesh) = &self.obstacles else {
            return false;
        };
        query::intersection_test(&self.pose(p), &self.body, &Pose::IDENTITY, mesh)
            .is_ok_and(|r| r.intersecting)
    }

    /// The floor-plane direction from the obstacle toward the body at `p`, if they touch:
    /// from the broad phase's distance field, which is much cheaper than parry's exact contact
    /// query against a dense furniture mesh; the exact query where the field has no slope.
    pub fn push_out(&self, p: &Point2<f64>) -> Option<Vector2<f64>> {
        if let Some(n) = self.free.away_from_obstacles(p) {
            return Some(n);
        }
        let mesh = self.obstacles.as_ref()?;
        let contact =
            query::contact(&self.pose(p), &self.body, &Pose::IDENTITY, mesh, 0.0).ok()??;
        // normal1 points from the body toward the obstacle.
        let n = -floor_part(contact.normal1);
        (n.norm() > 1e-6).then(|| n.normalize())
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]

    use rand::{RngExt, SeedableRng};
    use rand_chacha::ChaCha8Rng;
    use robovln_config::Config;

    use super::*;
    use crate::scene::procedural;

    #[test]
    fn the_broad_phase_never_clears_a_touching_body_and_clears_most_open_floor() {
        let cfg = Config::default();
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        for seed in 1..=4 {
            let scene = procedural::generate(seed, &cfg.scene).unwrap();
            let r = cfg.robot.radius_m;
            let collider =
                BodyCollider::new(&scene, r, cfg.robot.height_m, cfg.scene.nav_step_height_m);
            let xs = || scene.mesh.vertices.iter().map(|v| f64::from(v.x));
            let ys = || scene.mesh.vertices.iter().map(|v| f64::from(v.y));
            let lo = Point2::new(xs().fold(f64::MAX, f64::min), ys().fold(f64::MAX, f64::min));
            let hi = Point2::new(xs().fold(f64::MIN, f64::max), ys().fold(f64::MIN, f64::max));
            let (mut free, mut skipped, mut touching) = (0, 0, 0);
            for _ in 0..20_000 {
                let p = Point2::new(rng.random_range(lo.x..hi.x), rng.random_range(lo.y..hi.y));
                let exact = collider.touches_mesh(&p);
                let cleared = collider.free.certainly_free(&p);
                assert!(
                    !(exact && cleared),
                    "seed {seed}: cleared a touching body at {p:?}"
                );
                touching += usize::from(exact);
                free += usize::from(!exact);
                skipped += usize::from(cleared);
            }
            assert!(
                touching > 1000,
                "seed {seed}: only {touching} touching samples"
            );
            assert!(
                skipped * 2 > free,
                "seed {seed}: cleared {skipped} of {free} free samples"
            );
        }
    }
}

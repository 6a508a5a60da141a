//! The CPU back end: one ray per pixel centre through parry3d's BVH over the scene mesh, the
//! rows of a frame spread over threads. A textured hit is looked up at the hit point's
//! barycentric texture coordinate.

use nalgebra::{Point3, Vector3};

use super::shading::{Shade, shades, tinted};
use super::{Camera, Frame, RenderError, Renderer, RendererInfo, View};
use crate::Scene;
use crate::geom::SceneRays;
use crate::scene::Mesh;

/// Colour where a ray hits nothing.
const SKY: [u8; 3] = [0, 0, 0];

/// The CPU ray caster.
#[derive(Debug)]
pub struct CpuRenderer {
    camera: Camera,
    rays: SceneRays,
    shades: Vec<Shade>,
    mesh: Mesh,
    threads: usize,
    info: RendererInfo,
}

impl CpuRenderer {
    /// Builds the BVH and the shaded colours of `scene` once.
    pub fn new(scene: &Scene, camera: Camera, threads: usize, reason: &str) -> Self {
        let threads = threads.clamp(1, camera.height.max(1) as usize);
        Self {
            camera,
            rays: SceneRays::new(scene),
            shades: shades(scene),
            mesh: scene.mesh.clone(),
            threads,
            info: RendererInfo {
                backend: "cpu",
                device: format!(
                    "CPU ray caster on {threads} thread{}",
                    if threads == 1 { "" } else { "s" }
                ),
                reason: reason.to_string(),
            },
        }
    }

    /// Rows `first_row..` into the matching parts of the frame's buffers. Each pixel's ray
    /// first tries the triangle its left neighbour hit.
    fn render_rows(&self, view: &View, first_row: u32, rgb: &mut [u8], depth: &mut [f32]) {
        let cam = &self.camera;
        let w = cam.width as usize;
        let rays = cam.rays(view);
        let mut hint = None;
        for (i, d) in depth.iter_mut().enumerate() {
            let (u, v) = ((i % w) as u32, first_row + (i / w) as u32);
            if u == 0 {
                hint = None;
            }
            let dir = rays.through(u, v);
            let hit = self.rays.first_hit(&view.eye, &dir, cam.depth_max_m, hint);
            hint = hit.map(|(_, tri)| tri);
            let (z, colour) = match hit {
                Some((t, tri)) => (t, self.colour_at(tri, &(view.eye + dir * t))),
                None => (cam.depth_max_m, SKY),
            };
            *d = z.clamp(cam.depth_min_m, cam.depth_max_m) as f32;
            rgb[i * 3..i * 3 + 3].copy_from_slice(&colour);
        }
    }
}

impl CpuRenderer {
    /// The colour of triangle `tri` at point `p` on it.
    fn colour_at(&self, tri: usize, p: &Point3<f64>) -> [u8; 3] {
        let shade = &self.shades[tri];
        let Some(texture) = self.mesh.texture_of(tri) else {
            return shade.flat;
        };
        let w = barycentric(self.mesh.corners(tri).map(|c| c.cast::<f64>()), p);
        let uv = self.mesh.uvs[tri];
        let at = [0, 1].map(|k| {
            (w[0] * f64::from(uv[0][k]) + w[1] * f64::from(uv[1][k]) + w[2] * f64::from(uv[2][k]))
                as f32
        });
        tinted(texture.sample(at), shade.tint)
    }
}

/// The barycentric weights of `p` (on the triangle's plane) against its corners.
fn barycentric([a, b, c]: [Point3<f64>; 3], p: &Point3<f64>) -> [f64; 3] {
    let (e1, e2, d): (Vector3<f64>, Vector3<f64>, Vector3<f64>) = (b - a, c - a, p - a);
    let (d11, d12, d22) = (e1.dot(&e1), e1.dot(&e2), e2.dot(&e2));
    let (d1, d2) = (d.dot(&e1), d.dot(&e2));
    let det = d11 * d22 - d12 * d12;
    if det.abs() < 1e-300 {
        return [1.0, 0.0, 0.0];
    }
    let v = (d22 * d1 - d12 * d2) / det;
    let w = (d11 * d2 - d12 * d1) / det;
    [1.0 - v - w, v, w]
}

impl Renderer for CpuRenderer {
    fn camera(&self) -> &Camera {
        &self.camera
    }

    fn render(&mut self, view: &View, frame: &mut Frame<'_>) -> Result<(), RenderError> {
        frame.fits(&self.camera)?;
        let (w, h) = (self.camera.width as usize, self.camera.height as usize);
        if self.threads == 1 {
            self.render_rows(view, 0, frame.rgb, frame.depth);
            return Ok(());
        }
        let rows_per = h.div_ceil(self.threads);
        let this = &*self;
        std::thread::scope(|s| {
            let bands = frame
                .rgb
                .chunks_mut(rows_per * w * 3)
                .zip(frame.depth.chunks_mut(rows_per * w));
            for (k, (rgb, depth)) in bands.enumerate() {
                s.spawn(move || this.render_rows(view, (k * rows_per) as u32, rgb, depth));
            }
        });
        Ok(())
    }

    fn info(&self) -> &RendererInfo {
        &self.info
    }
}

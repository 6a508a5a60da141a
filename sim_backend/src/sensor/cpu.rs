//! The CPU back end: one ray per pixel centre through parry3d's BVH over the scene mesh, the
//! rows of a frame spread over threads. A textured hit is looked up at the hit point's texture
//! coordinate on its triangle.

use nalgebra::Point3;

use super::shading::{Shade, shades, tinted};
use super::uv_map::TextureMaps;
use super::{Camera, Frame, RenderError, Renderer, RendererInfo, View};
use crate::Scene;
use crate::geom::SceneRays;

/// Colour where a ray hits nothing.
const SKY: [u8; 3] = [0, 0, 0];

/// The CPU ray caster.
#[derive(Debug)]
pub struct CpuRenderer {
    camera: Camera,
    rays: SceneRays,
    shades: Vec<Shade>,
    textures: TextureMaps,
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
            textures: TextureMaps::new(&scene.mesh),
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
        match self.textures.at(tri, p) {
            Some((texture, uv)) => tinted(texture.sample(uv), shade.tint),
            None => shade.flat,
        }
    }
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

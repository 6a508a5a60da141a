//! The RGB-D sensor: one pinhole camera model, two renderers that agree (wgpu, and a CPU ray
//! caster over parry3d's BVH), and one output written into buffers the caller owns.

mod camera;
mod cpu;
mod gpu;
pub mod image;
mod shading;
mod uv_map;

pub use camera::{Camera, Rays, View};
pub use cpu::CpuRenderer;
pub use gpu::GpuRenderer;

use robovln_config::{Config, Renderer as RendererChoice};

use crate::Scene;

/// Why a frame could not be rendered.
#[derive(Debug, thiserror::Error)]
pub enum RenderError {
    /// wgpu was asked for and there is no adapter (or no device) for it.
    #[error("sensor.renderer = wgpu: {0}")]
    NoAdapter(String),
    /// The buffers handed in do not fit the camera.
    #[error("frame buffers of {rgb} RGB bytes and {depth} depth values do not fit a {width}x{height} camera (need {} and {})", width * height * 3, width * height)]
    FrameSize {
        /// Camera width [px].
        width: usize,
        /// Camera height [px].
        height: usize,
        /// RGB bytes handed in.
        rgb: usize,
        /// Depth values handed in.
        depth: usize,
    },
    /// The GPU failed while rendering.
    #[error("wgpu: {0}")]
    Device(String),
}

/// One frame's output, in buffers the caller owns (a loaned shared-memory sample, say): RGB,
/// 3 bytes a pixel, and depth in metres along the optical axis, both row by row from the top
/// left.
#[derive(Debug)]
pub struct Frame<'a> {
    /// `width × height × 3` bytes.
    pub rgb: &'a mut [u8],
    /// `width × height` values [m], clipped to the camera's depth range.
    pub depth: &'a mut [f32],
}

impl<'a> Frame<'a> {
    /// Checks the buffers fit `camera`.
    pub fn new(
        camera: &Camera,
        rgb: &'a mut [u8],
        depth: &'a mut [f32],
    ) -> Result<Self, RenderError> {
        let frame = Self { rgb, depth };
        frame.fits(camera)?;
        Ok(frame)
    }

    /// Whether the buffers fit `camera`.
    pub fn fits(&self, camera: &Camera) -> Result<(), RenderError> {
        let (w, h) = (camera.width as usize, camera.height as usize);
        if self.rgb.len() != w * h * 3 || self.depth.len() != w * h {
            return Err(RenderError::FrameSize {
                width: w,
                height: h,
                rgb: self.rgb.len(),
                depth: self.depth.len(),
            });
        }
        Ok(())
    }
}

/// Which renderer is drawing, on what, and why it was chosen.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RendererInfo {
    /// `cpu` or `wgpu`.
    pub backend: &'static str,
    /// The adapter and its driver, or the CPU and the threads used.
    pub device: String,
    /// Why this one.
    pub reason: String,
}

impl RendererInfo {
    /// What decides the pixels, for telling whether two runs saw the same frames: the CPU ray
    /// caster draws the same on any machine and any number of threads; wgpu's frames depend on
    /// the adapter and its driver, and differ from the ray caster's at silhouettes.
    pub fn frames_from(&self) -> String {
        match self.backend {
            "cpu" => "cpu".into(),
            backend => format!("{backend}: {}", self.device),
        }
    }
}

/// Draws frames of one scene from one camera. Everything per scene is made at construction;
/// a frame only writes into the buffers it is handed.
pub trait Renderer: Send + std::fmt::Debug {
    /// The camera the renderer was made for.
    fn camera(&self) -> &Camera;
    /// Renders the view from a robot pose into `frame`.
    fn render(&mut self, view: &View, frame: &mut Frame<'_>) -> Result<(), RenderError>;
    /// What is drawing.
    fn info(&self) -> &RendererInfo;
}

/// The renderer `[sensor]` asks for, logged when it differs from the one opened before: wgpu
/// or the CPU ray caster when asked by name, and under `auto` wgpu when an adapter exists, else
/// the CPU ray caster.
pub fn open(scene: &Scene, cfg: &Config) -> Result<Box<dyn Renderer>, RenderError> {
    let camera = Camera::from_config(cfg);
    let threads = cpu_threads(cfg);
    let renderer: Box<dyn Renderer> = match cfg.sensor.renderer {
        RendererChoice::Cpu => Box::new(CpuRenderer::new(
            scene,
            camera,
            threads,
            "sensor.renderer = cpu",
        )),
        RendererChoice::Wgpu => Box::new(GpuRenderer::new(
            scene,
            camera,
            cfg.sensor.wgpu_backend,
            "sensor.renderer = wgpu",
        )?),
        RendererChoice::Auto => match GpuRenderer::new(
            scene,
            camera.clone(),
            cfg.sensor.wgpu_backend,
            "sensor.renderer = auto and a wgpu adapter exists",
        ) {
            Ok(gpu) => Box::new(gpu),
            Err(e) => Box::new(CpuRenderer::new(
                scene,
                camera,
                threads,
                &format!("sensor.renderer = auto and wgpu is unavailable ({e})"),
            )),
        },
    };
    let info = renderer.info();
    // A split opens a renderer per scene; the choice is news only when it changes.
    static LAST_CHOSEN: std::sync::Mutex<Option<RendererInfo>> = std::sync::Mutex::new(None);
    let news = LAST_CHOSEN.lock().map_or(true, |mut last| {
        let news = last.as_ref() != Some(info);
        *last = Some(info.clone());
        news
    });
    if news {
        tracing::info!(backend = info.backend, device = %info.device, reason = %info.reason, "renderer chosen");
    } else {
        tracing::debug!(backend = info.backend, device = %info.device, "renderer chosen again");
    }
    Ok(renderer)
}

/// `sensor.threads`, else `run.threads`, else every core.
pub fn cpu_threads(cfg: &Config) -> usize {
    let asked = if cfg.sensor.threads > 0 {
        cfg.sensor.threads
    } else {
        cfg.run.threads
    };
    if asked > 0 {
        asked as usize
    } else {
        std::thread::available_parallelism().map_or(1, usize::from)
    }
}

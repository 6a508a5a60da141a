//! The wgpu back end: headless, offscreen rasterisation of the flat-coloured or textured mesh,
//! with the shader writing linear depth. Device, pipeline, mesh, texture atlas, targets and
//! readback buffers are made once per scene; a frame writes one uniform, draws, copies back and
//! reads.

use std::sync::Arc;
use std::sync::atomic::{AtomicU8, Ordering};

use robovln_config::WgpuBackend;
use wgpu::util::DeviceExt;

use super::shading::shades;
use super::{Camera, Frame, RenderError, Renderer, RendererInfo, View};
use crate::Scene;
use crate::scene::{Filter, Texture, Wrap};

/// Geometry nearer the camera than this is not drawn [m]. The CPU ray caster sees it; nothing
/// comes this close to a camera inside a robot of the configured radius.
const NEAR_M: f32 = 0.01;
/// Row pitch wgpu requires of texture-to-buffer copies [bytes].
const ROW_ALIGN: u32 = wgpu::COPY_BYTES_PER_ROW_ALIGNMENT;
const COLOUR_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Rgba8Unorm;
const DEPTH_OUT_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::R32Float;
const DEPTH_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Depth32Float;

/// A de-indexed vertex: flat shading needs the triangle's colour, tint and texture at each of
/// its corners.
#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
struct Vertex {
    position: [f32; 3],
    colour: [u8; 4],
    uv: [f32; 2],
    tint: [f32; 3],
    texture: u32,
}

/// The shader's `TextureInfo`: first texel in the atlas, width, height, sampler bits.
#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
struct TextureInfo([u32; 4]);

/// Every texture's texels one after another (RGBA, red in the low byte), and where each
/// starts. Neither is empty: wgpu refuses an empty binding.
fn atlas(textures: &[Texture]) -> (Vec<u32>, Vec<TextureInfo>) {
    let mut texels = Vec::with_capacity(textures.iter().map(|t| t.texels() as usize).sum());
    let mut infos = Vec::with_capacity(textures.len().max(1));
    for t in textures {
        let code = |w: Wrap| match w {
            Wrap::Repeat => 0,
            Wrap::ClampToEdge => 1,
            Wrap::MirroredRepeat => 2,
        };
        let linear = if t.filter == Filter::Linear { 16 } else { 0 };
        let mode = code(t.wrap[0]) | code(t.wrap[1]) << 2 | linear;
        infos.push(TextureInfo([texels.len() as u32, t.width, t.height, mode]));
        texels.extend(
            t.rgba
                .chunks_exact(4)
                .map(|p| u32::from_le_bytes([p[0], p[1], p[2], p[3]])),
        );
    }
    if texels.is_empty() {
        texels.push(0);
    }
    if infos.is_empty() {
        infos.push(TextureInfo([0; 4]));
    }
    (texels, infos)
}

/// The shader's `View`, six vec4s.
#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
struct ViewUniform([[f32; 4]; 6]);

/// The wgpu renderer.
pub struct GpuRenderer {
    camera: Camera,
    device: wgpu::Device,
    queue: wgpu::Queue,
    pipeline: wgpu::RenderPipeline,
    bind_group: wgpu::BindGroup,
    uniform: wgpu::Buffer,
    vertices: wgpu::Buffer,
    vertex_count: u32,
    colour: wgpu::Texture,
    depth_out: wgpu::Texture,
    depth: wgpu::TextureView,
    colour_view: wgpu::TextureView,
    depth_out_view: wgpu::TextureView,
    colour_readback: wgpu::Buffer,
    depth_readback: wgpu::Buffer,
    row_bytes: u32,
    /// Set by the map callbacks: bit 0 colour mapped, bit 1 depth mapped, bit 7 a map failed.
    mapped: Arc<AtomicU8>,
    info: RendererInfo,
}

impl std::fmt::Debug for GpuRenderer {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("GpuRenderer")
            .field("camera", &self.camera)
            .field("info", &self.info)
            .finish_non_exhaustive()
    }
}

/// The wgpu backends to try in turn for a choice: `auto` tries Vulkan before GL, so a machine
/// with Vulkan never probes GL (whose probing complains without a display). `WGPU_BACKEND`
/// overrides the choice.
fn backend_order(choice: WgpuBackend) -> Vec<wgpu::Backends> {
    if let Some(from_env) = wgpu::Backends::from_env() {
        return vec![from_env];
    }
    match choice {
        WgpuBackend::Auto => vec![wgpu::Backends::VULKAN, wgpu::Backends::GL],
        WgpuBackend::Vulkan => vec![wgpu::Backends::VULKAN],
        WgpuBackend::Gl => vec![wgpu::Backends::GL],
    }
}

/// The first adapter the backends offer, in order.
fn find_adapter(order: &[wgpu::Backends]) -> Result<wgpu::Adapter, RenderError> {
    let mut failures = Vec::new();
    for &backends in order {
        let mut desc = wgpu::InstanceDescriptor::new_without_display_handle();
        desc.backends = backends;
        let instance = wgpu::Instance::new(desc);
        match pollster::block_on(instance.request_adapter(&wgpu::RequestAdapterOptions {
            power_preference: wgpu::PowerPreference::HighPerformance,
            force_fallback_adapter: false,
            compatible_surface: None,
            ..Default::default()
        })) {
            Ok(adapter) => return Ok(adapter),
            Err(e) => failures.push(format!("{backends:?}: {e}")),
        }
    }
    Err(RenderError::NoAdapter(format!(
        "no adapter ({}); on a machine without a GPU install Mesa's lavapipe \
         (apt-get install mesa-vulkan-drivers) or choose sensor.renderer = cpu",
        failures.join("; ")
    )))
}

/// An error's causes: wgpu's own message is only "Validation Error", and its sources say
/// what failed ("Format R32Float is not renderable").
fn error_text(e: &wgpu::Error) -> String {
    let mut causes = Vec::new();
    let mut source = std::error::Error::source(e);
    while let Some(s) = source {
        causes.push(s.to_string());
        source = s.source();
    }
    if causes.is_empty() {
        e.to_string()
    } else {
        causes.join(": ")
    }
}

/// The scene's triangles as de-indexed vertices, and their count.
fn upload_mesh(device: &wgpu::Device, scene: &Scene) -> Result<(wgpu::Buffer, u32), RenderError> {
    let mut mesh: Vec<Vertex> = Vec::with_capacity(scene.mesh.triangles.len() * 3);
    for (i, shade) in shades(scene).iter().enumerate() {
        let c = shade.flat;
        for (p, uv) in scene.mesh.corners(i).iter().zip(scene.mesh.uvs[i]) {
            mesh.push(Vertex {
                position: [p.x, p.y, p.z],
                colour: [c[0], c[1], c[2], 255],
                uv,
                tint: shade.tint,
                texture: scene.mesh.texture_ids[i],
            });
        }
    }
    let vertex_count = u32::try_from(mesh.len())
        .map_err(|_| RenderError::Device(format!("{} vertices are too many", mesh.len())))?;
    if mesh.is_empty() {
        // A zero-sized vertex buffer is not allowed; nothing is drawn from this one.
        mesh.push(bytemuck::Zeroable::zeroed());
    }
    let vertices = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
        label: Some("scene mesh"),
        contents: bytemuck::cast_slice(&mesh),
        usage: wgpu::BufferUsages::VERTEX,
    });
    Ok((vertices, vertex_count))
}

/// The view uniform and the texture atlas, bound as the shader's group 0; refused when the
/// atlas is over the adapter's storage buffer limit.
fn bindings(
    device: &wgpu::Device,
    scene: &Scene,
    adapter: &str,
) -> Result<(wgpu::BindGroupLayout, wgpu::BindGroup, wgpu::Buffer), RenderError> {
    let (texels, infos) = atlas(&scene.mesh.textures);
    let atlas_bytes = std::mem::size_of_val(texels.as_slice()) as u64;
    let limit = device.limits().max_storage_buffer_binding_size;
    if atlas_bytes > limit {
        return Err(RenderError::Device(format!(
            "{}: its textures take {atlas_bytes} bytes, over {}'s storage buffer limit of {limit}",
            scene.name, adapter
        )));
    }
    let storage = |label, contents: &[u8]| {
        device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some(label),
            contents,
            usage: wgpu::BufferUsages::STORAGE,
        })
    };
    let texel_buffer = storage("texture atlas", bytemuck::cast_slice(&texels));
    let info_buffer = storage("texture infos", bytemuck::cast_slice(&infos));
    let uniform = device.create_buffer(&wgpu::BufferDescriptor {
        label: Some("view"),
        size: std::mem::size_of::<ViewUniform>() as u64,
        usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
        mapped_at_creation: false,
    });
    let entry = |binding, ty| wgpu::BindGroupLayoutEntry {
        binding,
        visibility: wgpu::ShaderStages::VERTEX_FRAGMENT,
        ty: wgpu::BindingType::Buffer {
            ty,
            has_dynamic_offset: false,
            min_binding_size: None,
        },
        count: None,
    };
    let read_only = wgpu::BufferBindingType::Storage { read_only: true };
    let layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
        label: Some("view and textures"),
        entries: &[
            entry(0, wgpu::BufferBindingType::Uniform),
            entry(1, read_only),
            entry(2, read_only),
        ],
    });
    let bind_group = device.create_bind_group(&wgpu::BindGroupDescriptor {
        label: Some("view and textures"),
        layout: &layout,
        entries: &[
            wgpu::BindGroupEntry {
                binding: 0,
                resource: uniform.as_entire_binding(),
            },
            wgpu::BindGroupEntry {
                binding: 1,
                resource: texel_buffer.as_entire_binding(),
            },
            wgpu::BindGroupEntry {
                binding: 2,
                resource: info_buffer.as_entire_binding(),
            },
        ],
    });
    Ok((layout, bind_group, uniform))
}

/// The render pipeline: `render.wgsl` into the colour and linear depth targets, reversed
/// depth test, no culling.
fn pipeline(device: &wgpu::Device, layout: &wgpu::BindGroupLayout) -> wgpu::RenderPipeline {
    let shader = device.create_shader_module(wgpu::ShaderModuleDescriptor {
        label: Some("render.wgsl"),
        source: wgpu::ShaderSource::Wgsl(include_str!("render.wgsl").into()),
    });
    let pipeline_layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
        label: Some("sensor"),
        bind_group_layouts: &[Some(layout)],
        immediate_size: 0,
    });
    let target = |format| {
        Some(wgpu::ColorTargetState {
            format,
            blend: None,
            write_mask: wgpu::ColorWrites::ALL,
        })
    };
    device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
        label: Some("sensor"),
        layout: Some(&pipeline_layout),
        vertex: wgpu::VertexState {
            module: &shader,
            entry_point: Some("vs_main"),
            compilation_options: Default::default(),
            buffers: &[Some(wgpu::VertexBufferLayout {
                array_stride: std::mem::size_of::<Vertex>() as u64,
                step_mode: wgpu::VertexStepMode::Vertex,
                attributes: &wgpu::vertex_attr_array![
                    0 => Float32x3, 1 => Unorm8x4, 2 => Float32x2, 3 => Float32x3, 4 => Uint32
                ],
            })],
        },
        primitive: wgpu::PrimitiveState {
            cull_mode: None,
            ..Default::default()
        },
        depth_stencil: Some(wgpu::DepthStencilState {
            format: DEPTH_FORMAT,
            depth_write_enabled: Some(true),
            depth_compare: Some(wgpu::CompareFunction::Greater),
            stencil: Default::default(),
            bias: Default::default(),
        }),
        multisample: Default::default(),
        fragment: Some(wgpu::FragmentState {
            module: &shader,
            entry_point: Some("fs_main"),
            compilation_options: Default::default(),
            targets: &[target(COLOUR_FORMAT), target(DEPTH_OUT_FORMAT)],
        }),
        multiview_mask: None,
        cache: None,
    })
}

/// A render target the camera's size.
fn target(
    device: &wgpu::Device,
    camera: &Camera,
    label: &str,
    format: wgpu::TextureFormat,
    usage: wgpu::TextureUsages,
) -> wgpu::Texture {
    device.create_texture(&wgpu::TextureDescriptor {
        label: Some(label),
        size: wgpu::Extent3d {
            width: camera.width,
            height: camera.height,
            depth_or_array_layers: 1,
        },
        mip_level_count: 1,
        sample_count: 1,
        dimension: wgpu::TextureDimension::D2,
        format,
        usage,
        view_formats: &[],
    })
}

/// A mappable buffer for one target's frame, `row_bytes` a row.
fn readback_buffer(
    device: &wgpu::Device,
    camera: &Camera,
    row_bytes: u32,
    label: &str,
) -> wgpu::Buffer {
    device.create_buffer(&wgpu::BufferDescriptor {
        label: Some(label),
        size: u64::from(row_bytes) * u64::from(camera.height),
        usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
        mapped_at_creation: false,
    })
}

impl GpuRenderer {
    /// Opens an adapter the choice allows and uploads `scene` to it.
    pub fn new(
        scene: &Scene,
        camera: Camera,
        choice: WgpuBackend,
        reason: &str,
    ) -> Result<Self, RenderError> {
        let adapter = find_adapter(&backend_order(choice))?;
        let adapter_info = adapter.get_info();
        let (device, queue) = pollster::block_on(adapter.request_device(&wgpu::DeviceDescriptor {
            label: Some("robovln sensor"),
            required_limits: adapter.limits(),
            ..Default::default()
        }))
        .map_err(|e| RenderError::NoAdapter(format!("{}: no device: {e}", adapter_info.name)))?;
        // wgpu's default answer to an error outside a scope is a panic. Every call here and in
        // `render` runs inside one and reports its error; this only logs what escapes them.
        device.on_uncaptured_error(Arc::new(|e| tracing::error!("wgpu: {e}")));
        // An adapter can exist and still refuse this pipeline (GL on llvmpipe, without Mesa's
        // Vulkan driver, does): that is an error `auto` falls back from, not a panic.
        let scope = device.push_error_scope(wgpu::ErrorFilter::Validation);

        let (vertices, vertex_count) = upload_mesh(&device, scene)?;
        let (layout, bind_group, uniform) = bindings(&device, scene, &adapter_info.name)?;
        let pipeline = pipeline(&device, &layout);

        let texture = |label, format, usage| target(&device, &camera, label, format, usage);
        let readable = wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::COPY_SRC;
        let colour = texture("colour", COLOUR_FORMAT, readable);
        let depth_out = texture("linear depth", DEPTH_OUT_FORMAT, readable);
        let depth = texture(
            "depth test",
            DEPTH_FORMAT,
            wgpu::TextureUsages::RENDER_ATTACHMENT,
        )
        .create_view(&Default::default());
        // Both targets hold 4 bytes a pixel, so one row pitch serves both.
        let row_bytes = (camera.width * 4).div_ceil(ROW_ALIGN) * ROW_ALIGN;
        let readback = |label| readback_buffer(&device, &camera, row_bytes, label);
        if let Some(e) = pollster::block_on(scope.pop()) {
            return Err(RenderError::NoAdapter(format!(
                "{} ({:?}) cannot build the sensor's pipeline: {}",
                adapter_info.name,
                adapter_info.backend,
                error_text(&e)
            )));
        }
        let info = RendererInfo {
            backend: "wgpu",
            device: format!(
                "{} ({:?}, {:?}, {} {})",
                adapter_info.name,
                adapter_info.backend,
                adapter_info.device_type,
                adapter_info.driver,
                adapter_info.driver_info
            ),
            reason: reason.to_string(),
        };
        Ok(Self {
            colour_view: colour.create_view(&Default::default()),
            depth_out_view: depth_out.create_view(&Default::default()),
            colour_readback: readback("colour readback"),
            depth_readback: readback("depth readback"),
            camera,
            device,
            queue,
            pipeline,
            bind_group,
            uniform,
            vertices,
            vertex_count,
            colour,
            depth_out,
            depth,
            row_bytes,
            mapped: Arc::new(AtomicU8::new(0)),
            info,
        })
    }

    fn view_uniform(&self, view: &View) -> ViewUniform {
        let v4 = |v: [f64; 3]| [v[0] as f32, v[1] as f32, v[2] as f32, 0.0];
        let cam = &self.camera;
        let f = cam.focal_px();
        ViewUniform([
            v4([view.eye.x, view.eye.y, view.eye.z]),
            v4(view.forward.into()),
            v4((-view.left).into()),
            v4(view.up.into()),
            [
                (f / (f64::from(cam.width) / 2.0)) as f32,
                (f / (f64::from(cam.height) / 2.0)) as f32,
                NEAR_M,
                0.0,
            ],
            [cam.depth_min_m as f32, cam.depth_max_m as f32, 0.0, 0.0],
        ])
    }

    /// Records the render pass: colour and depth cleared, the scene drawn.
    fn draw_pass(&self, encoder: &mut wgpu::CommandEncoder) {
        let clear = |view, c: wgpu::Color| {
            Some(wgpu::RenderPassColorAttachment {
                view,
                depth_slice: None,
                resolve_target: None,
                ops: wgpu::Operations {
                    load: wgpu::LoadOp::Clear(c),
                    store: wgpu::StoreOp::Store,
                },
            })
        };
        let far = wgpu::Color {
            r: self.camera.depth_max_m,
            g: 0.0,
            b: 0.0,
            a: 0.0,
        };
        let mut pass = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
            label: Some("frame"),
            color_attachments: &[
                clear(&self.colour_view, wgpu::Color::BLACK),
                clear(&self.depth_out_view, far),
            ],
            depth_stencil_attachment: Some(wgpu::RenderPassDepthStencilAttachment {
                view: &self.depth,
                depth_ops: Some(wgpu::Operations {
                    load: wgpu::LoadOp::Clear(0.0),
                    store: wgpu::StoreOp::Discard,
                }),
                stencil_ops: None,
            }),
            timestamp_writes: None,
            occlusion_query_set: None,
            multiview_mask: None,
        });
        pass.set_pipeline(&self.pipeline);
        pass.set_bind_group(0, &self.bind_group, &[]);
        pass.set_vertex_buffer(0, self.vertices.slice(..));
        pass.draw(0..self.vertex_count, 0..1);
    }

    /// Copies the mapped read-back buffers into the frame, row by row past the row padding.
    fn read_frame(&self, frame: &mut Frame<'_>) -> Result<(), RenderError> {
        let (w, h) = (self.camera.width as usize, self.camera.height as usize);
        let pitch = self.row_bytes as usize;
        let colour = self
            .colour_readback
            .get_mapped_range(..)
            .map_err(|e| RenderError::Device(e.to_string()))?;
        for y in 0..h {
            let row = &colour[y * pitch..y * pitch + w * 4];
            for (x, px) in row.chunks_exact(4).enumerate() {
                frame.rgb[(y * w + x) * 3..(y * w + x) * 3 + 3].copy_from_slice(&px[..3]);
            }
        }
        let depth = self
            .depth_readback
            .get_mapped_range(..)
            .map_err(|e| RenderError::Device(e.to_string()))?;
        for y in 0..h {
            let row = &depth[y * pitch..y * pitch + w * 4];
            for (x, px) in row.chunks_exact(4).enumerate() {
                frame.depth[y * w + x] = f32::from_le_bytes([px[0], px[1], px[2], px[3]]);
            }
        }
        Ok(())
    }

    fn copy_back(
        &self,
        encoder: &mut wgpu::CommandEncoder,
        texture: &wgpu::Texture,
        buffer: &wgpu::Buffer,
    ) {
        encoder.copy_texture_to_buffer(
            wgpu::TexelCopyTextureInfo {
                texture,
                mip_level: 0,
                origin: wgpu::Origin3d::ZERO,
                aspect: wgpu::TextureAspect::All,
            },
            wgpu::TexelCopyBufferInfo {
                buffer,
                layout: wgpu::TexelCopyBufferLayout {
                    offset: 0,
                    bytes_per_row: Some(self.row_bytes),
                    rows_per_image: Some(self.camera.height),
                },
            },
            wgpu::Extent3d {
                width: self.camera.width,
                height: self.camera.height,
                depth_or_array_layers: 1,
            },
        );
    }
}

impl Renderer for GpuRenderer {
    fn camera(&self) -> &Camera {
        &self.camera
    }

    fn render(&mut self, view: &View, frame: &mut Frame<'_>) -> Result<(), RenderError> {
        frame.fits(&self.camera)?;
        let scope = self.device.push_error_scope(wgpu::ErrorFilter::Validation);
        self.queue.write_buffer(
            &self.uniform,
            0,
            bytemuck::bytes_of(&self.view_uniform(view)),
        );
        let mut encoder = self
            .device
            .create_command_encoder(&wgpu::CommandEncoderDescriptor {
                label: Some("frame"),
            });
        self.draw_pass(&mut encoder);
        self.copy_back(&mut encoder, &self.colour, &self.colour_readback);
        self.copy_back(&mut encoder, &self.depth_out, &self.depth_readback);
        let submission = self.queue.submit([encoder.finish()]);
        if let Some(e) = pollster::block_on(scope.pop()) {
            return Err(RenderError::Device(error_text(&e)));
        }

        self.mapped.store(0, Ordering::Release);
        for (buffer, bit) in [(&self.colour_readback, 1u8), (&self.depth_readback, 2u8)] {
            let mapped = Arc::clone(&self.mapped);
            buffer.map_async(wgpu::MapMode::Read, .., move |r| {
                mapped.fetch_or(if r.is_ok() { bit } else { 0x80 }, Ordering::AcqRel);
            });
        }
        self.device
            .poll(wgpu::PollType::Wait {
                submission_index: Some(submission),
                timeout: None,
            })
            .map_err(|e| RenderError::Device(e.to_string()))?;
        if self.mapped.load(Ordering::Acquire) != 3 {
            return Err(RenderError::Device("reading the frame back failed".into()));
        }

        self.read_frame(frame)?;
        self.colour_readback.unmap();
        self.depth_readback.unmap();
        Ok(())
    }

    fn info(&self) -> &RendererInfo {
        &self.info
    }
}

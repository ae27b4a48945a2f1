//! Presenting a traced frame (`shaders/view_present.wgsl`: mean, tone map, sRGB) into a
//! texture, and screenshots: the texture copied to a buffer in the frame's own submission,
//! read back and written as a PNG.

use std::path::Path;

use anyhow::{Context, Result, bail};
use raypack::gpu::GpuContext;
use raypack::path::tonemap::{Curve, ToneMap};

use super::trace::Shown;

/// `shaders/view_present.wgsl`, then the `PathPixel` it reads (`shaders/path_pixel.wgsl`).
pub const SHADER: &str = concat!(
    include_str!("../../../../shaders/view_present.wgsl"),
    include_str!("../../../../shaders/path_pixel.wgsl"),
);

/// The formats the present pass writes, in order of preference: 8-bit, so that a screenshot
/// is the bytes on screen; linear first, so that the shader encodes sRGB exactly as
/// `raypack render` does.
pub const FORMATS: [wgpu::TextureFormat; 4] = [
    wgpu::TextureFormat::Bgra8Unorm,
    wgpu::TextureFormat::Rgba8Unorm,
    wgpu::TextureFormat::Bgra8UnormSrgb,
    wgpu::TextureFormat::Rgba8UnormSrgb,
];

/// `Display` of the shader. `repr(C)`, `Pod`, 32 bytes.
#[repr(C)]
#[derive(Clone, Copy, Debug, bytemuck::Pod, bytemuck::Zeroable)]
struct Display {
    width: u32,
    height: u32,
    target_width: u32,
    target_height: u32,
    scale: f32,
    gain: f32,
    curve: u32,
    encode_srgb: u32,
}

/// The present pipeline for one target format.
#[derive(Debug)]
pub struct Presenter {
    pipeline: wgpu::RenderPipeline,
    uniform: wgpu::Buffer,
    format: wgpu::TextureFormat,
}

impl Presenter {
    pub fn new(device: &wgpu::Device, format: wgpu::TextureFormat) -> Result<Self> {
        if !FORMATS.contains(&format) {
            bail!("the present pass writes {FORMATS:?}, not {format:?}");
        }
        let module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some("raypack view present"),
            source: wgpu::ShaderSource::Wgsl(SHADER.into()),
        });
        let pipeline = device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
            label: Some("raypack view present"),
            layout: None,
            vertex: wgpu::VertexState {
                module: &module,
                entry_point: Some("present_vs"),
                compilation_options: Default::default(),
                buffers: &[],
            },
            fragment: Some(wgpu::FragmentState {
                module: &module,
                entry_point: Some("present_fs"),
                compilation_options: Default::default(),
                targets: &[Some(format.into())],
            }),
            primitive: Default::default(),
            depth_stencil: None,
            multisample: Default::default(),
            multiview_mask: None,
            cache: None,
        });
        let uniform = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("raypack view display"),
            size: size_of::<Display>() as u64,
            usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        Ok(Self {
            pipeline,
            uniform,
            format,
        })
    }

    /// Records the pass that draws `shown` with `tone` into `target` (of `size`).
    pub fn draw(
        &self,
        ctx: &GpuContext,
        enc: &mut wgpu::CommandEncoder,
        target: &wgpu::TextureView,
        size: (u32, u32),
        shown: &Shown,
        tone: ToneMap,
    ) {
        let display = Display {
            width: shown.width,
            height: shown.height,
            target_width: size.0,
            target_height: size.1,
            scale: shown.scale,
            gain: tone.exposure.exp2(),
            curve: match tone.curve {
                Curve::Aces => 0,
                Curve::Reinhard => 1,
                Curve::Clamp => 2,
            },
            encode_srgb: u32::from(!self.format.is_srgb()),
        };
        ctx.queue()
            .write_buffer(&self.uniform, 0, bytemuck::bytes_of(&display));
        let bind = ctx.device().create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("raypack view present"),
            layout: &self.pipeline.get_bind_group_layout(0),
            entries: &[
                wgpu::BindGroupEntry {
                    binding: 0,
                    resource: self.uniform.as_entire_binding(),
                },
                wgpu::BindGroupEntry {
                    binding: 1,
                    resource: shown.pixels.as_entire_binding(),
                },
            ],
        });
        let mut pass = enc.begin_render_pass(&wgpu::RenderPassDescriptor {
            label: Some("raypack view present"),
            color_attachments: &[Some(wgpu::RenderPassColorAttachment {
                view: target,
                depth_slice: None,
                resolve_target: None,
                ops: wgpu::Operations {
                    load: wgpu::LoadOp::Clear(wgpu::Color::BLACK),
                    store: wgpu::StoreOp::Store,
                },
            })],
            depth_stencil_attachment: None,
            timestamp_writes: None,
            occlusion_query_set: None,
            multiview_mask: None,
        });
        pass.set_pipeline(&self.pipeline);
        pass.set_bind_group(0, &bind, &[]);
        pass.draw(0..3, 0..1);
    }
}

/// A texture that the present pass draws into and that copies out: the offscreen target, and
/// the stand-in for a surface texture that cannot be copied from.
pub fn offscreen_texture(
    device: &wgpu::Device,
    format: wgpu::TextureFormat,
    (width, height): (u32, u32),
) -> wgpu::Texture {
    device.create_texture(&wgpu::TextureDescriptor {
        label: Some("raypack view target"),
        size: wgpu::Extent3d {
            width,
            height,
            depth_or_array_layers: 1,
        },
        mip_level_count: 1,
        sample_count: 1,
        dimension: wgpu::TextureDimension::D2,
        format,
        usage: wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::COPY_SRC,
        view_formats: &[],
    })
}

/// A texture's pixels on their way to the CPU: copied into a buffer by a command of the
/// frame's own encoder (so the bytes are those presented), read after the submission.
#[derive(Debug)]
pub struct Readback {
    buffer: wgpu::Buffer,
    width: u32,
    height: u32,
    row_bytes: u32,
    bgra: bool,
}

impl Readback {
    /// Records the copy of `texture` (8-bit RGBA or BGRA, `COPY_SRC`) into `enc`.
    pub fn record(
        device: &wgpu::Device,
        enc: &mut wgpu::CommandEncoder,
        texture: &wgpu::Texture,
    ) -> Self {
        let (width, height) = (texture.width(), texture.height());
        let row_bytes = (width * 4).next_multiple_of(wgpu::COPY_BYTES_PER_ROW_ALIGNMENT);
        let buffer = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("raypack view screenshot"),
            size: u64::from(row_bytes) * u64::from(height),
            usage: wgpu::BufferUsages::COPY_DST | wgpu::BufferUsages::COPY_SRC,
            mapped_at_creation: false,
        });
        enc.copy_texture_to_buffer(
            texture.as_image_copy(),
            wgpu::TexelCopyBufferInfo {
                buffer: &buffer,
                layout: wgpu::TexelCopyBufferLayout {
                    offset: 0,
                    bytes_per_row: Some(row_bytes),
                    rows_per_image: Some(height),
                },
            },
            texture.size(),
        );
        let bgra = matches!(
            texture.format(),
            wgpu::TextureFormat::Bgra8Unorm | wgpu::TextureFormat::Bgra8UnormSrgb
        );
        Self {
            buffer,
            width,
            height,
            row_bytes,
            bgra,
        }
    }

    /// The copied pixels as tightly packed 8-bit RGB, top row first (after the submission
    /// that holds the copy).
    pub fn rgb8(&self, ctx: &GpuContext) -> Result<Vec<u8>> {
        let bytes = ctx
            .read_buffer(&self.buffer, self.buffer.size())
            .context("reading the screenshot back")?;
        let mut rgb = Vec::with_capacity((self.width * self.height * 3) as usize);
        for row in bytes.chunks_exact(self.row_bytes as usize) {
            for px in row[..(self.width * 4) as usize].chunks_exact(4) {
                if self.bgra {
                    rgb.extend([px[2], px[1], px[0]]);
                } else {
                    rgb.extend([px[0], px[1], px[2]]);
                }
            }
        }
        Ok(rgb)
    }

    /// Reads the pixels back and writes them to `path` as a PNG (atomically), refusing to
    /// replace any of `inputs`.
    pub fn save(&self, ctx: &GpuContext, path: &Path, inputs: &[std::path::PathBuf]) -> Result<()> {
        let rgb = self.rgb8(ctx)?;
        raypack::output::check_not_input(path, inputs)?;
        raypack::output::write_rgb8_png_atomically(path, &rgb, self.width, self.height)
            .map_err(|e| anyhow::anyhow!("cannot write {}: {e}", path.display()))
    }
}

/// Checks that a screenshot path is a PNG before any work is done.
pub fn check_screenshot_path(path: &Path) -> Result<()> {
    match raypack::output::Format::from_path(path)? {
        raypack::output::Format::Png => Ok(()),
        raypack::output::Format::Exr => {
            bail!(
                "screenshots are PNG (the presented 8-bit pixels): {}",
                path.display()
            )
        }
    }
}

#[cfg(test)]
mod tests {
    #[test]
    fn the_present_shader_validates() {
        let module = naga::front::wgsl::parse_str(super::SHADER).expect("view_present.wgsl parses");
        naga::valid::Validator::new(
            naga::valid::ValidationFlags::all(),
            naga::valid::Capabilities::empty(),
        )
        .validate(&module)
        .expect("view_present.wgsl validates");
    }
}

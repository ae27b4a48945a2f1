//! A kernel of one's own that traces through raypack: ambient occlusion of the Cornell box,
//! computed in a WGSL compute shader that calls `rp_intersect` for the camera ray and
//! `rp_occluded` for its AO rays (`Accel::wgsl_module`, concatenated with the kernel's source).
//!
//! `cargo run -p raypack --example custom_kernel [OUT.png] [SCENE]` (default: a temporary file,
//! `gen:cornell`).

use raypack::gpu::{Accel, AccelDesc, CameraParams, Geometry, GpuContext};
use wgpu::util::DeviceExt as _;

const KERNEL: &str = r#"
struct Camera { eye: vec3<f32>, width: u32, forward: vec3<f32>, height: u32,
                right: vec3<f32>, first_row: u32, up: vec3<f32>, full_height: u32 }
struct Params { samples: u32, radius: f32, eps: f32, pad: u32 }

@group(0) @binding(0) var<uniform> camera: Camera;
@group(0) @binding(1) var<uniform> params: Params;
@group(0) @binding(2) var<storage, read> normals: array<vec4<f32>>;
@group(0) @binding(3) var<storage, read_write> image: array<f32>;

fn hash(x: u32) -> u32 {
    var h = x * 747796405u + 2891336453u;
    h = ((h >> ((h >> 28u) + 4u)) ^ h) * 277803737u;
    return (h >> 22u) ^ h;
}

fn uniform01(s: ptr<function, u32>) -> f32 {
    *s = hash(*s);
    return f32(*s >> 8u) / 16777216.0;
}

@compute @workgroup_size(64)
fn ao(@builtin(global_invocation_id) id: vec3<u32>) {
    let i = id.x % camera.width;
    let j = id.x / camera.width;
    if j >= camera.height { return; }
    let sx = 2.0 * (f32(i) + 0.5) / f32(camera.width) - 1.0;
    let sy = 1.0 - 2.0 * (f32(j) + 0.5) / f32(camera.height);
    let d = normalize(camera.forward + sx * camera.right + sy * camera.up);
    let hit = rp_intersect(RpRay(camera.eye, 0.0, d, bitcast<f32>(0x7f800000u)));
    if hit.prim == rp_INVALID_PRIM {
        image[id.x] = 0.0;
        return;
    }
    var n = normals[hit.prim].xyz;
    if dot(n, d) > 0.0 { n = -n; }
    let p = camera.eye + hit.t * d + params.eps * n;
    // A frame around n, and cosine-weighted directions in it.
    let a = select(vec3<f32>(1.0, 0.0, 0.0), vec3<f32>(0.0, 1.0, 0.0), abs(n.x) > 0.9);
    let tx = normalize(cross(a, n));
    let ty = cross(n, tx);
    var seed = hash(id.x + 1u);
    var open = 0u;
    for (var k = 0u; k < params.samples; k += 1u) {
        let r = sqrt(uniform01(&seed));
        let phi = 6.2831853 * uniform01(&seed);
        let w = r * cos(phi) * tx + r * sin(phi) * ty + sqrt(max(0.0, 1.0 - r * r)) * n;
        if !rp_occluded(RpRay(p, 0.0, w, params.radius)) { open += 1u; }
    }
    image[id.x] = f32(open) / f32(params.samples);
}
"#;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let out = args
        .next()
        .map_or_else(|| std::env::temp_dir().join("raypack_ao.png"), Into::into);
    let spec = args.next().unwrap_or_else(|| "gen:cornell".into());
    let scene = raypack::scene::load(&spec)?;
    let positions: Vec<[f32; 3]> = scene.positions.iter().map(|p| p.to_array()).collect();
    let (width, height, samples) = (256u32, 256u32, 32u32);

    let ctx = GpuContext::new(&Default::default())?;
    let accel = Accel::new(
        &ctx,
        Geometry::Indexed {
            positions: &positions,
            indices: &scene.indices,
        },
        &AccelDesc::default(),
    )?;
    let module = accel.wgsl_module()?;
    let device = ctx.device();
    let shader = device.create_shader_module(wgpu::ShaderModuleDescriptor {
        label: Some("ao"),
        source: wgpu::ShaderSource::Wgsl(format!("{KERNEL}\n{}", module.source()).into()),
    });

    // The kernel's own data: camera, AO parameters, a normal per triangle, the image.
    let b = accel.bvh().bounds();
    let (lo, hi) = (b.min, b.max);
    let diag = (hi - lo).length();
    // In front of the box's open side (-z), looking in.
    let c = (lo + hi) * 0.5;
    let eye = c - glam::Vec3::Z * (1.4 * (hi.z - lo.z));
    let camera = CameraParams::look_at(eye, c, glam::Vec3::Y, 0.7, width, height);
    let params: [u32; 4] = [samples, (0.25 * diag).to_bits(), (1e-4 * diag).to_bits(), 0];
    let normals: Vec<[f32; 4]> = scene
        .indices
        .iter()
        .map(|t| {
            let [a, b, c] = t.map(|k| scene.positions[k as usize]);
            (b - a)
                .cross(c - a)
                .normalize_or_zero()
                .extend(0.0)
                .to_array()
        })
        .collect();
    let init = |contents: &[u8], usage| {
        device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: None,
            contents,
            usage,
        })
    };
    let cam_buf = init(bytemuck::bytes_of(&camera), wgpu::BufferUsages::UNIFORM);
    let par_buf = init(bytemuck::bytes_of(&params), wgpu::BufferUsages::UNIFORM);
    let nrm_buf = init(bytemuck::cast_slice(&normals), wgpu::BufferUsages::STORAGE);
    let pixels = u64::from(width * height);
    let img_buf = device.create_buffer(&wgpu::BufferDescriptor {
        label: Some("ao image"),
        size: pixels * 4,
        usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC,
        mapped_at_creation: false,
    });

    // The pipeline: the kernel's group 0, the accel's group at module.group().
    let entry = |binding, ty| wgpu::BindGroupLayoutEntry {
        binding,
        visibility: wgpu::ShaderStages::COMPUTE,
        ty: wgpu::BindingType::Buffer {
            ty,
            has_dynamic_offset: false,
            min_binding_size: None,
        },
        count: None,
    };
    let storage = |read_only| wgpu::BufferBindingType::Storage { read_only };
    let own_layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
        label: Some("ao data"),
        entries: &[
            entry(0, wgpu::BufferBindingType::Uniform),
            entry(1, wgpu::BufferBindingType::Uniform),
            entry(2, storage(true)),
            entry(3, storage(false)),
        ],
    });
    let mut groups = vec![None; module.group() as usize + 1];
    groups[0] = Some(&own_layout);
    groups[module.group() as usize] = Some(module.bind_group_layout());
    let layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
        label: Some("ao"),
        bind_group_layouts: &groups,
        immediate_size: 0,
    });
    let pipeline = device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
        label: Some("ao"),
        layout: Some(&layout),
        module: &shader,
        entry_point: Some("ao"),
        compilation_options: Default::default(),
        cache: None,
    });
    let own = device.create_bind_group(&wgpu::BindGroupDescriptor {
        label: Some("ao data"),
        layout: &own_layout,
        entries: &[&cam_buf, &par_buf, &nrm_buf, &img_buf]
            .iter()
            .enumerate()
            .map(|(k, b)| wgpu::BindGroupEntry {
                binding: k as u32,
                resource: b.as_entire_binding(),
            })
            .collect::<Vec<_>>(),
    });
    let accel_group = accel.bind_group(&module)?;
    let mut enc = device.create_command_encoder(&Default::default());
    {
        let mut pass = enc.begin_compute_pass(&Default::default());
        pass.set_pipeline(&pipeline);
        pass.set_bind_group(0, &own, &[]);
        pass.set_bind_group(module.group(), &accel_group, &[]);
        pass.dispatch_workgroups(pixels.div_ceil(64) as u32, 1, 1);
    }
    ctx.queue().submit([enc.finish()]);
    // Kernel errors (a corrupt tree) surface here, not as a silently wrong image.
    accel.finish()?;

    let ao: Vec<f32> = bytemuck::pod_collect_to_vec(&ctx.read_buffer(&img_buf, pixels * 4)?);
    let gray: Vec<u8> = ao
        .iter()
        .map(|&v| (v.sqrt() * 255.0).round() as u8)
        .collect();
    image::GrayImage::from_raw(width, height, gray)
        .ok_or("image size")?
        .save(&out)?;
    let open = ao.iter().filter(|&&v| v > 0.0).count();
    println!(
        "{} ({width}×{height}, {samples} AO rays a pixel, {open} pixels lit) -> {}",
        scene.name,
        out.display()
    );
    Ok(())
}

//! `Accel`: the same answers on the CPU and the GPU in every layout, before and after a refit
//! and a rebuild; the WGSL module inside a caller's kernel gives the batch API's hits bit for
//! bit, and a caller's hit filter decides which hits count as the CPU's filtered traversal
//! does; kernel errors reach `finish()` or the next query, never lost.

use glam::Vec3;
use raypack_bvh::compare::compare_hits;
use raypack_bvh::traverse::{AnyHit, intersect_filtered};
use raypack_bvh::{BuildConfig, Bvh, Hit, Ray, build_triangles};
use raypack_gpu::{
    Accel, AccelDesc, AccelModule, Geometry, GpuContext, GpuError, Layout, ModuleOptions,
    SceneOptions, SceneUpdate, TraceOptions, occlusion_words,
};
use raypack_testkit::{Rng, bounds, camera_rays, random_rays, soup};
use wgpu::util::DeviceExt as _;

const LAYOUTS: [Layout; 5] = [
    Layout::Triangles,
    Layout::Indexed,
    Layout::Wide,
    Layout::Cwbvh,
    Layout::CwbvhIndexed,
];

/// A soup as an indexed mesh (each triangle's three vertices in a row).
fn mesh(n: usize, seed: u64) -> (Vec<[f32; 3]>, Vec<[u32; 3]>) {
    let tris = soup(n, 1.0, &mut Rng::new(seed));
    let positions = tris.iter().flatten().map(|v| v.to_array()).collect();
    let indices = (0..n as u32)
        .map(|t| [3 * t, 3 * t + 1, 3 * t + 2])
        .collect();
    (positions, indices)
}

fn tris_of(p: &[[f32; 3]], i: &[[u32; 3]]) -> Vec<[Vec3; 3]> {
    i.iter()
        .map(|t| t.map(|k| Vec3::from_array(p[k as usize])))
        .collect()
}

fn rays_for(positions: &[[f32; 3]], seed: u64) -> Vec<Ray> {
    let tris: Vec<[Vec3; 3]> = positions
        .chunks_exact(3)
        .map(|p| [0, 1, 2].map(|k| Vec3::from_array(p[k])))
        .collect();
    let b = bounds(&tris);
    let mut rays = camera_rays(b, 16, 16);
    rays.extend(random_rays(b, 256, &mut Rng::new(seed)));
    rays
}

fn geometry<'a>(p: &'a [[f32; 3]], i: &'a [[u32; 3]]) -> Geometry<'a> {
    Geometry::Indexed {
        positions: p,
        indices: i,
    }
}

/// GPU and CPU answers agree (`compare_hits`: same triangle or a tie) and occlusion matches.
fn assert_agree(gpu: &Accel, cpu: &Accel, tris: &[[Vec3; 3]], rays: &[Ray], what: &str) {
    let g = gpu.intersect(rays).expect("gpu intersect");
    let c = cpu.intersect(rays).expect("cpu intersect");
    let cmp = compare_hits(rays, &g, &c, tris);
    assert!(cmp.ok(), "{what}: {cmp:?}");
    assert!(
        g.iter().filter(|h| h.is_hit()).count() > rays.len() / 10,
        "{what}"
    );
    let go = gpu.occluded(rays).expect("gpu occluded");
    let co = cpu.occluded(rays).expect("cpu occluded");
    let differ = go.iter().zip(&co).filter(|(a, b)| a != b).count();
    assert!(
        differ <= rays.len() / 200,
        "{what}: {differ} occlusions differ"
    );
}

#[test]
fn every_layout_agrees_with_the_cpu_through_refit_and_rebuild() {
    let Some((ctx, _lock)) = raypack_testkit::gpu::gpu() else {
        return;
    };
    let (mut p, i) = mesh(400, 5);
    let rays = rays_for(&p, 6);
    for layout in LAYOUTS {
        let desc = AccelDesc {
            layout,
            ..AccelDesc::default()
        };
        let mut gpu = Accel::new(ctx, geometry(&p, &i), &desc).expect("gpu accel");
        let mut cpu = Accel::new_cpu(geometry(&p, &i), &desc).expect("cpu accel");
        assert_agree(&gpu, &cpu, &tris_of(&p, &i), &rays, &format!("{layout:?}"));
        // The compressed layouts' CPU traversal (their own tree) equals the binary tree's.
        let binary = Accel::new_cpu(geometry(&p, &i), &AccelDesc::default()).expect("binary");
        let cmp = compare_hits(
            &rays,
            &cpu.intersect(&rays).expect("cpu"),
            &binary.intersect(&rays).expect("binary"),
            &tris_of(&p, &i),
        );
        assert!(cmp.ok(), "{layout:?} against the binary tree: {cmp:?}");
        let cw_nodes = gpu.cwbvh().map(|c| c.nodes.len());
        // Every vertex moves: a refit keeps the topology, the boxes follow.
        let moved: Vec<[f32; 3]> = p
            .iter()
            .enumerate()
            .map(|(k, v)| [v[0] + 0.02 * (k % 7) as f32, v[1] * 0.9, v[2]])
            .collect();
        let kind = gpu.refit(&moved).expect("gpu refit");
        cpu.refit(&moved).expect("cpu refit");
        // A compressed tree is refitted over its own topology and written in place.
        if let (Some(before), Some(after)) = (cw_nodes, gpu.cwbvh().map(|c| c.nodes.len())) {
            assert_eq!(before, after, "{layout:?}: a refit keeps the nodes");
            assert_eq!(kind, SceneUpdate::InPlace, "{layout:?} refit");
        }
        let t = tris_of(&moved, &i);
        assert_agree(&gpu, &cpu, &t, &rays, &format!("{layout:?} refitted"));
        gpu.rebuild().expect("gpu rebuild");
        cpu.rebuild().expect("cpu rebuild");
        assert_agree(&gpu, &cpu, &t, &rays, &format!("{layout:?} rebuilt"));
        p.clone_from(&moved);
        // Flat triangles take the same path.
        let flat: Vec<[[f32; 3]; 3]> = i.iter().map(|t| t.map(|k| p[k as usize])).collect();
        let f = Accel::new(ctx, Geometry::Triangles(&flat), &desc).expect("flat accel");
        assert_agree(&f, &cpu, &t, &rays, &format!("{layout:?} flat"));
    }
}

/// Runs a caller's kernel that calls `rp_intersect` and `rp_occluded` for every ray.
fn user_kernel(
    ctx: &GpuContext,
    accel: &Accel,
    module: &AccelModule,
    rays: &[Ray],
) -> (Vec<Hit>, Vec<bool>) {
    user_kernel_with(ctx, accel, module, rays, "")
}

/// [`user_kernel`] with `more` WGSL of the caller's (its hit filter) in the source.
fn user_kernel_with(
    ctx: &GpuContext,
    accel: &Accel,
    module: &AccelModule,
    rays: &[Ray],
    more: &str,
) -> (Vec<Hit>, Vec<bool>) {
    let src = format!(
        "{more}\n{}\n{}",
        "@group(0) @binding(0) var<storage, read> rays_in: array<RpRay>;
@group(0) @binding(1) var<storage, read_write> hits_out: array<RpHit>;
@group(0) @binding(2) var<storage, read_write> occ_out: array<u32>;
@compute @workgroup_size(64)
fn main(@builtin(global_invocation_id) id: vec3<u32>) {
    let i = id.x;
    if i >= arrayLength(&rays_in) { return; }
    hits_out[i] = rp_intersect(rays_in[i]);
    occ_out[i] = select(0u, 1u, rp_occluded(rays_in[i]));
}",
        module.source()
    );
    let accel_bg = accel.bind_group(module).expect("accel bind group");
    let out = raypack_testkit::gpu::run_user_kernel(
        ctx,
        &src,
        module.group(),
        module.bind_group_layout(),
        &accel_bg,
        rays,
        &[4, 1],
    );
    let h: Vec<Hit> = bytemuck::cast_slice(&out[0]).to_vec();
    (h, out[1].iter().map(|&b| b == 1).collect())
}

fn bits(hits: &[Hit]) -> Vec<[u32; 4]> {
    hits.iter()
        .map(|h| [h.t.to_bits(), h.prim, h.u.to_bits(), h.v.to_bits()])
        .collect()
}

#[test]
fn the_wgsl_module_in_a_callers_kernel_gives_the_batch_hits_bit_for_bit() {
    let Some((ctx, _lock)) = raypack_testkit::gpu::gpu() else {
        return;
    };
    let (p, i) = mesh(500, 7);
    let rays = rays_for(&p, 8);
    let cases = [
        (Layout::Triangles, TraceOptions::standard(), None),
        (Layout::Indexed, TraceOptions::watertight(), None),
        (Layout::Wide, TraceOptions::robust(), None),
        (Layout::Cwbvh, TraceOptions::standard(), None),
        (Layout::CwbvhIndexed, TraceOptions::robust(), None),
        // Arrays split over several bindings (the chunk loaders).
        (Layout::Triangles, TraceOptions::standard(), Some(6144)),
        (Layout::Wide, TraceOptions::standard(), Some(6144)),
        (Layout::Cwbvh, TraceOptions::watertight(), Some(6400)),
    ];
    for (layout, options, chunk) in cases {
        let desc = AccelDesc {
            layout,
            options,
            scene: SceneOptions {
                max_chunk_bytes: chunk,
                ..SceneOptions::default()
            },
            ..AccelDesc::default()
        };
        let accel = Accel::new(ctx, geometry(&p, &i), &desc).expect("accel");
        let module = accel.wgsl_module().expect("module");
        let what = format!("{layout:?} {options:?} chunk {chunk:?}");
        let (hits, occ) = user_kernel(ctx, &accel, &module, &rays);
        accel.finish().expect("no kernel error");
        assert_eq!(
            bits(&hits),
            bits(&accel.intersect(&rays).expect("batch")),
            "{what}"
        );
        assert_eq!(occ, accel.occluded(&rays).expect("batch"), "{what}");
        assert!(hits.iter().any(Hit::is_hit), "{what}");
    }
}

#[test]
fn a_callers_hit_filter_decides_which_hits_count() {
    let Some((ctx, _lock)) = raypack_testkit::gpu::gpu() else {
        return;
    };
    let (p, i) = mesh(500, 11);
    let rays = rays_for(&p, 12);
    let tris = tris_of(&p, &i);
    // Robust mode: the GPU's barycentrics equal the CPU's, so the filter decides alike.
    let options = TraceOptions::robust();
    let keep = |prim: u32, u: f32, v: f32| prim.is_multiple_of(2) || u + v < 0.5;
    let filter = "fn rp_filter(prim: u32, u: f32, v: f32) -> bool {
    return prim % 2u == 0u || u + v < 0.5;
}";
    let bvh = build_triangles(&tris, &BuildConfig::balanced());
    let want = intersect_filtered(&bvh, &tris, &rays, &options, &keep);
    let want_any = intersect_filtered(&bvh, &tris, &rays, &AnyHit(options), &keep);
    let unfiltered = raypack_bvh::traverse::intersect(&bvh, &tris, &rays, &options);
    let rejected = unfiltered
        .iter()
        .zip(&want)
        .filter(|(a, b)| a.prim != b.prim);
    assert!(rejected.count() > rays.len() / 20, "the filter must matter");
    let opts = ModuleOptions {
        filter: true,
        ..ModuleOptions::default()
    };
    for layout in LAYOUTS {
        let desc = AccelDesc {
            layout,
            options,
            ..AccelDesc::default()
        };
        let accel = Accel::new(ctx, geometry(&p, &i), &desc).expect("accel");
        let module = accel.wgsl_module_with(&opts).expect("filtered module");
        let (hits, occ) = user_kernel_with(ctx, &accel, &module, &rays, filter);
        accel.finish().expect("no kernel error");
        let cmp = compare_hits(&rays, &hits, &want, &tris);
        assert!(cmp.ok(), "{layout:?}: {cmp:?}");
        let differ = occ.iter().zip(&want_any).filter(|(a, b)| a != b).count();
        assert_eq!(differ, 0, "{layout:?}: occlusion");
    }
}

#[test]
fn a_module_goes_stale_when_a_rebuild_deepens_the_tree() {
    let Some((ctx, _lock)) = raypack_testkit::gpu::gpu() else {
        return;
    };
    let (p, i) = mesh(256, 9);
    let mut accel = Accel::new(ctx, geometry(&p, &i), &AccelDesc::default()).expect("accel");
    let module = accel.wgsl_module().expect("module");
    // Triangles at distances 2^-k along x: every split peels one off, a deep chain.
    let chain: Vec<[f32; 3]> = p
        .chunks_exact(3)
        .enumerate()
        .flat_map(|(t, v)| {
            let x = 0.5f32.powi((t % 120) as i32);
            v.iter()
                .map(move |q| [x * (1.0 + 1e-3 * q[0]), x * q[1], x * q[2]])
                .collect::<Vec<_>>()
        })
        .collect();
    accel.refit(&chain).expect("refit");
    assert!(module.is_current(&accel), "a refit keeps the module");
    accel.rebuild().expect("rebuild");
    assert!(
        !module.is_current(&accel),
        "the deeper tree needs a larger stack"
    );
    assert!(matches!(
        accel.bind_group(&module),
        Err(GpuError::InvalidConfig { .. })
    ));
    let fresh = accel.wgsl_module().expect("module");
    let rays = rays_for(&chain, 10);
    let (hits, _) = user_kernel(ctx, &accel, &fresh, &rays);
    accel.finish().expect("no kernel error");
    assert_eq!(bits(&hits), bits(&accel.intersect(&rays).expect("batch")));
}

/// A tree with a cycle (node 1's children are the root's), uploaded unchecked.
fn cyclic(p: &[[f32; 3]], i: &[[u32; 3]], ctx: &GpuContext) -> Accel {
    let good = Accel::new_cpu(geometry(p, i), &AccelDesc::default()).expect("accel");
    let mut bvh: Bvh = good.bvh().clone();
    let root = bvh.nodes[0];
    assert!(!root.is_leaf());
    let c = root.left_or_first as usize;
    bvh.nodes[c].count = 0;
    bvh.nodes[c].left_or_first = root.left_or_first;
    let desc = AccelDesc {
        scene: SceneOptions {
            skip_structure_check: true,
            ..SceneOptions::default()
        },
        ..AccelDesc::default()
    };
    Accel::with_bvh(Some(ctx), geometry(p, i), bvh, &desc).expect("unchecked upload")
}

#[test]
fn kernel_errors_reach_finish_or_the_next_query() {
    let Some((ctx, _lock)) = raypack_testkit::gpu::gpu() else {
        return;
    };
    let (p, i) = mesh(64, 11);
    let rays = rays_for(&p, 12);
    let accel = cyclic(&p, &i, ctx);
    let device = ctx.device();
    let ray_buf = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
        label: None,
        contents: bytemuck::cast_slice(&rays),
        usage: wgpu::BufferUsages::STORAGE,
    });
    let hit_buf = device.create_buffer(&wgpu::BufferDescriptor {
        label: None,
        size: rays.len() as u64 * 16,
        usage: wgpu::BufferUsages::STORAGE,
        mapped_at_creation: false,
    });
    let record = || {
        let mut enc = device.create_command_encoder(&Default::default());
        accel
            .intersect_into(&ray_buf, &hit_buf, rays.len() as u32, &mut enc)
            .expect("record");
        ctx.queue().submit([enc.finish()]);
    };
    // finish() reports it, once.
    record();
    assert!(matches!(accel.finish(), Err(GpuError::IterationCap { .. })));
    accel.finish().expect("the status was cleared");
    // The any-hit recording reports through the same status.
    let bit_buf = device.create_buffer(&wgpu::BufferDescriptor {
        label: None,
        size: u64::from(occlusion_words(rays.len() as u32)) * 4,
        usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_DST,
        mapped_at_creation: false,
    });
    let mut enc = device.create_command_encoder(&Default::default());
    accel
        .occluded_into(&ray_buf, &bit_buf, rays.len() as u32, &mut enc)
        .expect("record any-hit");
    ctx.queue().submit([enc.finish()]);
    assert!(matches!(accel.finish(), Err(GpuError::IterationCap { .. })));
    // Without finish(), the next blocking query reports it.
    record();
    assert!(accel.intersect(&rays[..1]).is_err());
    // A user kernel's error reaches finish() too.
    let module = accel.wgsl_module().expect("module");
    let _ = user_kernel(ctx, &accel, &module, &rays);
    assert!(matches!(accel.finish(), Err(GpuError::IterationCap { .. })));
    // The blocking queries check every batch themselves.
    assert!(matches!(
        accel.occluded(&rays),
        Err(GpuError::IterationCap { .. })
    ));
    // And a CPU accel has no GPU buffers to record on.
    let cpu = Accel::new_cpu(geometry(&p, &i), &AccelDesc::default()).expect("cpu");
    let mut enc = device.create_command_encoder(&Default::default());
    assert!(cpu.intersect_into(&ray_buf, &hit_buf, 1, &mut enc).is_err());
    cpu.finish().expect("nothing to check on the CPU");
}

//! CPU traversal benches: Mrays/s of the reference traversal (single thread and all cores)
//! and of obvhs on the same rays, for the bunny with the peers' camera and random rays.

use criterion::{BenchmarkId, Criterion, Throughput, criterion_group, criterion_main};
use raypack::bvh::build::BuildConfig;
use raypack::bvh::traverse::{TraceOptions, TriangleTest, intersect};
use raypack::{CameraOverrides, PinholeCamera, Prepared};
use raypack_benches::{load, shared_scene};
use raypack_lab::reference::{ObvhsPreset, ObvhsReference};

fn traversal(c: &mut Criterion) {
    let scene = load(&shared_scene("stanford_bunny/stanford-bunny.obj"));
    let p = Prepared::new(scene, &BuildConfig::balanced());
    let cam = PinholeCamera::for_scene(&p.scene, &CameraOverrides::default());
    let (lo, hi) = p.scene.bounds().expect("bunny has bounds");
    let sets = [
        ("camera-512", cam.rays(512, 512)),
        (
            "random-256k",
            raypack::rays::random_rays(lo, hi, 1 << 18, 1),
        ),
    ];
    let reference = ObvhsReference::build(&p.tris, ObvhsPreset::Medium);
    let one = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .expect("thread pool");
    let mut g = c.benchmark_group("traverse/bunny");
    g.sample_size(10);
    for (name, rays) in &sets {
        g.throughput(Throughput::Elements(rays.len() as u64));
        for (label, test) in [
            ("standard", TriangleTest::Standard),
            ("watertight", TriangleTest::Watertight),
        ] {
            let opts = TraceOptions {
                test,
                ..TraceOptions::default()
            };
            g.bench_function(BenchmarkId::new(format!("raypack-{label}-1t"), name), |b| {
                b.iter(|| one.install(|| intersect(&p.bvh, &p.tris, rays, &opts)))
            });
        }
        g.bench_function(BenchmarkId::new("raypack-standard-all", name), |b| {
            b.iter(|| intersect(&p.bvh, &p.tris, rays, &TraceOptions::default()))
        });
        g.bench_function(BenchmarkId::new("obvhs-1t", name), |b| {
            b.iter(|| one.install(|| reference.intersect(rays)))
        });
    }
    g.finish();
}

criterion_group!(benches, traversal);
criterion_main!(benches);

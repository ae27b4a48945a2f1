//! Builder benches: each builder and preset on stanford_bunny, flight_helmet and a generated
//! 1M-triangle scene; single thread (the peers' setting) and all cores.

use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};
use raypack::bvh::build::{BuildConfig, Strategy, build_triangles};
use raypack_benches::{load, shared_scene};
use raypack_lab::reference::{ObvhsPreset, ObvhsReference};

fn scenes() -> Vec<(String, Vec<[glam::Vec3; 3]>)> {
    vec![
        (
            "bunny".into(),
            load(&shared_scene("stanford_bunny/stanford-bunny.obj")).triangles(),
        ),
        (
            "helmet".into(),
            load(&shared_scene("flight_helmet/FlightHelmet.gltf")).triangles(),
        ),
        (
            "soup-1m".into(),
            load("gen:soup:n=1000000,seed=1").triangles(),
        ),
    ]
}

fn builders(c: &mut Criterion) {
    let one = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .expect("thread pool");
    for (name, tris) in scenes() {
        let mut g = c.benchmark_group(format!("build/{name}"));
        g.sample_size(if tris.len() > 500_000 { 10 } else { 20 });
        let configs = [
            (
                "sweep",
                BuildConfig {
                    strategy: Strategy::SweepSah,
                    ..BuildConfig::quality()
                },
            ),
            (
                "binned1d",
                BuildConfig {
                    strategy: Strategy::Binned1d,
                    ..BuildConfig::balanced()
                },
            ),
            (
                "binned3d",
                BuildConfig {
                    strategy: Strategy::Binned3d,
                    ..BuildConfig::balanced()
                },
            ),
            ("fast", BuildConfig::fast()),
            ("balanced", BuildConfig::balanced()),
            ("quality", BuildConfig::quality()),
        ];
        for (label, cfg) in &configs {
            g.bench_function(BenchmarkId::new(*label, "1 thread"), |b| {
                b.iter(|| one.install(|| build_triangles(&tris, cfg)))
            });
            g.bench_function(BenchmarkId::new(*label, "all threads"), |b| {
                b.iter(|| build_triangles(&tris, cfg))
            });
        }
        for preset in [ObvhsPreset::Fastest, ObvhsPreset::Medium] {
            g.bench_function(BenchmarkId::new(preset.name(), "1 thread"), |b| {
                b.iter(|| ObvhsReference::build(&tris, preset))
            });
        }
        g.finish();
    }
}

criterion_group!(benches, builders);
criterion_main!(benches);

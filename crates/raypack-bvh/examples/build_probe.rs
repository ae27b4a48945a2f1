//! Builder probe: tree fingerprints, a build loop for a profiler, and quiet single-thread build
//! timings next to obvhs (the build-speed targets of benches/NOTES.md).
//!
//! ```text
//! cargo run --release -p raypack-bvh --example build_probe -- --hash
//!     # per shared scene and strategy: a fingerprint of the tree (nodes + primitive order),
//!     # SAH cost and quality; two builds with the same fingerprint are bit-identical
//! cargo run --release -p raypack-bvh --example build_probe -- --loop binned_3d 1
//!     # build the bunny N times, single thread (for `valgrind --tool=callgrind
//!     #   --toggle-collect='build_probe::build_once'`)
//! cargo run --release -p raypack-bvh --example build_probe -- --time 15
//!     # bunny, single thread: median and best of N builds per strategy, obvhs PLOC fastest
//!     # interleaved in the same rounds (its time gives the machine's scale)
//! ```

use std::time::Instant;

use raypack_bvh::{BuildConfig, Bvh, Strategy, build_triangles, quality_pct};
use raypack_testkit::{bunny, median, obvhs_triangles, readable_shared_meshes};

/// FNV-1a over the node array and the primitive order.
fn fingerprint(bvh: &Bvh) -> u64 {
    let mut h = 0xcbf2_9ce4_8422_2325u64;
    let mut eat = |bytes: &[u8]| {
        for &b in bytes {
            h ^= u64::from(b);
            h = h.wrapping_mul(0x0100_0000_01b3);
        }
    };
    eat(bytemuck::cast_slice(&bvh.nodes));
    eat(bytemuck::cast_slice(&bvh.prim_indices));
    h
}

/// One build, never inlined, so a profiler can count exactly it
/// (`--toggle-collect='build_probe::build_once'`).
#[inline(never)]
fn build_once(tris: &[[glam::Vec3; 3]], cfg: &BuildConfig) -> Bvh {
    build_triangles(tris, cfg)
}

fn strategy(name: Option<&String>) -> Strategy {
    name.and_then(|s| Strategy::from_name(s))
        .unwrap_or(Strategy::Binned3d)
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let pos = |name: &str| args.iter().position(|a| a == name);

    if let Some(i) = pos("--loop") {
        let tris = bunny();
        let s = strategy(args.get(i + 1));
        let n: usize = args.get(i + 2).and_then(|s| s.parse().ok()).unwrap_or(20);
        let cfg = BuildConfig::balanced().with_strategy(s).with_threads(1);
        let t = Instant::now();
        for _ in 0..n {
            std::hint::black_box(build_once(&tris, &cfg));
        }
        println!(
            "{s}: {:.2} ms per build",
            t.elapsed().as_secs_f64() * 1e3 / n.max(1) as f64
        );
        return;
    }

    if pos("--hash").is_some() {
        for (name, tris) in readable_shared_meshes() {
            let exact = build_triangles(&tris, &BuildConfig::quality().with_threads(1));
            let exact_cost = exact.sah_cost_default();
            for s in Strategy::ALL {
                let cfg = BuildConfig::balanced().with_strategy(s).with_threads(1);
                let bvh = build_triangles(&tris, &cfg);
                let two = build_triangles(&tris, &cfg.clone().with_threads(2));
                let cost = bvh.sah_cost_default();
                println!(
                    "{name:<24} {:<16} {:016x}{} SAH {cost:>9.4} quality {:>7.3} %",
                    s.name(),
                    fingerprint(&bvh),
                    if fingerprint(&two) == fingerprint(&bvh) {
                        ""
                    } else {
                        " (2 threads differ!)"
                    },
                    quality_pct(exact_cost, cost),
                );
            }
        }
        return;
    }

    if let Some(i) = pos("--time") {
        let rounds: usize = args.get(i + 1).and_then(|s| s.parse().ok()).unwrap_or(15);
        let tris = bunny();
        let otris = obvhs_triangles(&tris);
        let mut names: Vec<String> = Strategy::ALL.iter().map(|s| s.name().into()).collect();
        names.push("obvhs_ploc_fastest".into());
        let mut ms: Vec<Vec<f64>> = vec![Vec::new(); names.len()];
        for _ in 0..rounds {
            for (k, s) in Strategy::ALL.iter().enumerate() {
                let cfg = BuildConfig::balanced().with_strategy(*s).with_threads(1);
                let t = Instant::now();
                std::hint::black_box(build_triangles(&tris, &cfg));
                ms[k].push(t.elapsed().as_secs_f64() * 1e3);
            }
            let t = Instant::now();
            let mut d = std::time::Duration::ZERO;
            std::hint::black_box(obvhs::bvh2::builder::build_bvh2_from_tris(
                &otris,
                obvhs::BvhBuildParams::fastest_build(),
                &mut d,
            ));
            ms[names.len() - 1].push(t.elapsed().as_secs_f64() * 1e3);
        }
        for (name, v) in names.into_iter().zip(ms) {
            let best = v.iter().copied().fold(f64::INFINITY, f64::min);
            println!(
                "{name:<20} median {:>7.2} ms  best {best:>7.2} ms  ({rounds} rounds)",
                median(v)
            );
        }
        return;
    }
    println!("usage: build_probe --hash | --loop STRATEGY N | --time ROUNDS");
}

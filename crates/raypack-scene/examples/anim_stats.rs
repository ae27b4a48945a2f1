//! Per-frame cost of animated scenes: posing, refit (single-threaded and rayon), rebuild, and
//! the SAH drift of refitting vs a fresh build every frame, plus the auto policy's choices.
//!
//! ```text
//! cargo run --release -p raypack-scene --example anim_stats -- [--frames N] [--copies N] [SCENE.gltf ...]
//! ```
//! With no scenes: the shared animated scenes (`RAYPACK_SHARED` or `<workspace>/../shared`),
//! then `--copies` (default 17) phased copies of brain_stem (≥ 1M triangles).

use std::path::PathBuf;
use std::time::Instant;

use raypack_bvh::Bvh;
use raypack_bvh::build::{BuildConfig, build_triangles};
use raypack_bvh::refit::{BvhUpdater, UpdatePolicy};
use raypack_scene::AnimatedScene;
use raypack_testkit::median;

fn build(tris: &[[glam::Vec3; 3]]) -> Bvh {
    build_triangles(tris, &BuildConfig::balanced())
}

fn report(s: &AnimatedScene, frames: usize) {
    for (a, name, d) in s.animations() {
        let label = format!(
            "{} [{}{}]",
            s.name,
            a,
            name.map(|n| format!(" {n}")).unwrap_or_default()
        );
        let mut sc = s.scene();
        let n = sc.triangle_count();
        s.pose_at(a, 0.0, &mut sc);
        let mut bvh = build(&sc.triangles());
        let mut auto = BvhUpdater::new(UpdatePolicy::AUTO, &sc.triangles(), build);
        let (mut pose, mut refit1, mut refitp, mut rebuild, mut refitpf) =
            (vec![], vec![], vec![], vec![], vec![]);
        let (mut drift_max, mut drift_last, mut drift_sum) = (0.0f64, 0.0f64, 0.0f64);
        for f in 0..frames {
            let t = d * f as f32 / (frames - 1).max(1) as f32;
            let t0 = Instant::now();
            s.pose_at(a, t, &mut sc);
            pose.push(t0.elapsed().as_secs_f64());
            let tris = sc.triangles();
            let mut par = bvh.clone();
            let t0 = Instant::now();
            bvh.refit(&tris);
            refit1.push(t0.elapsed().as_secs_f64());
            let mut pf = bvh.clone();
            let t0 = Instant::now();
            pf.refit_indexed(&sc.positions, &sc.indices);
            refitpf.push(t0.elapsed().as_secs_f64());
            assert_eq!(pf, bvh);
            let t0 = Instant::now();
            par.refit_par(&tris);
            refitp.push(t0.elapsed().as_secs_f64());
            let t0 = Instant::now();
            let fresh = build(&tris);
            rebuild.push(t0.elapsed().as_secs_f64());
            let r = f64::from(bvh.sah_cost_default()) / f64::from(fresh.sah_cost_default());
            drift_max = drift_max.max(r);
            drift_last = r;
            drift_sum += r;
            auto.update(&tris, build);
        }
        let r1 = median(refit1);
        println!(
            "{label:<34} {n:>9} tris  pose {:>7.2} ms  refit {:>7.3} ms ({:>6.1} Mtri/s)  refit_par {:>7.3} ms  refit_indexed {:>7.3} ms  rebuild {:>8.2} ms  \
             SAH refit/rebuild mean {:.3} max {:.3} last {:.3}  auto: {} rebuilds / {frames} frames",
            median(pose) * 1e3,
            r1 * 1e3,
            n as f64 / r1 / 1e6,
            median(refitp) * 1e3,
            median(refitpf) * 1e3,
            median(rebuild) * 1e3,
            drift_sum / frames as f64,
            drift_max,
            drift_last,
            auto.stats().rebuilds,
        );
    }
}

/// Refit timing on one frame: `reps` interleaved runs of each variant, best time.
fn bench_refit(s: &AnimatedScene, reps: usize) {
    let mut sc = s.scene();
    s.pose_at(0, 0.0, &mut sc);
    let bvh = build(&sc.triangles());
    s.pose_at(0, 0.5 * s.duration(0), &mut sc);
    let tris = sc.triangles();
    let n = tris.len() as f64;
    let (mut a, mut b, mut c, mut d) = (f64::MAX, f64::MAX, f64::MAX, f64::MAX);
    let (mut x, mut y, mut z) = (bvh.clone(), bvh.clone(), bvh.clone());
    for _ in 0..reps {
        let t0 = Instant::now();
        let tr = sc.triangles();
        d = d.min(t0.elapsed().as_secs_f64());
        assert_eq!(tr.len(), tris.len());
        let t0 = Instant::now();
        x.refit(&tris);
        a = a.min(t0.elapsed().as_secs_f64());
        let t0 = Instant::now();
        y.refit_indexed(&sc.positions, &sc.indices);
        b = b.min(t0.elapsed().as_secs_f64());
        let t0 = Instant::now();
        z.refit_par(&tris);
        c = c.min(t0.elapsed().as_secs_f64());
    }
    assert!(x == y && y == z);
    println!(
        "{:<20} {:>9} tris  best of {reps}: refit {:.3} ms ({:.1} Mtri/s)  refit_indexed {:.3} ms ({:.1} Mtri/s)  par {:.3} ms ({:.1} Mtri/s)  Scene::triangles {:.3} ms",
        s.name,
        tris.len(),
        a * 1e3,
        n / a / 1e6,
        b * 1e3,
        n / b / 1e6,
        c * 1e3,
        n / c / 1e6,
        d * 1e3
    );
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut frames = 30usize;
    let mut copies = 17usize;
    let mut files = Vec::new();
    let mut bench = false;
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        match a.as_str() {
            "--frames" => {
                frames = args
                    .next()
                    .and_then(|v| v.parse().ok())
                    .unwrap_or(frames)
                    .max(2)
            }
            "--bench-refit" => bench = true,
            "--copies" => copies = args.next().and_then(|v| v.parse().ok()).unwrap_or(copies),
            _ => files.push(PathBuf::from(a)),
        }
    }
    let scenes = raypack_testkit::shared_scenes_dir;
    let default = files.is_empty();
    if default {
        for f in [
            "cesium_man/CesiumMan.gltf",
            "brain_stem/BrainStem.gltf",
            "fox/Fox.glb",
            "cesium_milk_truck/CesiumMilkTruck.gltf",
            "animated_morph_sphere/AnimatedMorphSphere.gltf",
        ] {
            files.push(scenes().join(f));
        }
    }
    println!("threads: {} (rayon pool)", rayon::current_num_threads());
    if bench {
        let bs = AnimatedScene::load(scenes().join("brain_stem/BrainStem.gltf"))?;
        bench_refit(&bs, 50);
        bench_refit(&bs.copies(copies.max(1), 1), 10);
        return Ok(());
    }
    for f in &files {
        report(&AnimatedScene::load(f)?, frames);
    }
    if default && copies > 0 {
        let big =
            AnimatedScene::load(scenes().join("brain_stem/BrainStem.gltf"))?.copies(copies, 1);
        report(&big, frames.min(10));
    }
    Ok(())
}

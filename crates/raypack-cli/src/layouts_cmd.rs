//! `raypack bvh SCENE --layouts`: the bytes a ray fetches in each node layout (binary, 4-wide,
//! 4-wide quantised, CWBVH), counted on the CPU on camera, random and diffuse rays, with the
//! collapse, validation and refit times and the memory per triangle (benches/NOTES.md
//! 2026-12-17).

use std::time::Instant;

use anyhow::Result;
use raypack::bvh::build::BuildConfig;
use raypack::bvh::traverse::layouts::{LayoutWork, layout_work};
use raypack::bvh::traverse::{TraceOptions, intersect};
use raypack::bvh::{Aabb, CwBvh, WideBvh};
use raypack::render::ShadingLight;
use raypack::{CameraOverrides, PinholeCamera, Prepared};
use serde::Serialize;

use crate::bvh_cmd::{BvhArgs, today};
use crate::common::{self, DEFAULT_SCENE};
use crate::secondary::secondary_rays;

#[derive(Serialize, Debug)]
struct RaySetWork {
    rays: String,
    count: usize,
    layouts: Vec<LayoutRow>,
}

#[derive(Serialize, Debug)]
struct LayoutRow {
    layout: String,
    node_bytes: u32,
    nodes_per_ray: f64,
    tris_per_ray: f64,
    node_bytes_per_ray: f64,
    tri_bytes_per_ray: f64,
    bytes_per_ray: f64,
    node_memory_per_tri: f64,
    differs_from_binary: usize,
}

impl From<&LayoutWork> for LayoutRow {
    fn from(w: &LayoutWork) -> Self {
        Self {
            layout: w.layout.into(),
            node_bytes: w.node_bytes,
            nodes_per_ray: w.nodes_per_ray,
            tris_per_ray: w.tris_per_ray,
            node_bytes_per_ray: w.node_bytes_per_ray,
            tri_bytes_per_ray: w.tri_bytes_per_ray,
            bytes_per_ray: w.bytes_per_ray(),
            node_memory_per_tri: w.node_memory_per_tri,
            differs_from_binary: w.differs,
        }
    }
}

#[derive(Serialize, Debug)]
struct LayoutsReport {
    scene: String,
    triangles: usize,
    date: String,
    binary_build_ms: f64,
    wide_collapse_ms: f64,
    cwbvh_collapse_ms: f64,
    cwbvh_validate_ms: f64,
    binary_refit_ms: f64,
    /// [`CwBvh::refit`] at the same positions (requantising over the same topology).
    cwbvh_refit_ms: f64,
    cwbvh_children_per_node: f64,
    cwbvh_tris_per_leaf: f64,
    cwbvh_sah_cost: f64,
    binary_sah_cost: f64,
    /// CWBVH nodes + the indexed triangles (16-byte index quads + 12-byte vertices).
    cwbvh_indexed_bytes_per_tri: f64,
    sets: Vec<RaySetWork>,
}

fn ms(t0: Instant) -> f64 {
    t0.elapsed().as_secs_f64() * 1e3
}

pub fn run(args: &BvhArgs) -> Result<i32> {
    let spec = args.scene.as_deref().unwrap_or(DEFAULT_SCENE);
    let p = Prepared::new(common::load_scene(spec)?, &BuildConfig::balanced());
    let boxes: Vec<Aabb> = p.tris.iter().map(|t| Aabb::from_points(t)).collect();
    let t0 = Instant::now();
    let wide = WideBvh::from_binary(&p.bvh);
    let wide_ms = ms(t0);
    let t0 = Instant::now();
    let cw = CwBvh::from_binary_boxes(&p.bvh, &boxes);
    let cw_ms = ms(t0);
    let t0 = Instant::now();
    let stats = cw.validate(&boxes)?;
    let validate_ms = ms(t0);
    let mut refitted = p.bvh.clone();
    let t0 = Instant::now();
    refitted.refit_par(&p.tris);
    let refit_ms = ms(t0);
    let mut cw_refitted = cw.clone();
    let t0 = Instant::now();
    cw_refitted.refit(&p.tris);
    let cw_refit_ms = ms(t0);

    let opts = TraceOptions::default();
    let (w, h) = (args.layout_size, args.layout_size);
    let cam = PinholeCamera::for_prepared(&p, &CameraOverrides::default());
    let camera = cam.rays(w, h);
    let b = p.bvh.bounds();
    let random = raypack::rays::random_rays(b.min, b.max, (w * h) as usize, 1);
    let framed = PinholeCamera::for_prepared(
        &p,
        &CameraOverrides {
            fill: true,
            ..Default::default()
        },
    );
    let primary = framed.rays(w, h);
    let hits = intersect(&p.bvh, &p.tris, &primary, &opts);
    let light = ShadingLight::for_scene(&p, &framed);
    let diffuse = secondary_rays(&p, "diffuse", &primary, &hits, &light);
    let pb = common::spinner("counting bytes per ray");
    let sets = [("camera", camera), ("random", random), ("diffuse", diffuse)]
        .into_iter()
        .map(|(name, rays)| RaySetWork {
            rays: name.into(),
            count: rays.len(),
            layouts: layout_work(&p.bvh, &wide, &cw, &p.tris, &rays, &opts)
                .iter()
                .map(LayoutRow::from)
                .collect(),
        })
        .collect();
    pb.finish_and_clear();
    let verts = p.scene.positions.len() as f64;
    let n = p.tris.len().max(1) as f64;
    let report = LayoutsReport {
        scene: p.scene.name.clone(),
        triangles: p.tris.len(),
        date: today(),
        binary_build_ms: p.build_ms,
        wide_collapse_ms: wide_ms,
        cwbvh_collapse_ms: cw_ms,
        cwbvh_validate_ms: validate_ms,
        binary_refit_ms: refit_ms,
        cwbvh_refit_ms: cw_refit_ms,
        cwbvh_children_per_node: stats.children_per_node,
        cwbvh_tris_per_leaf: stats.tris_per_leaf,
        cwbvh_sah_cost: cw.sah_cost(),
        binary_sah_cost: f64::from(p.bvh.sah_cost_default()),
        cwbvh_indexed_bytes_per_tri: (stats.bytes as f64 - 4.0 * n + 16.0 * n + 12.0 * verts) / n,
        sets,
    };
    if args.json {
        println!("{}", serde_json::to_string_pretty(&report)?);
        return Ok(0);
    }
    println!(
        "{} — {} triangles; binary build {:.1} ms, 4-wide collapse {:.1} ms, CWBVH collapse \
         {:.1} ms (validate {:.1} ms), binary refit {:.1} ms, CWBVH refit {:.1} ms",
        report.scene,
        report.triangles,
        report.binary_build_ms,
        wide_ms,
        cw_ms,
        validate_ms,
        refit_ms,
        cw_refit_ms
    );
    println!(
        "CWBVH: {:.2} children/node, {:.2} tris/leaf, SAH {:.1} (binary {:.1}), {:.1} B/tri with \
         indexed triangles",
        stats.children_per_node,
        stats.tris_per_leaf,
        report.cwbvh_sah_cost,
        report.binary_sah_cost,
        report.cwbvh_indexed_bytes_per_tri
    );
    for s in &report.sets {
        println!("{} rays ({}):", s.rays, s.count);
        println!(
            "  {:<32} {:>8} {:>8} {:>10} {:>10} {:>10} {:>9} {:>7}",
            "layout", "nodes", "tris", "node B", "tri B", "total B", "node B/t", "differ"
        );
        for l in &s.layouts {
            println!(
                "  {:<32} {:>8.2} {:>8.2} {:>10.0} {:>10.0} {:>10.0} {:>9.1} {:>7}",
                l.layout,
                l.nodes_per_ray,
                l.tris_per_ray,
                l.node_bytes_per_ray,
                l.tri_bytes_per_ray,
                l.bytes_per_ray,
                l.node_memory_per_tri,
                l.differs_from_binary
            );
        }
    }
    Ok(0)
}

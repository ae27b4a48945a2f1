//! obvhs as the external reference: its PLOC BVH2 builder and its CPU traversal with its own
//! (Möller–Trumbore) triangle test, driven on exactly our rays. Every CPU result of ours is
//! checked against this.

use std::time::{Duration, Instant};

use glam::{Vec3, Vec3A};
use obvhs::BvhBuildParams;
use obvhs::bvh2::Bvh2;
use obvhs::ray::RayHit;
use obvhs::triangle::Triangle;
use rayon::prelude::*;
use raypack_bvh::{Bvh, Hit, Ray};

/// obvhs's build presets used in our tables.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ObvhsPreset {
    /// `BvhBuildParams::fastest_build()`.
    Fastest,
    /// `BvhBuildParams::fast_build()`.
    Fast,
    /// `BvhBuildParams::medium_build()`.
    Medium,
}

impl ObvhsPreset {
    pub fn name(self) -> &'static str {
        match self {
            Self::Fastest => "obvhs-ploc-fastest",
            Self::Fast => "obvhs-ploc-fast",
            Self::Medium => "obvhs-ploc-medium",
        }
    }

    fn params(self) -> BvhBuildParams {
        match self {
            Self::Fastest => BvhBuildParams::fastest_build(),
            Self::Fast => BvhBuildParams::fast_build(),
            Self::Medium => BvhBuildParams::medium_build(),
        }
    }
}

/// An obvhs BVH2 over a triangle list, with its triangles in obvhs's own form.
#[derive(Clone)]
pub struct ObvhsReference {
    pub bvh: Bvh2,
    pub tris: Vec<Triangle>,
    /// Wall time of the whole build (triangle conversion and boxes included).
    pub build_ms: f64,
    /// obvhs's own "core" build time (its builder alone).
    pub core_build_ms: f64,
}

impl std::fmt::Debug for ObvhsReference {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ObvhsReference")
            .field("nodes", &self.bvh.nodes.len())
            .field("build_ms", &self.build_ms)
            .finish()
    }
}

fn a(v: Vec3) -> Vec3A {
    Vec3A::from(v)
}

impl ObvhsReference {
    pub fn build(tris: &[[Vec3; 3]], preset: ObvhsPreset) -> Self {
        let t0 = Instant::now();
        let otris: Vec<Triangle> = tris
            .iter()
            .map(|t| Triangle {
                v0: a(t[0]),
                v1: a(t[1]),
                v2: a(t[2]),
            })
            .collect();
        let mut core = Duration::ZERO;
        let bvh = obvhs::bvh2::builder::build_bvh2_from_tris(&otris, preset.params(), &mut core);
        let build_ms = t0.elapsed().as_secs_f64() * 1e3;
        Self {
            bvh,
            tris: otris,
            build_ms,
            core_build_ms: core.as_secs_f64() * 1e3,
        }
    }

    /// obvhs's tree in our node layout (same sibling-adjacent convention), so that our SAH
    /// formula and our `validate()` apply to it.
    pub fn to_bvh(&self) -> Bvh {
        Bvh::from_obvhs_bvh2(&self.bvh)
    }

    fn oray(r: &Ray) -> obvhs::ray::Ray {
        obvhs::ray::Ray::new(a(r.o()), a(r.d()), r.tmin, r.tmax)
    }

    /// Closest hit of one ray, with barycentrics recomputed by obvhs.
    pub fn intersect_ray(&self, r: &Ray) -> Hit {
        let mut hit = RayHit::none();
        let ray = Self::oray(r);
        let found = self.bvh.ray_traverse(ray, &mut hit, |ray, id| {
            self.tris[self.bvh.primitive_indices[id] as usize].intersect(ray)
        });
        // obvhs accepts t == tmin; our definition needs tmin < t.
        if !found || hit.t <= r.tmin {
            return Hit::MISS;
        }
        let prim = self.bvh.primitive_indices[hit.primitive_id as usize];
        let bary = self.tris[prim as usize].compute_barycentric(&ray);
        Hit {
            t: hit.t,
            prim,
            u: bary.x,
            v: bary.y,
        }
    }

    /// Closest hits of many rays, on all cores.
    pub fn intersect(&self, rays: &[Ray]) -> Vec<Hit> {
        rays.par_iter()
            .with_min_len(1024)
            .map(|r| self.intersect_ray(r))
            .collect()
    }
}

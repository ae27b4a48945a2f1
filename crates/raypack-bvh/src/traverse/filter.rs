//! Hit filters: a test run on every ray/triangle hit before it counts (alpha-masked surfaces,
//! whose holes rays pass through), for closest-hit and any-hit queries alike. The GPU's
//! masked kernel variant (`shaders/traverse_alpha.wgsl`) runs the same test at the same place
//! of the loop. Unfiltered queries ([`super::intersect`]) compile without it.

use glam::Vec3A;

use super::{LeafOrder, OriginalOrder, TraceQuery, TriSource, Triangles, batch};
use crate::{Bvh, Ray};

/// Decides whether a hit of primitive `prim` (original index) at barycentrics `u` (of its
/// second vertex) and `v` (of its third) counts.
pub trait HitFilter: Sync {
    fn accept(&self, prim: u32, u: f32, v: f32) -> bool;
}

impl<F: Fn(u32, f32, f32) -> bool + Sync> HitFilter for F {
    #[inline]
    fn accept(&self, prim: u32, u: f32, v: f32) -> bool {
        self(prim, u, v)
    }
}

/// A triangle source whose hits pass `filter` first.
struct Filtered<'a, S, F: ?Sized> {
    src: S,
    filter: &'a F,
}

impl<S: TriSource, F: HitFilter + ?Sized> TriSource for Filtered<'_, S, F> {
    #[inline(always)]
    fn get(&self, slot: usize) -> Option<([Vec3A; 3], u32)> {
        self.src.get(slot)
    }
    #[inline(always)]
    fn accept(&self, prim: u32, u: f32, v: f32) -> bool {
        self.filter.accept(prim, u, v)
    }
}

/// [`super::intersect`] with `filter` deciding which hits count: a rejected hit neither
/// shortens the ray nor ends an any-hit query.
pub fn intersect_filtered<'t, Q: TraceQuery, F: HitFilter + ?Sized>(
    bvh: &Bvh,
    tris: impl Into<Triangles<'t>>,
    rays: &[Ray],
    query: &Q,
    filter: &F,
) -> Q::Output {
    let (hits, stats) = match tris.into() {
        Triangles::Original(tris) => {
            let src = OriginalOrder {
                tris,
                prim_indices: &bvh.prim_indices,
            };
            batch::<Q, _>(bvh, &Filtered { src, filter }, rays, query.options())
        }
        Triangles::LeafOrdered(tris) => {
            let src = Filtered {
                src: LeafOrder(tris),
                filter,
            };
            batch::<Q, _>(bvh, &src, rays, query.options())
        }
    };
    Q::output(hits, stats)
}

//! CPU reference traversal: the loop the GPU single-ray kernel runs, written to be diffed
//! against it.
//!
//! # Loop (mirrored by the WGSL kernel)
//! 1. Reject invalid rays (NaN or infinite origin or direction, zero direction, NaN `tmin` or
//!    `tmax`, `!(tmin < tmax)`): they miss.
//! 2. Test the root box; on a miss, stop.
//! 3. At an inner node, test both children's boxes (siblings: `left_or_first` and `+ 1`). Both
//!    hit: go to the nearer (smaller entry distance; the left child on a tie) and push the
//!    farther with its entry distance. One hit: go there. None: pop.
//! 4. At a leaf, test its triangles, shrinking the closest distance; any-hit queries stop at the
//!    first hit.
//! 5. Pop: discard entries whose entry distance exceeds the closest hit found since the push.
//!
//! The stack holds [`TRAVERSE_STACK_SIZE`](crate::validate::TRAVERSE_STACK_SIZE) `(node,
//! entry t)` entries; a tree that passed [`Bvh::validate`] (depth ≤
//! [`MAX_DEPTH`](crate::validate::MAX_DEPTH)) never fills it. On a tree that did not pass
//! validation the traversal still ends (at most one visit per node, out of range indices end the
//! ray), but its answer is unspecified. The loop itself is in `walk.rs`.
//!
//! # Slab test, NaN-safe (Williams et al. 2005; Ize 2013)
//! `inv = 1 / dir` per axis, so a zero component gives `±inf` (with the sign of the zero: `-0.0`
//! gives `-inf`). The near and far plane of each axis are *selected by the sign of `inv`*, not by
//! `min`/`max` of the two distances, so an empty box stays empty. `0 · inf = NaN` arises only
//! when the origin lies exactly on a slab plane of an axis the ray is parallel to; each per-axis
//! distance is merged as `if near > t_enter { near } else { t_enter }` (and the mirror for far),
//! a comparison that is false for NaN, so such an axis simply does not constrain the interval
//! (the ray lies in the closed slab, for every `t`). Clamping the reciprocal to `±f32::MAX`
//! instead would be wrong here: the product would be `0`, ending the interval at `t = 0`.
//! With `conservative_slabs`, the far distance is multiplied by `1 + 2·γ(3)` (Ize, *Robust BVH
//! Ray Traversal*, JCGT 2013) so rounding never culls a box the ray touches; watertight
//! triangles need this to be watertight through the BVH (a vertex on a leaf box's face), so
//! [`TriangleTest::Watertight`] always scales (measured: with plain slabs 0.04–0.34 % of the
//! rays of the extremes suite's closed sphere and plane leaked through culled boxes; see
//! [`TraceOptions::conservative_far`]).
//!
//! # Queries
//! One entry point, [`intersect`], generic over the triangle order ([`Triangles`]) and the
//! query ([`TraceQuery`]): `&opts` ([`TraceOptions`]) gives closest hits, [`AnyHit`] occlusion,
//! [`Counted`] closest hits with [`TraceStats`]. Original-order triangles (`&[[Vec3; 3]]`) are
//! reached through `bvh.prim_indices` (leaf slot → original index); the leaf-ordered
//! [`GpuTriangle`] buffer of [`Bvh::gpu_triangles`] is what the GPU reads (no indirection).
//! Triangles are two-sided; a hit needs `tmin < t < closest`. [`TriangleTest::Standard`] is
//! Möller & Trumbore (1997) (arranged as in obvhs); [`TriangleTest::Watertight`] is Woop,
//! Benthin & Wald, *Watertight Ray/Triangle Intersection* (JCGT 2013). The slab test lives in
//! `ray_box.rs`, the triangle tests in `ray_tri.rs` (the names of their WGSL twins).

mod batch;
mod cwbvh;
mod filter;
mod instanced;
pub mod layouts;
mod ray_box;
mod ray_tri;
mod walk;

pub use batch::RAY_CHUNK;
use batch::{Walker, chunked, per_ray};
pub use cwbvh::{intersect_cwbvh, intersect_cwbvh_per_ray};
pub use filter::{HitFilter, intersect_filtered};
pub use instanced::{intersect_instances, occluded_instances};
use walk::{EMPTY_STACK, Leaf, Stack, walk};

use glam::{Vec3, Vec3A};

use crate::{Bvh, GpuTriangle, Hit, Ray};
use ray_box::RayData;
pub use ray_tri::WATERTIGHT_DET_EPS;
use ray_tri::ray_tri;

/// Which ray/triangle test to run.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub enum TriangleTest {
    /// Möller & Trumbore, *Fast, Minimum Storage Ray/Triangle Intersection* (JGT 1997); edges
    /// inclusive (`u, v ≥ 0`, `u + v ≤ 1`). May miss a ray through a shared edge on both sides.
    #[default]
    Standard,
    /// Woop, Benthin & Wald (JCGT 2013): shear/scale into ray space (axis permutation `kx, ky,
    /// kz`, shear `Sx, Sy, Sz`), edge functions recomputed in `f64` when one is exactly zero.
    /// A ray through a shared edge or vertex of a closed mesh hits at least one triangle.
    /// Always runs with conservative slabs ([`TraceOptions::conservative_far`]), and rejects
    /// triangles that are degenerate at f32 resolution in ray space
    /// ([`WATERTIGHT_DET_EPS`]).
    Watertight,
}

/// Traversal options. Default: `standard` (Möller–Trumbore, plain slabs), chosen by measurement
/// (benches/RESULTS.md, "Precision modes"): on ordinary primary rays all three modes agree
/// with the f64 reference, and `standard` is the fastest (`robust` costs 7–11 % on the H100,
/// ~8–10 % on the CPU). Its failures need rays aimed exactly at shared vertices or edges of a
/// closed mesh (0.02–3.4 % of such rays leak), rays in a triangle's plane, or scales beyond
/// 1e±12 — use `robust` where those matter (rays starting inside geometry, secondary rays).
///
/// The three precision modes:
/// - `standard` (`{ Standard, conservative_slabs: false }`, [`TraceOptions::standard`]):
///   Möller–Trumbore, plain slabs;
/// - `watertight` (`{ Watertight, false }`, [`TraceOptions::watertight`]): Woop et al. 2013
///   *and* Ize's conservative far distance (implied: without it the BVH leaks where the
///   triangle test does not), degenerate-triangle rejection. 0 leaks on closed meshes at
///   scales 1e-12 … 1e12;
/// - `robust` (`{ Watertight, true }`, [`TraceOptions::robust`]): `watertight` plus an exact
///   power-of-two rescaling of the triangle test per ray
///   ([`crate::robust::scale_for_precision`]), so the test's cubic terms neither over- nor
///   underflow beyond 1e±12; renderers add [`crate::offset_ray_origin`] for secondary rays.
///   Answers are bit-identical to `watertight` wherever that one does not over/underflow.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub struct TraceOptions {
    pub test: TriangleTest,
    /// Multiply each box's far distance by `1 + 2·γ(3)` (Ize 2013). Implied by
    /// [`TriangleTest::Watertight`]; with it, `true` selects `robust` (see above).
    pub conservative_slabs: bool,
}

impl TraceOptions {
    /// Möller–Trumbore, plain slabs (the `Default`).
    pub const fn standard() -> Self {
        Self {
            test: TriangleTest::Standard,
            conservative_slabs: false,
        }
    }

    /// Watertight triangles (with the conservative slabs they imply).
    pub const fn watertight() -> Self {
        Self {
            test: TriangleTest::Watertight,
            conservative_slabs: false,
        }
    }

    /// Watertight triangles, conservative slabs, per-ray rescaling: the robust setting.
    pub const fn robust() -> Self {
        Self {
            test: TriangleTest::Watertight,
            conservative_slabs: true,
        }
    }

    /// True when the slab test scales far distances by [`CONSERVATIVE_FAR_SCALE`]:
    /// `conservative_slabs`, or the watertight test (which needs it to be watertight through
    /// the BVH). The GPU's `ray_box` does the same (`CONSERVATIVE || WATERTIGHT`).
    pub const fn conservative_far(&self) -> bool {
        self.conservative_slabs || matches!(self.test, TriangleTest::Watertight)
    }

    /// True for `robust` (watertight + `conservative_slabs`): the triangle test is rescaled
    /// per ray by [`crate::robust::ray_scale`].
    pub const fn is_robust(&self) -> bool {
        self.conservative_slabs && matches!(self.test, TriangleTest::Watertight)
    }
}

/// `γ(n) = n·ε / (1 - n·ε)` with `ε = 2⁻²⁴` (pbrt's bound on `n` rounded operations).
pub const fn gamma(n: u32) -> f32 {
    let e = f32::EPSILON * 0.5;
    (n as f32 * e) / (1.0 - n as f32 * e)
}

/// Factor applied to a box's far distance with [`TraceOptions::conservative_slabs`].
pub const CONSERVATIVE_FAR_SCALE: f32 = 1.0 + 2.0 * gamma(3);

/// Work counters of a traversal.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct TraceStats {
    pub rays: u64,
    /// Nodes popped or descended into (inner and leaf).
    pub nodes_visited: u64,
    /// Ray/box tests (two per inner node, plus the root).
    pub boxes_tested: u64,
    /// Ray/triangle tests.
    pub tris_tested: u64,
    /// The deepest the stack got (entries after a push), the largest over all rays.
    pub max_stack: u64,
}

impl TraceStats {
    fn add(mut self, o: Self) -> Self {
        self.rays += o.rays;
        self.nodes_visited += o.nodes_visited;
        self.boxes_tested += o.boxes_tested;
        self.tris_tested += o.tris_tested;
        self.max_stack = self.max_stack.max(o.max_stack);
        self
    }
}

/// One ray's work counters, laid out as the GPU counting kernels write them (`vec4<u32>` per
/// ray: nodes, boxes, triangles, stack depth).
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, bytemuck::Pod, bytemuck::Zeroable)]
pub struct RayStats {
    /// Nodes popped or descended into (inner and leaf), as [`TraceStats::nodes_visited`].
    pub nodes: u32,
    /// Ray/box tests, as [`TraceStats::boxes_tested`].
    pub boxes: u32,
    /// Ray/triangle tests.
    pub tris: u32,
    /// The deepest the ray's stack got (entries after a push).
    pub max_stack: u32,
}

impl RayStats {
    fn from_trace(s: &TraceStats) -> Self {
        let c = |v: u64| u32::try_from(v).unwrap_or(u32::MAX);
        Self {
            nodes: c(s.nodes_visited),
            boxes: c(s.boxes_tested),
            tris: c(s.tris_tested),
            max_stack: c(s.max_stack),
        }
    }
}

// ---------------------------------------------------------------------------------------------
// Queries

/// The triangles a traversal reads, in one of two orders.
#[derive(Clone, Copy, Debug)]
pub enum Triangles<'a> {
    /// Original order, reached through `bvh.prim_indices` (leaf slot → original index).
    Original(&'a [[Vec3; 3]]),
    /// The leaf-ordered buffer of [`Bvh::gpu_triangles`] (what the GPU reads; no indirection).
    LeafOrdered(&'a [GpuTriangle]),
}

impl<'a> From<&'a [[Vec3; 3]]> for Triangles<'a> {
    fn from(t: &'a [[Vec3; 3]]) -> Self {
        Self::Original(t)
    }
}

impl<'a> From<&'a Vec<[Vec3; 3]>> for Triangles<'a> {
    fn from(t: &'a Vec<[Vec3; 3]>) -> Self {
        Self::Original(t)
    }
}

impl<'a, const N: usize> From<&'a [[Vec3; 3]; N]> for Triangles<'a> {
    fn from(t: &'a [[Vec3; 3]; N]) -> Self {
        Self::Original(t)
    }
}

impl<'a> From<&'a [GpuTriangle]> for Triangles<'a> {
    fn from(t: &'a [GpuTriangle]) -> Self {
        Self::LeafOrdered(t)
    }
}

impl<'a> From<&'a Vec<GpuTriangle>> for Triangles<'a> {
    fn from(t: &'a Vec<GpuTriangle>) -> Self {
        Self::LeafOrdered(t)
    }
}

/// What [`intersect`] answers for each ray. [`TraceOptions`] itself asks for the closest hit;
/// [`AnyHit`] for occlusion; [`Counted`] for the closest hit plus work counters.
pub trait TraceQuery: Sync {
    /// What [`intersect`] returns for a batch of rays.
    type Output;
    /// Stop at the first hit found (any-hit) instead of the closest.
    const ANY_HIT: bool;
    /// Count the work into a [`TraceStats`].
    const COUNT: bool;
    /// The precision mode.
    fn options(&self) -> &TraceOptions;
    /// The output from one hit per ray (for any-hit: some hit, or a miss) and the summed counters
    /// (zero unless [`TraceQuery::COUNT`]).
    fn output(hits: Vec<Hit>, stats: TraceStats) -> Self::Output;
}

/// Any-hit (occlusion) query: `true` when anything lies on the ray in `(tmin, tmax)`; the
/// traversal stops at the first hit it finds.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub struct AnyHit(pub TraceOptions);

/// Closest-hit query that also returns the work counters, summed over all rays.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub struct Counted(pub TraceOptions);

/// Any-hit query with work counters (for [`intersect_per_ray`]).
#[derive(Clone, Copy, Debug)]
struct CountedAny(TraceOptions);

impl TraceQuery for CountedAny {
    type Output = (Vec<Hit>, TraceStats);
    const ANY_HIT: bool = true;
    const COUNT: bool = true;
    fn options(&self) -> &TraceOptions {
        &self.0
    }
    fn output(hits: Vec<Hit>, stats: TraceStats) -> (Vec<Hit>, TraceStats) {
        (hits, stats)
    }
}

impl TraceQuery for TraceOptions {
    type Output = Vec<Hit>;
    const ANY_HIT: bool = false;
    const COUNT: bool = false;
    fn options(&self) -> &TraceOptions {
        self
    }
    fn output(hits: Vec<Hit>, _: TraceStats) -> Vec<Hit> {
        hits
    }
}

impl TraceQuery for AnyHit {
    type Output = Vec<bool>;
    const ANY_HIT: bool = true;
    const COUNT: bool = false;
    fn options(&self) -> &TraceOptions {
        &self.0
    }
    fn output(hits: Vec<Hit>, _: TraceStats) -> Vec<bool> {
        hits.iter().map(Hit::is_hit).collect()
    }
}

impl TraceQuery for Counted {
    type Output = (Vec<Hit>, TraceStats);
    const ANY_HIT: bool = false;
    const COUNT: bool = true;
    fn options(&self) -> &TraceOptions {
        &self.0
    }
    fn output(hits: Vec<Hit>, stats: TraceStats) -> (Vec<Hit>, TraceStats) {
        (hits, stats)
    }
}

// ---------------------------------------------------------------------------------------------
// Triangle sources

/// Where the triangle of leaf slot `k` comes from.
trait TriSource: Sync {
    /// The triangle in leaf slot `slot` and its original primitive index.
    fn get(&self, slot: usize) -> Option<([Vec3A; 3], u32)>;
    /// Whether a hit of primitive `prim` at barycentrics (`u`, `v`) counts ([`HitFilter`]).
    #[inline(always)]
    fn accept(&self, _prim: u32, _u: f32, _v: f32) -> bool {
        true
    }
}

/// Original-order triangles reached through `prim_indices`.
struct OriginalOrder<'a> {
    tris: &'a [[Vec3; 3]],
    prim_indices: &'a [u32],
}

impl TriSource for OriginalOrder<'_> {
    #[inline(always)]
    fn get(&self, slot: usize) -> Option<([Vec3A; 3], u32)> {
        let p = *self.prim_indices.get(slot)?;
        let t = self.tris.get(p as usize)?;
        Some(([t[0].into(), t[1].into(), t[2].into()], p))
    }
}

/// Leaf-ordered GPU triangles (prim index in `v0[3]`).
struct LeafOrder<'a>(&'a [GpuTriangle]);

impl TriSource for LeafOrder<'_> {
    #[inline(always)]
    fn get(&self, slot: usize) -> Option<([Vec3A; 3], u32)> {
        let t = self.0.get(slot)?;
        let v = |a: &[f32; 4]| Vec3A::new(a[0], a[1], a[2]);
        Some(([v(&t.v0), v(&t.v1), v(&t.v2)], t.prim()))
    }
}

// ---------------------------------------------------------------------------------------------
// The traversal loop

/// Closest hit, or with [`TraceQuery::ANY_HIT`] the first hit, of one ray; work counted into
/// `stats` with [`TraceQuery::COUNT`].
#[inline(always)]
fn trace<Q: TraceQuery + ?Sized, S: TriSource>(
    bvh: &Bvh,
    src: &S,
    ray: &Ray,
    opts: &TraceOptions,
    stack: &mut Stack,
    stats: &mut TraceStats,
) -> Hit {
    if Q::COUNT {
        stats.rays += 1;
    }
    let Some(mut r) = RayData::new(ray, opts) else {
        return Hit::MISS;
    };
    let nodes = bvh.nodes.as_slice();
    let Some(root) = nodes.first() else {
        return Hit::MISS;
    };
    r.rescale_for(opts, Vec3::from_array(root.min), Vec3::from_array(root.max));
    walk::<Q, _>(
        &r,
        nodes,
        stack,
        stats,
        Hit::MISS,
        |slot, t_closest, stats| {
            let Some((tri, prim)) = src.get(slot) else {
                return Leaf::End;
            };
            if Q::COUNT {
                stats.tris_tested += 1;
            }
            match ray_tri(&r, &tri, t_closest) {
                Some((t, u, v)) if src.accept(prim, u, v) => Leaf::Hit(t, Hit { t, prim, u, v }),
                _ => Leaf::Miss,
            }
        },
    )
}

/// Traces `rays` through `bvh` on `tris`, answering `query`: the closest hits for
/// [`TraceOptions`], occlusion for [`AnyHit`], closest hits and counters for [`Counted`].
/// `tris` is original-order triangles (`&[[Vec3; 3]]`, reached through `bvh.prim_indices`) or
/// the leaf-ordered [`GpuTriangle`]s of [`Bvh::gpu_triangles`]; both give bit-identical
/// answers. Answer `i` is for `rays[i]`. Chunks of [`RAY_CHUNK`] rays run in parallel on the
/// ambient rayon pool; a batch of at most one chunk runs on the calling thread.
pub fn intersect<'t, Q: TraceQuery>(
    bvh: &Bvh,
    tris: impl Into<Triangles<'t>>,
    rays: &[Ray],
    query: &Q,
) -> Q::Output {
    let (hits, stats) = match tris.into() {
        Triangles::Original(tris) => batch::<Q, _>(
            bvh,
            &OriginalOrder {
                tris,
                prim_indices: &bvh.prim_indices,
            },
            rays,
            query.options(),
        ),
        Triangles::LeafOrdered(tris) => batch::<Q, _>(bvh, &LeafOrder(tris), rays, query.options()),
    };
    Q::output(hits, stats)
}

fn batch<Q: TraceQuery, S: TriSource>(
    bvh: &Bvh,
    src: &S,
    rays: &[Ray],
    opts: &TraceOptions,
) -> (Vec<Hit>, TraceStats) {
    chunked(rays, Hit::MISS, EMPTY_STACK, |stack, ray, stats| {
        trace::<Q, S>(bvh, src, ray, opts, stack, stats)
    })
}

/// Each ray's answer and its own work counters: closest hits, or with `any_hit` the first hit
/// found (what an occlusion query stops at). The counts are the ones the GPU's counting
/// `single` kernel reports for the same ray (a test checks them ray for ray).
pub fn intersect_per_ray<'t>(
    bvh: &Bvh,
    tris: impl Into<Triangles<'t>>,
    rays: &[Ray],
    opts: &TraceOptions,
    any_hit: bool,
) -> (Vec<Hit>, Vec<RayStats>) {
    let walker = || BvhWalker {
        bvh,
        opts,
        stack: EMPTY_STACK,
    };
    per_ray(walker, &bvh.prim_indices, tris.into(), rays, any_hit)
}

/// [`intersect_per_ray`]'s traversal state.
struct BvhWalker<'a> {
    bvh: &'a Bvh,
    opts: &'a TraceOptions,
    stack: Stack,
}

impl Walker for BvhWalker<'_> {
    #[inline(always)]
    fn trace<S: TriSource, const ANY: bool>(&mut self, src: &S, ray: &Ray) -> (Hit, RayStats) {
        let (bvh, opts, stack) = (self.bvh, self.opts, &mut self.stack);
        let mut stats = TraceStats::default();
        let h = if ANY {
            trace::<CountedAny, S>(bvh, src, ray, opts, stack, &mut stats)
        } else {
            trace::<Counted, S>(bvh, src, ray, opts, stack, &mut stats)
        };
        (h, RayStats::from_trace(&stats))
    }
}

// ---------------------------------------------------------------------------------------------
// Without a tree

/// The closest hit by testing every triangle (no BVH): the ground truth for tests.
pub fn intersect_brute_force(tris: &[[Vec3; 3]], ray: &Ray, opts: &TraceOptions) -> Hit {
    let mut best = Hit::MISS;
    let Some(mut r) = RayData::new(ray, opts) else {
        return best;
    };
    if opts.is_robust() {
        let b = tris.iter().fold(crate::Aabb::EMPTY, |b, t| {
            b.grow(t[0]).grow(t[1]).grow(t[2])
        });
        r.rescale_for(opts, b.min, b.max);
    }
    let mut t_closest = r.tmax;
    for (p, t) in tris.iter().enumerate() {
        let tri = [t[0].into(), t[1].into(), t[2].into()];
        if let Some((t, u, v)) = ray_tri(&r, &tri, t_closest) {
            t_closest = t;
            best = Hit {
                t,
                prim: p as u32,
                u,
                v,
            };
        }
    }
    best
}

/// One ray against one triangle in the mode of `opts` (`tmin < t < tmax`; `robust` scales
/// the test for the triangle's own bounds); `None` on a miss.
pub fn intersect_triangle(tri: &[Vec3; 3], ray: &Ray, opts: &TraceOptions) -> Option<Hit> {
    let mut r = RayData::new(ray, opts)?;
    let b = crate::Aabb::from_points(tri);
    r.rescale_for(opts, b.min, b.max);
    let v = [tri[0].into(), tri[1].into(), tri[2].into()];
    ray_tri(&r, &v, r.tmax).map(|(t, u, v)| Hit { t, prim: 0, u, v })
}

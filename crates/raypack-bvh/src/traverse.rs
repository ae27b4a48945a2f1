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
//! The stack holds [`TRAVERSE_STACK_SIZE`] `(node, entry t)` entries; a tree that passed
//! [`Bvh::validate`] (depth ≤ [`MAX_DEPTH`](crate::validate::MAX_DEPTH)) never fills it. On a
//! tree that did not pass validation the traversal still ends (at most one visit per node, out of
//! range indices end the ray), but its answer is unspecified.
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
//! # Triangles
//! `tris` passed to [`intersect`] and friends are in **original** order and are reached through
//! `bvh.prim_indices` (leaf slot → original index). The `_leaf_ordered` variants take the
//! leaf-ordered [`GpuTriangle`] buffer of [`Bvh::gpu_triangles`] (what the GPU reads; no
//! indirection). Triangles are two-sided; a hit needs `tmin < t < closest`.
//! [`TriangleTest::Standard`] is Möller & Trumbore (1997) (arranged as in obvhs); [`TriangleTest::Watertight`] is
//! Woop, Benthin & Wald, *Watertight Ray/Triangle Intersection* (JCGT 2013).

use glam::{BVec3A, Vec3, Vec3A, Vec4};
use rayon::prelude::*;

use crate::validate::TRAVERSE_STACK_SIZE;
use crate::{Bvh, BvhNode, GpuTriangle, Hit, Ray};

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
/// The three precision modes of issue 5:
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

/// Degenerate-triangle threshold of both triangle tests (WGSL twin: `DET_EPS` in
/// `shaders/ray_tri.wgsl`, pinned by `raypack-gpu/tests/extremes_gpu.rs`).
///
/// Watertight: a hit is rejected when `|det| ≤ DET_EPS · Σ m_p (n_q + n_r)` over the vertex
/// pairs, where `n_p = |p_x| + |p_y|` are a vertex's sheared ray-space coordinates and
/// `m_p = |p_kx| + |p_ky| + |p_kz| (|S_x| + |S_y|)` the magnitudes they were computed from: a
/// first-order bound on the rounding error of `det = u + v + w` (each sheared coordinate is
/// off by ≤ 4u·m, u = 2⁻²⁴; each edge function by ≤ 6u (m_q n_r + m_r n_q)). Below it the
/// signs of the edge functions — and so `t` — are rounding noise: the triangle is degenerate
/// at f32 resolution as seen along the ray (zero-area and collinear triangles, slivers
/// narrower than the rounding of `v − o`, rays in the triangle's plane). Without it such
/// triangles were hit up to 5e-4 away from them (the extremes suite's degenerate case).
///
/// Standard: rejected when `|det| ≤ DET_EPS · |e1|·|e2|·|d|` (L1 norms): the normal `e1 × e2`
/// is within rounding of zero (a zero-area or collinear triangle whose cross product a
/// fused multiply-add leaves at rounding level, as GPUs do).
pub const WATERTIGHT_DET_EPS: f32 = 4.0 * f32::EPSILON;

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
}

impl TraceStats {
    fn add(mut self, o: Self) -> Self {
        self.rays += o.rays;
        self.nodes_visited += o.nodes_visited;
        self.boxes_tested += o.boxes_tested;
        self.tris_tested += o.tris_tested;
        self
    }
}

// ---------------------------------------------------------------------------------------------
// Per-ray precomputation

/// Ray-space transform of the watertight test.
#[derive(Clone, Copy, Debug)]
struct Shear {
    kx: usize,
    ky: usize,
    kz: usize,
    sx: f32,
    sy: f32,
    sz: f32,
    /// `|sx| + |sy|`, for the rounding bound of [`WATERTIGHT_DET_EPS`].
    sxy: f32,
}

#[derive(Clone, Copy, Debug)]
struct RayData {
    o: Vec3A,
    d: Vec3A,
    inv: Vec3A,
    neg: BVec3A,
    tmin: f32,
    tmax: f32,
    far_scale: f32,
    shear: Option<Shear>,
    /// Robust mode's power-of-two scale of the triangle test ([`crate::robust::ray_scale`]),
    /// `1` otherwise; `inv_scale = 1 / scale` (exact).
    scale: f32,
    inv_scale: f32,
}

impl RayData {
    /// `None` for a ray that cannot hit anything (see the module docs, step 1).
    #[inline]
    fn new(ray: &Ray, opts: &TraceOptions) -> Option<Self> {
        let o = Vec3A::from_array(ray.origin);
        let d = Vec3A::from_array(ray.dir);
        if !(o.is_finite() && d.is_finite() && ray.tmin < ray.tmax) || d == Vec3A::ZERO {
            return None;
        }
        let inv = d.recip();
        let shear = match opts.test {
            TriangleTest::Standard => None,
            TriangleTest::Watertight => {
                // kz: the dominant axis; swap kx, ky when dir[kz] < 0 to keep the winding.
                let da = d.abs().to_array();
                let kz = if da[0] >= da[1] && da[0] >= da[2] {
                    0
                } else if da[1] >= da[2] {
                    1
                } else {
                    2
                };
                let mut kx = (kz + 1) % 3;
                let mut ky = (kx + 1) % 3;
                let dd = d.to_array();
                if dd[kz] < 0.0 {
                    std::mem::swap(&mut kx, &mut ky);
                }
                let (sx, sy) = (dd[kx] / dd[kz], dd[ky] / dd[kz]);
                Some(Shear {
                    kx,
                    ky,
                    kz,
                    sx,
                    sy,
                    sz: 1.0 / dd[kz],
                    sxy: sx.abs() + sy.abs(),
                })
            }
        };
        Some(Self {
            o,
            d,
            inv,
            neg: inv.cmplt(Vec3A::ZERO),
            tmin: ray.tmin,
            tmax: ray.tmax,
            far_scale: if opts.conservative_far() {
                CONSERVATIVE_FAR_SCALE
            } else {
                1.0
            },
            shear,
            scale: 1.0,
            inv_scale: 1.0,
        })
    }

    /// In robust mode, sets the triangle test's scale for the scene bounds `[bmin, bmax]`.
    #[inline]
    fn rescale_for(&mut self, opts: &TraceOptions, bmin: Vec3, bmax: Vec3) {
        if opts.is_robust() {
            self.scale = crate::robust::ray_scale(Vec3::from(self.o), bmin, bmax);
            self.inv_scale = 1.0 / self.scale;
        }
    }
}

// ---------------------------------------------------------------------------------------------
// Ray/box and ray/triangle tests

/// Entry distance of the ray into `node`'s box clipped to `[tmin, t_far]`, or `None` on a miss.
#[inline(always)]
fn ray_box(r: &RayData, node: &BvhNode, t_far: f32) -> Option<f32> {
    // One 16-byte load per corner; the `w` lanes (child index / count bits) are ignored.
    let raw: &[f32; 8] = bytemuck::cast_ref(node);
    let bmin = Vec3A::from_vec4(Vec4::from_slice(&raw[0..4]));
    let bmax = Vec3A::from_vec4(Vec4::from_slice(&raw[4..8]));
    let t0 = (bmin - r.o) * r.inv;
    let t1 = (bmax - r.o) * r.inv;
    // Select near/far planes by the direction's sign (keeps empty boxes empty).
    let near = Vec3A::select(r.neg, t1, t0);
    let far = Vec3A::select(r.neg, t0, t1) * r.far_scale;
    // Merge with the ray interval; a NaN lane (0 · inf) fails the comparison and is ignored.
    let lo = Vec3A::splat(r.tmin);
    let hi = Vec3A::splat(t_far);
    let near = Vec3A::select(near.cmpgt(lo), near, lo);
    let far = Vec3A::select(far.cmplt(hi), far, hi);
    let tn = near.max_element();
    let tf = far.min_element();
    // `tn == +inf` only when 1/dir overflowed (a subnormal direction): nothing can be hit at
    // t = inf (a hit needs t < tmax), and accepting it would visit every box in front of the
    // ray (measured 30,000x the cost of a normal ray). The WGSL twin returns +inf = miss too.
    if tn <= tf && tn < f32::INFINITY {
        Some(tn)
    } else {
        None
    }
}

/// Möller–Trumbore, in the arrangement of madmann91's *An introduction to BVHs* (2021) that
/// obvhs also uses (Cramer's rule with the triangle normal `n = (v0 - v1) × (v2 - v0)`), so that
/// for the same triangle our `t` is bit-identical to obvhs's. Returns `(t, u, v)` with
/// `tmin < t < t_far`; edges inclusive.
#[inline(always)]
fn tri_standard(r: &RayData, v: &[Vec3A; 3], t_far: f32) -> Option<(f32, f32, f32)> {
    let e1 = v[0] - v[1];
    let e2 = v[2] - v[0];
    let n = e1.cross(e2);
    let c = v[0] - r.o;
    let rc = r.d.cross(c);
    let det = n.dot(r.d);
    if det == 0.0 {
        return None; // Parallel to the plane (or a degenerate triangle).
    }
    let inv = 1.0 / det;
    let u = rc.dot(e2) * inv;
    let vv = rc.dot(e1) * inv;
    let w = 1.0 - u - vv;
    // Written so that any NaN fails.
    if !(u >= 0.0 && vv >= 0.0 && w >= 0.0) {
        return None;
    }
    // A normal within rounding of zero: degenerate (see WATERTIGHT_DET_EPS).
    let l1 = |x: Vec3A| x.abs().element_sum();
    if !(det.abs() > WATERTIGHT_DET_EPS * (l1(e1) * l1(e2)) * l1(r.d)) {
        return None;
    }
    let t = n.dot(c) * inv;
    if t > r.tmin && t < t_far {
        Some((t, u, vv))
    } else {
        None
    }
}

/// Woop, Benthin & Wald 2013, two-sided. Returns `(t, u, v)` with `tmin < t < t_far`.
#[inline(always)]
fn tri_watertight(r: &RayData, s: &Shear, v: &[Vec3A; 3], t_far: f32) -> Option<(f32, f32, f32)> {
    // Vertices relative to the origin, then sheared and scaled into ray space.
    let a = (v[0] - r.o).to_array();
    let b = (v[1] - r.o).to_array();
    let c = (v[2] - r.o).to_array();
    let (kx, ky, kz) = (s.kx, s.ky, s.kz);
    // Robust mode: times the per-ray power of two `k` (exact; `1` otherwise), which makes the
    // rest of the test the one of the scene scaled by `k` (see `crate::robust`).
    let k = r.scale;
    let ax = (a[kx] - s.sx * a[kz]) * k;
    let ay = (a[ky] - s.sy * a[kz]) * k;
    let bx = (b[kx] - s.sx * b[kz]) * k;
    let by = (b[ky] - s.sy * b[kz]) * k;
    let cx = (c[kx] - s.sx * c[kz]) * k;
    let cy = (c[ky] - s.sy * c[kz]) * k;
    // Scaled barycentrics (edge functions).
    let mut u = cx * by - cy * bx;
    let mut vv = ax * cy - ay * cx;
    let mut w = bx * ay - by * ax;
    // An edge function exactly zero: the ray passes an edge; decide it in double precision.
    if u == 0.0 || vv == 0.0 || w == 0.0 {
        let (ax, ay, bx, by, cx, cy) = (
            f64::from(ax),
            f64::from(ay),
            f64::from(bx),
            f64::from(by),
            f64::from(cx),
            f64::from(cy),
        );
        u = (cx * by - cy * bx) as f32;
        vv = (ax * cy - ay * cx) as f32;
        w = (bx * ay - by * ax) as f32;
    }
    // Two-sided: all edge functions of one sign.
    if (u < 0.0 || vv < 0.0 || w < 0.0) && (u > 0.0 || vv > 0.0 || w > 0.0) {
        return None;
    }
    let det = u + vv + w;
    // Zero, NaN, or within the rounding error of the edge functions: degenerate as seen along
    // the ray (WATERTIGHT_DET_EPS). Evaluated only for the rare candidates that pass the sign
    // test.
    let m = |p: &[f32; 3]| ((p[kx].abs() + p[ky].abs()) + p[kz].abs() * s.sxy) * k;
    let (ma, mb, mc) = (m(&a), m(&b), m(&c));
    let (na, nb, nc) = (
        ax.abs() + ay.abs(),
        bx.abs() + by.abs(),
        cx.abs() + cy.abs(),
    );
    let err = (ma * (nb + nc) + mb * (na + nc)) + mc * (na + nb);
    if !(det.abs() > WATERTIGHT_DET_EPS * err) {
        return None;
    }
    let az = s.sz * a[kz] * k;
    let bz = s.sz * b[kz] * k;
    let cz = s.sz * c[kz] * k;
    let t_scaled = u * az + vv * bz + w * cz;
    let inv = 1.0 / det;
    // `t_scaled · inv` is `k · t`; dividing by `k` is exact.
    let t = t_scaled * inv * r.inv_scale;
    if t > r.tmin && t < t_far {
        // u weights v0, vv weights v1, w weights v2; Hit.u/v weight v1/v2.
        Some((t, vv * inv, w * inv))
    } else {
        None
    }
}

// ---------------------------------------------------------------------------------------------
// Triangle sources

/// Where the triangle of leaf slot `k` comes from.
trait TriSource: Sync {
    /// The triangle in leaf slot `slot` and its original primitive index.
    fn get(&self, slot: usize) -> Option<([Vec3A; 3], u32)>;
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

type Stack = [(u32, f32); TRAVERSE_STACK_SIZE];

const EMPTY_STACK: Stack = [(0, 0.0); TRAVERSE_STACK_SIZE];

/// Closest hit (`ANY = false`) or first hit (`ANY = true`) of one ray.
#[inline(always)]
fn trace<const ANY: bool, const STATS: bool, S: TriSource>(
    bvh: &Bvh,
    src: &S,
    ray: &Ray,
    opts: &TraceOptions,
    stack: &mut Stack,
    stats: &mut TraceStats,
) -> Hit {
    if STATS {
        stats.rays += 1;
    }
    let mut best = Hit::MISS;
    let Some(mut r) = RayData::new(ray, opts) else {
        return best;
    };
    let nodes = bvh.nodes.as_slice();
    let Some(root) = nodes.first() else {
        return best;
    };
    r.rescale_for(opts, Vec3::from_array(root.min), Vec3::from_array(root.max));
    if STATS {
        stats.boxes_tested += 1;
    }
    if ray_box(&r, root, r.tmax).is_none() {
        return best;
    }
    let mut t_closest = r.tmax;
    let mut sp = 0usize;
    let mut node = 0usize;
    // At most one visit per node in a tree; more means the tree is corrupt.
    let mut budget = nodes.len();
    loop {
        if budget == 0 {
            break;
        }
        budget -= 1;
        if STATS {
            stats.nodes_visited += 1;
        }
        let n = &nodes[node];
        if n.is_leaf() {
            // Leaf: test its triangles.
            let first = n.left_or_first as usize;
            for slot in first..first + n.count as usize {
                let Some((tri, prim)) = src.get(slot) else {
                    break;
                };
                if STATS {
                    stats.tris_tested += 1;
                }
                let h = match &r.shear {
                    None => tri_standard(&r, &tri, t_closest),
                    Some(s) => tri_watertight(&r, s, &tri, t_closest),
                };
                if let Some((t, u, v)) = h {
                    t_closest = t;
                    best = Hit { t, prim, u, v };
                    if ANY {
                        return best;
                    }
                }
            }
        } else {
            // Inner node: test both children, descend into the nearer.
            let c = n.left_or_first as usize;
            if c + 1 >= nodes.len() {
                break;
            }
            if STATS {
                stats.boxes_tested += 2;
            }
            let tl = ray_box(&r, &nodes[c], t_closest);
            let tr = ray_box(&r, &nodes[c + 1], t_closest);
            match (tl, tr) {
                (Some(a), Some(b)) => {
                    let (near, far, t_far) = if b < a { (c + 1, c, a) } else { (c, c + 1, b) };
                    if sp == TRAVERSE_STACK_SIZE {
                        break; // Only an unvalidated tree gets here.
                    }
                    stack[sp] = (far as u32, t_far);
                    sp += 1;
                    node = near;
                    continue;
                }
                (Some(_), None) => {
                    node = c;
                    continue;
                }
                (None, Some(_)) => {
                    node = c + 1;
                    continue;
                }
                (None, None) => {}
            }
        }
        // Pop the next node still in front of the closest hit.
        loop {
            if sp == 0 {
                return best;
            }
            sp -= 1;
            let (i, t) = stack[sp];
            if t <= t_closest {
                node = i as usize;
                break;
            }
        }
    }
    best
}

/// Rays per rayon task in the batched queries.
pub const RAY_CHUNK: usize = 1024;

fn batch<const ANY: bool, S: TriSource>(
    bvh: &Bvh,
    src: &S,
    rays: &[Ray],
    opts: &TraceOptions,
) -> Vec<Hit> {
    let mut out = vec![Hit::MISS; rays.len()];
    out.par_chunks_mut(RAY_CHUNK)
        .zip(rays.par_chunks(RAY_CHUNK))
        .for_each(|(hits, rays)| {
            let mut stack = EMPTY_STACK;
            let mut stats = TraceStats::default();
            for (h, ray) in hits.iter_mut().zip(rays) {
                *h = trace::<ANY, false, S>(bvh, src, ray, opts, &mut stack, &mut stats);
            }
        });
    out
}

fn batch_stats<S: TriSource>(
    bvh: &Bvh,
    src: &S,
    rays: &[Ray],
    opts: &TraceOptions,
) -> (Vec<Hit>, TraceStats) {
    let mut out = vec![Hit::MISS; rays.len()];
    let stats = out
        .par_chunks_mut(RAY_CHUNK)
        .zip(rays.par_chunks(RAY_CHUNK))
        .map(|(hits, rays)| {
            let mut stack = EMPTY_STACK;
            let mut stats = TraceStats::default();
            for (h, ray) in hits.iter_mut().zip(rays) {
                *h = trace::<false, true, S>(bvh, src, ray, opts, &mut stack, &mut stats);
            }
            stats
        })
        .reduce(TraceStats::default, TraceStats::add);
    (out, stats)
}

fn original<'a>(bvh: &'a Bvh, tris: &'a [[Vec3; 3]]) -> OriginalOrder<'a> {
    OriginalOrder {
        tris,
        prim_indices: &bvh.prim_indices,
    }
}

// ---------------------------------------------------------------------------------------------
// Public queries

/// Closest hit of one ray; `tris` in original order (see the module docs).
pub fn intersect_ray(bvh: &Bvh, tris: &[[Vec3; 3]], ray: &Ray, opts: &TraceOptions) -> Hit {
    let mut stack = EMPTY_STACK;
    trace::<false, false, _>(
        bvh,
        &original(bvh, tris),
        ray,
        opts,
        &mut stack,
        &mut TraceStats::default(),
    )
}

/// Closest hit of one ray, counting work into `stats`.
pub fn intersect_ray_stats(
    bvh: &Bvh,
    tris: &[[Vec3; 3]],
    ray: &Ray,
    opts: &TraceOptions,
    stats: &mut TraceStats,
) -> Hit {
    let mut stack = EMPTY_STACK;
    trace::<false, true, _>(bvh, &original(bvh, tris), ray, opts, &mut stack, stats)
}

/// True when anything lies on the ray in `(tmin, tmax)` (any-hit: stops at the first hit).
pub fn occluded_ray(bvh: &Bvh, tris: &[[Vec3; 3]], ray: &Ray, opts: &TraceOptions) -> bool {
    let mut stack = EMPTY_STACK;
    trace::<true, false, _>(
        bvh,
        &original(bvh, tris),
        ray,
        opts,
        &mut stack,
        &mut TraceStats::default(),
    )
    .is_hit()
}

/// Closest hits of many rays, in parallel over chunks of [`RAY_CHUNK`] rays (ambient rayon
/// pool). `hits[i]` answers `rays[i]`.
pub fn intersect(bvh: &Bvh, tris: &[[Vec3; 3]], rays: &[Ray], opts: &TraceOptions) -> Vec<Hit> {
    batch::<false, _>(bvh, &original(bvh, tris), rays, opts)
}

/// [`intersect`] plus work counters summed over all rays.
pub fn intersect_stats(
    bvh: &Bvh,
    tris: &[[Vec3; 3]],
    rays: &[Ray],
    opts: &TraceOptions,
) -> (Vec<Hit>, TraceStats) {
    batch_stats(bvh, &original(bvh, tris), rays, opts)
}

/// Any-hit answers of many rays, in parallel.
pub fn occluded(bvh: &Bvh, tris: &[[Vec3; 3]], rays: &[Ray], opts: &TraceOptions) -> Vec<bool> {
    batch::<true, _>(bvh, &original(bvh, tris), rays, opts)
        .iter()
        .map(Hit::is_hit)
        .collect()
}

/// [`intersect_ray`] on the leaf-ordered triangles of [`Bvh::gpu_triangles`].
pub fn intersect_ray_leaf_ordered(
    bvh: &Bvh,
    tris: &[GpuTriangle],
    ray: &Ray,
    opts: &TraceOptions,
) -> Hit {
    let mut stack = EMPTY_STACK;
    trace::<false, false, _>(
        bvh,
        &LeafOrder(tris),
        ray,
        opts,
        &mut stack,
        &mut TraceStats::default(),
    )
}

/// [`occluded_ray`] on leaf-ordered triangles.
pub fn occluded_ray_leaf_ordered(
    bvh: &Bvh,
    tris: &[GpuTriangle],
    ray: &Ray,
    opts: &TraceOptions,
) -> bool {
    let mut stack = EMPTY_STACK;
    trace::<true, false, _>(
        bvh,
        &LeafOrder(tris),
        ray,
        opts,
        &mut stack,
        &mut TraceStats::default(),
    )
    .is_hit()
}

/// [`intersect`] on leaf-ordered triangles (no `prim_indices` indirection).
pub fn intersect_leaf_ordered(
    bvh: &Bvh,
    tris: &[GpuTriangle],
    rays: &[Ray],
    opts: &TraceOptions,
) -> Vec<Hit> {
    batch::<false, _>(bvh, &LeafOrder(tris), rays, opts)
}

/// [`intersect_stats`] on leaf-ordered triangles.
pub fn intersect_leaf_ordered_stats(
    bvh: &Bvh,
    tris: &[GpuTriangle],
    rays: &[Ray],
    opts: &TraceOptions,
) -> (Vec<Hit>, TraceStats) {
    batch_stats(bvh, &LeafOrder(tris), rays, opts)
}

/// [`occluded`] on leaf-ordered triangles.
pub fn occluded_leaf_ordered(
    bvh: &Bvh,
    tris: &[GpuTriangle],
    rays: &[Ray],
    opts: &TraceOptions,
) -> Vec<bool> {
    batch::<true, _>(bvh, &LeafOrder(tris), rays, opts)
        .iter()
        .map(Hit::is_hit)
        .collect()
}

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
        let h = match &r.shear {
            None => tri_standard(&r, &tri, t_closest),
            Some(s) => tri_watertight(&r, s, &tri, t_closest),
        };
        if let Some((t, u, v)) = h {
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

/// One ray against one triangle with the chosen test (`tmin < t < tmax`); `None` on a miss.
pub fn intersect_triangle(tri: &[Vec3; 3], ray: &Ray, test: TriangleTest) -> Option<Hit> {
    intersect_triangle_with(
        tri,
        ray,
        &TraceOptions {
            test,
            conservative_slabs: false,
        },
    )
}

/// [`intersect_triangle`] in any mode; `robust` scales the test for the triangle's own bounds.
pub fn intersect_triangle_with(tri: &[Vec3; 3], ray: &Ray, opts: &TraceOptions) -> Option<Hit> {
    let mut r = RayData::new(ray, opts)?;
    let b = crate::Aabb::from_points(tri);
    r.rescale_for(opts, b.min, b.max);
    let v = [tri[0].into(), tri[1].into(), tri[2].into()];
    let h = match &r.shear {
        None => tri_standard(&r, &v, r.tmax),
        Some(s) => tri_watertight(&r, s, &v, r.tmax),
    };
    h.map(|(t, u, v)| Hit { t, prim: 0, u, v })
}

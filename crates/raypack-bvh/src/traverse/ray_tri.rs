//! Ray/triangle tests (the twins of `shaders/ray_tri.wgsl`): Möller–Trumbore (`standard`) and
//! Woop, Benthin & Wald's watertight test with its per-ray shear, both two-sided.

use glam::Vec3A;

use super::ray_box::RayData;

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

/// Ray-space transform of the watertight test.
#[derive(Clone, Copy, Debug)]
pub(super) struct Shear {
    kx: usize,
    ky: usize,
    kz: usize,
    sx: f32,
    sy: f32,
    sz: f32,
    /// `|sx| + |sy|`, for the rounding bound of [`WATERTIGHT_DET_EPS`].
    sxy: f32,
}

impl Shear {
    /// The shear of direction `d` (finite, non-zero).
    #[inline]
    pub(super) fn new(d: Vec3A) -> Self {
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
        Self {
            kx,
            ky,
            kz,
            sx,
            sy,
            sz: 1.0 / dd[kz],
            sxy: sx.abs() + sy.abs(),
        }
    }
}

/// The ray's triangle test against `v`: `(t, u, v)` with `tmin < t < t_far`, or `None`.
#[inline(always)]
pub(super) fn ray_tri(r: &RayData, v: &[Vec3A; 3], t_far: f32) -> Option<(f32, f32, f32)> {
    match &r.shear {
        None => tri_standard(r, v, t_far),
        Some(s) => tri_watertight(r, s, v, t_far),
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

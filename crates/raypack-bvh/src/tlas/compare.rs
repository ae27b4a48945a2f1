//! The equality of a two-level scene with its flattened twin, ray for ray: both miss, or both
//! hit the same triangle (instance and primitive) with `t` within [`T_REL_TOL`] relative
//! (with [`crate::compare::t_tolerance`]'s ulp floor for rays that start on a surface). Two
//! exceptions, counted apart: a ray whose hit point lies within [`EDGE_REL_TOL`] of an edge of
//! the triangle hit (relative to the magnitude of the coordinates: the transforms round the
//! vertices or the ray by a few ulps of them) may hit the neighbour or miss; and two
//! coincident triangles (each one's hit point on the other, at the same `t`) may swap.

use std::fmt;

use glam::{DVec3, Vec3};

use super::InstanceHit;
use crate::compare::{T_ULP_FLOOR, t_tolerance};
use crate::{Hit, Ray};

/// Relative `t` tolerance.
pub const T_REL_TOL: f64 = 1e-5;
/// Distance to an edge, relative to `|origin|∞ + |hit point|∞`, below which either
/// neighbour may win.
pub const EDGE_REL_TOL: f64 = 1e-6;

/// One ray on which the two answers differ beyond the rule.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FlatDiff {
    pub ray: usize,
    pub origin: [f32; 3],
    pub dir: [f32; 3],
    /// The two-level answer and its flattened index (`u32::MAX` for a miss).
    pub instanced: InstanceHit,
    pub instanced_flat: u32,
    pub flat: Hit,
}

/// The outcome of [`compare_flattened`].
#[derive(Clone, Debug, Default, PartialEq)]
pub struct FlatComparison {
    pub rays: usize,
    pub hits: usize,
    /// Same triangle, same `t`.
    pub agree: usize,
    /// Different answers at an edge.
    pub edge: usize,
    /// Different triangles that coincide at the hit point.
    pub coincident: usize,
    /// Every ray that differs beyond the rule (the first ones are printed).
    pub differ: Vec<FlatDiff>,
}

impl FlatComparison {
    pub fn is_equal(&self) -> bool {
        self.differ.is_empty()
    }
}

impl fmt::Display for FlatComparison {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "{} rays, {} hits: {} agree, {} at edges, {} on coincident triangles, {} differ",
            self.rays,
            self.hits,
            self.agree,
            self.edge,
            self.coincident,
            self.differ.len()
        )?;
        for d in self.differ.iter().take(8) {
            write!(
                f,
                "\n  ray {} o={:?} d={:?}: instanced instance {} prim {} (flat {}) t={}, \
                 flattened prim {} t={}",
                d.ray,
                d.origin,
                d.dir,
                d.instanced.instance,
                d.instanced.hit.prim,
                d.instanced_flat,
                d.instanced.hit.t,
                d.flat.prim,
                d.flat.t
            )?;
        }
        Ok(())
    }
}

/// The `t` tolerance of one hit: [`T_REL_TOL`] relative, [`crate::compare::t_tolerance`]'s ulp
/// floor, and that floor divided by the cosine between the ray and the triangle (`tri`): a
/// surface moved by a few ulps moves a grazing hit along the ray by that much more.
fn t_tol(ray: &Ray, t: f64, tri: Option<&[Vec3; 3]>) -> f64 {
    let base = t_tolerance(ray, t).max(T_REL_TOL * t);
    let Some([a, b, c]) = tri else {
        return base;
    };
    let n = (*b - *a)
        .as_dvec3()
        .cross((*c - *a).as_dvec3())
        .normalize_or_zero();
    let d = ray.d().as_dvec3().normalize_or_zero();
    let cos = n.dot(d).abs().max(1e-6);
    let o = ray.o().as_dvec3();
    let p = o + ray.d().as_dvec3() * t;
    let floor =
        T_ULP_FLOOR * f64::from(f32::EPSILON) * (o.abs().max_element() + p.abs().max_element())
            / ray.d().as_dvec3().length();
    if floor.is_finite() {
        base.max(floor / cos)
    } else {
        base
    }
}

/// Distance from `p` to the nearest edge line of `tri`, in f64.
fn edge_distance(tri: &[Vec3; 3], p: DVec3) -> f64 {
    let v = tri.map(|x| x.as_dvec3());
    (0..3)
        .map(|k| {
            let (a, b) = (v[k], v[(k + 1) % 3]);
            let e = b - a;
            let l = e.length();
            if l > 0.0 {
                (p - a).cross(e).length() / l
            } else {
                (p - a).length()
            }
        })
        .fold(f64::INFINITY, f64::min)
}

/// Whether `p` lies in `tri`'s plane and inside it, to `tol`.
fn on_triangle(tri: &[Vec3; 3], p: DVec3, tol: f64) -> bool {
    let [a, b, c] = tri.map(|x| x.as_dvec3());
    let n = (b - a).cross(c - a);
    let len = n.length();
    if !(len > 0.0) {
        return false;
    }
    let nu = n / len;
    if (p - a).dot(nu).abs() > tol {
        return false;
    }
    [(a, b), (b, c), (c, a)]
        .iter()
        .all(|&(x, y)| (y - x).cross(p - x).dot(nu) >= -tol * (y - x).length())
}

/// Compares the two-level answers `inst` with the flattened scene's `flat` for `rays` (see
/// the module docs). `flat_tris` are the flattened scene's world-space triangles and
/// `flat_of(instance, prim)` the flattened index of a two-level hit.
pub fn compare_flattened(
    rays: &[Ray],
    inst: &[InstanceHit],
    flat: &[Hit],
    flat_tris: &[[Vec3; 3]],
    flat_of: impl Fn(u32, u32) -> u32,
) -> FlatComparison {
    let mut out = FlatComparison {
        rays: rays.len(),
        ..FlatComparison::default()
    };
    for (i, ((ray, a), b)) in rays.iter().zip(inst).zip(flat).enumerate() {
        let fa = if a.is_hit() {
            flat_of(a.instance, a.hit.prim)
        } else {
            u32::MAX
        };
        out.hits += usize::from(b.is_hit());
        let point = |t: f32| ray.o().as_dvec3() + ray.d().as_dvec3() * f64::from(t);
        let scale = |p: DVec3| ray.o().as_dvec3().abs().max_element() + p.abs().max_element();
        let near_edge = |prim: u32, t: f32| {
            let p = point(t);
            flat_tris
                .get(prim as usize)
                .is_some_and(|tri| edge_distance(tri, p) <= EDGE_REL_TOL * scale(p))
        };
        let verdict = match (a.is_hit(), b.is_hit()) {
            (false, false) => Some(&mut out.agree),
            (true, true) => {
                let (ta, tb) = (f64::from(a.hit.t), f64::from(b.t));
                let close =
                    (ta - tb).abs() <= t_tol(ray, ta.max(tb), flat_tris.get(b.prim as usize));
                if fa == b.prim && close {
                    Some(&mut out.agree)
                } else if near_edge(fa, a.hit.t) || near_edge(b.prim, b.t) {
                    Some(&mut out.edge)
                } else if close && {
                    let p = point(b.t);
                    let tol = EDGE_REL_TOL * scale(p);
                    flat_tris
                        .get(fa as usize)
                        .is_some_and(|t| on_triangle(t, p, tol))
                } {
                    Some(&mut out.coincident)
                } else {
                    None
                }
            }
            (true, false) => near_edge(fa, a.hit.t).then_some(&mut out.edge),
            (false, true) => near_edge(b.prim, b.t).then_some(&mut out.edge),
        };
        match verdict {
            Some(n) => *n += 1,
            None => out.differ.push(FlatDiff {
                ray: i,
                origin: ray.origin,
                dir: ray.dir,
                instanced: *a,
                instanced_flat: fa,
                flat: *b,
            }),
        }
    }
    out
}

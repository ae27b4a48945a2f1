//! The primitive data a build reads: [`Box3A`], the SIMD box of the builders' hot loops, and
//! [`Prims`], one finite box and centroid per primitive after sanitizing degenerate input.

use glam::{Vec3, Vec3A};

use super::PARALLEL_MIN_PRIMS;
use crate::Aabb;

/// A box in SIMD form (the builders' hot loops); `w` lanes are don't-care.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct Box3A {
    pub min: Vec3A,
    pub max: Vec3A,
}

impl Box3A {
    pub const EMPTY: Self = Self {
        min: Vec3A::INFINITY,
        max: Vec3A::NEG_INFINITY,
    };

    #[inline(always)]
    pub fn union(self, o: Self) -> Self {
        Self {
            min: self.min.min(o.min),
            max: self.max.max(o.max),
        }
    }

    #[inline(always)]
    pub fn grow(self, p: Vec3A) -> Self {
        Self {
            min: self.min.min(p),
            max: self.max.max(p),
        }
    }

    /// Half the surface area; zero for the empty box.
    #[inline(always)]
    pub fn half_area(&self) -> f32 {
        let e = (self.max - self.min).max(Vec3A::ZERO);
        e.x * e.y + e.y * e.z + e.z * e.x
    }

    pub fn to_aabb(self) -> Aabb {
        Aabb::new(self.min.into(), self.max.into())
    }

    /// Index of the axis of largest extent (x on ties).
    pub fn largest_axis(&self) -> usize {
        let e = (self.max - self.min).max(Vec3A::ZERO);
        if e.x >= e.y && e.x >= e.z {
            0
        } else if e.y >= e.z {
            1
        } else {
            2
        }
    }
}

impl From<Aabb> for Box3A {
    fn from(b: Aabb) -> Self {
        Self {
            min: b.min.into(),
            max: b.max.into(),
        }
    }
}

/// The sanitized primitive data a build reads: one finite box and centroid per primitive.
#[derive(Debug)]
pub(crate) struct Prims {
    pub boxes: Vec<Box3A>,
    pub centroids: Vec<Vec3A>,
}

impl Prims {
    pub(super) fn new(boxes: &[Aabb], centroids: &[Vec3], parallel: bool) -> Self {
        let valid_box =
            |b: &Aabb| b.min.is_finite() && b.max.is_finite() && b.min.cmple(b.max).all();
        // Substitute centroid for primitives with neither a valid box nor a finite centroid:
        // the centre of all finite centroids of valid boxes (the origin if there are none).
        let mut cb = Aabb::EMPTY;
        for (b, c) in boxes.iter().zip(centroids) {
            if valid_box(b) && c.is_finite() {
                cb = cb.grow(*c);
            }
        }
        let fallback = if cb.is_empty() {
            Vec3::ZERO
        } else {
            cb.center()
        };
        let fix = |(b, c): (&Aabb, &Vec3)| -> (Box3A, Vec3A) {
            if valid_box(b) {
                let c = if c.is_finite() { *c } else { b.center() };
                (Box3A::from(*b), c.into())
            } else {
                let c = if c.is_finite() { *c } else { fallback };
                (
                    Box3A {
                        min: c.into(),
                        max: c.into(),
                    },
                    c.into(),
                )
            }
        };
        let (boxes, centroids) = if parallel && boxes.len() >= PARALLEL_MIN_PRIMS {
            use rayon::prelude::*;
            boxes.par_iter().zip(centroids.par_iter()).map(fix).unzip()
        } else {
            boxes.iter().zip(centroids).map(fix).unzip()
        };
        Self { boxes, centroids }
    }

    /// Boxes and box centres of triangles; falls back to [`Prims::new`]'s sanitizing when a
    /// triangle has a non-finite vertex.
    pub(super) fn from_triangles(tris: &[[Vec3; 3]], parallel: bool) -> Self {
        // Boxes and centres in one pass; the finiteness check after it.
        let one = |t: &[Vec3; 3]| {
            let b = tri_box(t);
            (b, (b.min + b.max) * 0.5)
        };
        let (boxes, centroids): (Vec<Box3A>, Vec<Vec3A>) =
            if parallel && tris.len() >= PARALLEL_MIN_PRIMS {
                use rayon::prelude::*;
                tris.par_iter().map(one).unzip()
            } else {
                tris.iter().map(one).unzip()
            };
        if boxes.iter().all(|b| b.min.is_finite() && b.max.is_finite()) {
            return Self { boxes, centroids };
        }
        let boxes: Vec<Aabb> = boxes.into_iter().map(Box3A::to_aabb).collect();
        let centroids: Vec<Vec3> = boxes.iter().map(Aabb::center).collect();
        Self::new(&boxes, &centroids, parallel)
    }

    pub fn len(&self) -> usize {
        self.boxes.len()
    }
}

#[inline]
pub(super) fn tri_box(t: &[Vec3; 3]) -> Box3A {
    let (a, b, c) = (Vec3A::from(t[0]), Vec3A::from(t[1]), Vec3A::from(t[2]));
    Box3A {
        min: a.min(b).min(c),
        max: a.max(b).max(c),
    }
}

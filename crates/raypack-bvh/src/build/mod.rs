//! BVH builders: exact SAH by full sweep, binned SAH in 1D and 3D, and a hybrid of binned 3D
//! (large nodes) and the exact sweep (small nodes).
//!
//! A builder takes only primitive boxes and centroids plus a [`BuildConfig`] (after
//! madmann91/bvh v2); [`build_triangles`] is the triangle layer on top.
//!
//! # Cost model
//! Every builder minimises the surface area heuristic (Goldsmith & Salmon 1987; MacDonald &
//! Booth 1990): splitting a node `N` into `L` and `R` costs
//! `C_trav + C_isect · (A(L)·|L| + A(R)·|R|) / A(N)`, keeping it as a leaf costs
//! `C_isect · |N|`. A node becomes a leaf when it holds at most `min_leaf_size` primitives, or
//! when the leaf is no more expensive than the best split and it holds at most
//! `max_leaf_size` primitives; above `max_leaf_size` a split is forced.
//!
//! # Degenerate input
//! - A primitive whose box is not finite (NaN or infinite coordinates) or inverted is replaced
//!   by a zero-area point box at a substitute centroid (its own finite centroid if it has one,
//!   else the centre of the valid centroids). It is still referenced exactly once, in some leaf;
//!   it adds nothing to any node's area.
//! - A non-finite centroid of a valid box is replaced by the box centre.
//! - When a split must be made but no split reduces the summed child area (all centroids
//!   equal, identical boxes, zero-area nodes), the node is split at the median primitive instead
//!   (an object median on the largest centroid axis, ties broken by primitive index).
//! - Depth is bounded: once `depth + 1 + ceil(log2(n)) > MAX_DEPTH` would be at risk, the
//!   builder switches to median splits, so every tree satisfies `depth() <= MAX_DEPTH`.
//!
//! # Layout and determinism
//! The tree is written in [`BvhNode`] layout: node 0 is the root; the two children of an inner
//! node are adjacent, at `left_or_first` and `left_or_first + 1`; nodes are in depth-first order
//! (a node's child pair, then the left child's subtree, then the right child's). With rayon the
//! two subtrees of a large node are built into separate node vectors and concatenated in that
//! same fixed order, so the tree is bit-identical for any thread count. A hybrid build hands a
//! small node to the sweep builder on the calling thread (below the fork threshold), so the
//! same holds for it.

mod binned;
mod config;
mod prims;
mod sweep;
mod task;

use binned::half_areas;
use bytemuck::Zeroable;
use glam::{Vec3, Vec3A};

pub use config::{
    BuildConfig, DEFAULT_PRIMS_PER_BIN, DEFAULT_SWEEP_BELOW, MAX_BINS, PARALLEL_MIN_PRIMS, Strategy,
};
use prims::{Box3A, Prims, tri_box};
use task::{Ctx, Decision, NodeTask, decide, grow};

use crate::{Aabb, Bvh, BvhNode};

/// Builds a BVH over primitives given by their boxes and centroids (`boxes[i]` and
/// `centroids[i]` describe primitive `i`; if the slices differ in length the extra entries of the
/// longer one are ignored, with a warning). Never panics; see the module docs for degenerate
/// input. An empty input gives an empty tree (no nodes).
pub fn build(boxes: &[Aabb], centroids: &[Vec3], config: &BuildConfig) -> Bvh {
    let config = config.sanitized();
    let n = boxes.len().min(centroids.len());
    if boxes.len() != centroids.len() {
        log::warn!(
            "build: {} boxes but {} centroids; using {n}",
            boxes.len(),
            centroids.len()
        );
    }
    let n = n.min(u32::MAX as usize - 1);
    let run = || {
        let prims = Prims::new(&boxes[..n], &centroids[..n], config.threads != 1);
        build_prims(&prims, &config)
    };
    with_threads(config.threads, run)
}

/// Builds a BVH over triangles: boxes and centroids (box centres) are computed here, then
/// [`build`] runs. Build time therefore includes the box computation, as the table
/// times it.
pub fn build_triangles(tris: &[[Vec3; 3]], config: &BuildConfig) -> Bvh {
    let config = config.sanitized();
    with_threads(config.threads, || {
        let tris = &tris[..tris.len().min(u32::MAX as usize - 1)];
        let parallel = config.threads != 1;
        if config.strategy != Strategy::SweepSah {
            // Binned: the 32-byte references straight from the triangles, in one pass.
            if let Some(refs) = binned_refs_of_triangles(tris, parallel) {
                return build_binned(refs, &config);
            }
        }
        let prims = Prims::from_triangles(tris, parallel);
        build_prims(&prims, &config)
    })
}

/// The boxes of `tris` as binned references ([`binned::BoxRef`]: centroid = box centre, as
/// [`Prims::from_triangles`] computes it), or `None` when a vertex is not finite (the caller
/// then sanitizes through [`Prims`]).
fn binned_refs_of_triangles(tris: &[[Vec3; 3]], parallel: bool) -> Option<Vec<binned::BoxRef>> {
    use binned::PrimRef;
    let one = |t: &[Vec3; 3]| {
        let b = tri_box(t);
        (
            binned::BoxRef::new(b, Vec3A::ZERO),
            b.min.is_finite() && b.max.is_finite(),
        )
    };
    let mut refs = Vec::with_capacity(tris.len());
    let ok = if parallel && tris.len() >= PARALLEL_MIN_PRIMS {
        use rayon::prelude::*;
        tris.par_iter()
            .map(|t| one(t).0)
            .collect_into_vec(&mut refs);
        refs.par_iter().all(|r| {
            let b = r.bounds();
            b.min.is_finite() && b.max.is_finite()
        })
    } else {
        let mut ok = true;
        refs.extend(tris.iter().map(|t| {
            let (r, o) = one(t);
            ok &= o;
            r
        }));
        ok
    };
    ok.then_some(refs)
}

/// Runs `f` single-threaded, on the ambient pool, or on a dedicated pool of `threads`.
fn with_threads<R: Send>(threads: usize, f: impl FnOnce() -> R + Send) -> R {
    if threads <= 1 {
        return f();
    }
    match rayon::ThreadPoolBuilder::new().num_threads(threads).build() {
        Ok(pool) => pool.install(f),
        Err(e) => {
            log::warn!("could not start a {threads}-thread pool ({e}); using the ambient pool");
            f()
        }
    }
}

fn build_prims(prims: &Prims, config: &BuildConfig) -> Bvh {
    let n = prims.len();
    if n == 0 {
        return Bvh::default();
    }
    match config.strategy {
        Strategy::SweepSah => {
            let ctx = Ctx {
                config,
                parallel: config.threads != 1,
            };
            let mut nodes = new_nodes(n, config);
            let mut sorted = sweep::SortedAxes::new(prims, ctx.parallel);
            let task = sweep::SweepTask::root(prims, &mut sorted);
            grow(&ctx, task, 0, 1, &mut nodes);
            Bvh {
                nodes,
                prim_indices: sorted.into_order(),
            }
        }
        Strategy::Binned1d | Strategy::Binned3d | Strategy::Binned3dSweep => {
            use binned::PrimRef;
            let pairs = prims.boxes.iter().zip(&prims.centroids);
            if pairs.clone().all(|(b, &c)| binned::is_box_centre(b, c)) {
                let refs = pairs.map(|(&b, &c)| binned::BoxRef::new(b, c)).collect();
                build_binned(refs, config)
            } else {
                let refs = pairs
                    .map(|(&b, &c)| binned::CentroidRef::new(b, c))
                    .collect();
                build_binned(refs, config)
            }
        }
    }
}

/// The node vector with room for every node a build can make, the root slot pushed.
fn new_nodes(n: usize, config: &BuildConfig) -> Vec<BvhNode> {
    let mut nodes = Vec::with_capacity(2 * n.div_ceil(config.min_leaf_size as usize).max(1));
    nodes.push(BvhNode::zeroed());
    nodes
}

/// A binned build over the references (primitive `i` = `refs[i]`).
fn build_binned<R: binned::PrimRef>(mut refs: Vec<R>, config: &BuildConfig) -> Bvh {
    let n = refs.len();
    if n == 0 {
        return Bvh::default();
    }
    let ctx = Ctx {
        config,
        parallel: config.threads != 1,
    };
    let mut nodes = new_nodes(n, config);
    let mut ids: Vec<u32> = (0..n as u32).collect();
    let mut alt_refs = refs.clone();
    let mut alt_ids = vec![0u32; n];
    grow(
        &ctx,
        binned::BinnedTask::root(&mut refs, &mut ids, &mut alt_refs, &mut alt_ids),
        0,
        1,
        &mut nodes,
    );
    Bvh {
        nodes,
        prim_indices: ids,
    }
}

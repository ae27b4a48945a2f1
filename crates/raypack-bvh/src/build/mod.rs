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
mod sweep;

use binned::half_areas;

use glam::{Vec3, Vec3A};

use crate::validate::MAX_DEPTH;
use crate::{Aabb, Bvh, BvhNode};

/// Which builder to run.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Strategy {
    /// Exact SAH: every object split along every axis is evaluated by a full sweep over the
    /// primitives sorted by centroid (MacDonald & Booth 1990). The quality reference.
    SweepSah,
    /// Binned SAH along the axis of largest centroid extent only (Wald 2007, as the "1D"
    /// variant compared by Günther et al. 2007).
    Binned1d,
    /// Binned SAH along all three axes (Wald 2007; the "3D" variant of Günther et al. 2007).
    Binned3d,
    /// Hybrid: binned SAH along all three axes for the large nodes, with
    /// [`BuildConfig::prims_per_bin`] adding bins where a node is large (plain binning loses
    /// most at the top of the tree: 16 bins across a million primitives), and the exact sweep
    /// for every node of at most [`BuildConfig::sweep_below`] primitives with its whole
    /// subtree (where `n log n` is small). Measured quality and cost: `benches/RESULTS.md`.
    Binned3dSweep,
}

impl Strategy {
    /// Every strategy: the paper's three (exact, 1D, 3D), then the hybrid.
    pub const ALL: [Strategy; 4] = [
        Strategy::SweepSah,
        Strategy::Binned1d,
        Strategy::Binned3d,
        Strategy::Binned3dSweep,
    ];

    /// A short snake_case name (`sweep_sah`, `binned_1d`, `binned_3d`, `binned_3d_sweep`).
    pub fn name(self) -> &'static str {
        match self {
            Strategy::SweepSah => "sweep_sah",
            Strategy::Binned1d => "binned_1d",
            Strategy::Binned3d => "binned_3d",
            Strategy::Binned3dSweep => "binned_3d_sweep",
        }
    }

    /// The strategy of a [`Strategy::name`].
    pub fn from_name(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|s| s.name() == name)
    }
}

impl std::fmt::Display for Strategy {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// Builder settings. Out-of-range values are clamped (with a `log` warning), never a panic.
#[derive(Clone, Debug, PartialEq)]
pub struct BuildConfig {
    pub strategy: Strategy,
    /// Bins per axis for the binned strategies, clamped to `2..=MAX_BINS`. Ignored by the sweep.
    pub bins: u32,
    /// [`Strategy::Binned3dSweep`] only: a node of at most this many primitives is built, with
    /// its whole subtree, by the exact sweep (clamped to at most [`PARALLEL_MIN_PRIMS`]).
    pub sweep_below: u32,
    /// [`Strategy::Binned3dSweep`] only: a node of `n` primitives (above `sweep_below`) is
    /// binned with `max(bins, min(MAX_BINS, n / prims_per_bin))` bins per axis, so the top of
    /// the tree, where a misplaced split costs most, is split almost as finely as the exact
    /// sweep would; `0` keeps `bins` everywhere. The binning pass is `O(n)` whatever the bin
    /// count, so this adds only the `O(bins)` boundary sweeps.
    pub prims_per_bin: u32,
    /// A node with more primitives than this is always split (clamped to at least 1).
    pub max_leaf_size: u32,
    /// A node with at most this many primitives is always a leaf (clamped to
    /// `1..=max_leaf_size`).
    pub min_leaf_size: u32,
    /// SAH cost of traversing one inner node (`C_trav`).
    pub traversal_cost: f32,
    /// SAH cost of intersecting one primitive (`C_isect`).
    pub intersection_cost: f32,
    /// Threads: `1` builds on the calling thread with no rayon at all; `0` forks subtrees onto
    /// the ambient rayon pool (use `ThreadPool::install` to choose its size); `n > 1` builds
    /// on a dedicated pool of `n` threads. The tree is the same for every value.
    pub threads: usize,
}

/// The default [`BuildConfig::sweep_below`].
pub const DEFAULT_SWEEP_BELOW: u32 = 256;

/// The default [`BuildConfig::prims_per_bin`].
pub const DEFAULT_PRIMS_PER_BIN: u32 = 4;

/// The largest bin count a binned build accepts.
pub const MAX_BINS: u32 = 256;

/// Subtrees with fewer primitives than this are built on one thread (no fork).
pub const PARALLEL_MIN_PRIMS: usize = 4096;

impl Default for BuildConfig {
    /// [`BuildConfig::balanced`].
    fn default() -> Self {
        Self::balanced()
    }
}

impl BuildConfig {
    /// Fastest build: plain binned SAH in 3D with 8 bins, leaves of up to 8 primitives.
    pub fn fast() -> Self {
        Self {
            strategy: Strategy::Binned3d,
            bins: 8,
            ..Self::balanced()
        }
    }

    /// The default: the hybrid [`Strategy::Binned3dSweep`] — binned SAH in 3D with at least
    /// 16 bins and one bin per [`DEFAULT_PRIMS_PER_BIN`] primitives up to [`MAX_BINS`] for the
    /// large nodes, the exact sweep for nodes of at most [`DEFAULT_SWEEP_BELOW`] primitives
    /// (≥ 99 % of the exact SAH quality on every shared scene and on 1M bunny copies, where
    /// plain 16-bin binning reaches 94.4–99.7 %; about 20 % more work than plain binning) —
    /// leaves of up to 8 primitives, `C_trav = C_isect = 1`, ambient rayon pool. The plain
    /// 3D-binned builder is `balanced().with_strategy(Strategy::Binned3d)`.
    pub fn balanced() -> Self {
        Self {
            strategy: Strategy::Binned3dSweep,
            bins: 16,
            sweep_below: DEFAULT_SWEEP_BELOW,
            prims_per_bin: DEFAULT_PRIMS_PER_BIN,
            max_leaf_size: 8,
            min_leaf_size: 1,
            traversal_cost: 1.0,
            intersection_cost: 1.0,
            threads: 0,
        }
    }

    /// Best tree: the exact SAH sweep (slowest; the quality reference).
    pub fn quality() -> Self {
        Self {
            strategy: Strategy::SweepSah,
            ..Self::balanced()
        }
    }

    /// A preset by name: `fast`, `balanced` or `quality`.
    pub fn preset(name: &str) -> Option<Self> {
        match name {
            "fast" => Some(Self::fast()),
            "balanced" => Some(Self::balanced()),
            "quality" => Some(Self::quality()),
            _ => None,
        }
    }

    /// This config with another strategy.
    #[must_use]
    pub fn with_strategy(mut self, strategy: Strategy) -> Self {
        self.strategy = strategy;
        self
    }

    /// This config with another bin count.
    #[must_use]
    pub fn with_bins(mut self, bins: u32) -> Self {
        self.bins = bins;
        self
    }

    /// This config with another thread setting (see [`BuildConfig::threads`]).
    #[must_use]
    pub fn with_threads(mut self, threads: usize) -> Self {
        self.threads = threads;
        self
    }

    /// The config with every value clamped into its valid range.
    fn sanitized(&self) -> Self {
        let mut c = self.clone();
        if !(2..=MAX_BINS).contains(&c.bins) {
            log::warn!("bins = {} out of range, clamped to 2..={MAX_BINS}", c.bins);
            c.bins = c.bins.clamp(2, MAX_BINS);
        }
        if c.sweep_below as usize > PARALLEL_MIN_PRIMS {
            log::warn!(
                "sweep_below = {} too large, clamped to {PARALLEL_MIN_PRIMS}",
                c.sweep_below
            );
            c.sweep_below = PARALLEL_MIN_PRIMS as u32;
        }
        if c.max_leaf_size == 0 {
            log::warn!("max_leaf_size = 0, using 1");
            c.max_leaf_size = 1;
        }
        c.min_leaf_size = c.min_leaf_size.clamp(1, c.max_leaf_size);
        if !(c.traversal_cost.is_finite() && c.traversal_cost >= 0.0) {
            log::warn!("traversal_cost = {} invalid, using 1", c.traversal_cost);
            c.traversal_cost = 1.0;
        }
        if !(c.intersection_cost.is_finite() && c.intersection_cost > 0.0) {
            log::warn!(
                "intersection_cost = {} invalid, using 1",
                c.intersection_cost
            );
            c.intersection_cost = 1.0;
        }
        c
    }
}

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

use bytemuck::Zeroable;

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
    fn new(boxes: &[Aabb], centroids: &[Vec3], parallel: bool) -> Self {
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
    fn from_triangles(tris: &[[Vec3; 3]], parallel: bool) -> Self {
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
fn tri_box(t: &[Vec3; 3]) -> Box3A {
    let (a, b, c) = (Vec3A::from(t[0]), Vec3A::from(t[1]), Vec3A::from(t[2]));
    Box3A {
        min: a.min(b).min(c),
        max: a.max(b).max(c),
    }
}

/// What every recursive step can read.
#[derive(Debug)]
pub(crate) struct Ctx<'a> {
    pub config: &'a BuildConfig,
    pub parallel: bool,
}

impl Ctx<'_> {
    /// Scaled (multiplied by `A(N)`) cost of a leaf holding `n` primitives in a node of half
    /// area `area`.
    #[inline]
    pub fn leaf_cost(&self, area: f32, n: usize) -> f32 {
        self.config.intersection_cost * area * n as f32
    }

    /// Scaled cost of a split whose children have the given `A·|·|` sums.
    #[inline]
    pub fn split_cost(&self, area: f32, children_area_count: f32) -> f32 {
        self.config.traversal_cost * area + self.config.intersection_cost * children_area_count
    }

    /// Bins per axis for a node of `n` primitives (see [`BuildConfig::prims_per_bin`]): at
    /// least 2, at most `n` (a node of `n` primitives has at most `n - 1` distinct object
    /// splits per axis).
    #[inline]
    pub fn bins_for(&self, n: usize) -> u32 {
        let c = self.config;
        let mut nb = c.bins;
        if c.strategy == Strategy::Binned3dSweep && c.prims_per_bin > 0 {
            let adaptive = (n / c.prims_per_bin as usize).min(MAX_BINS as usize) as u32;
            nb = nb.max(adaptive);
        }
        nb.min(u32::try_from(n).unwrap_or(u32::MAX)).max(2)
    }

    /// True when a node of `n <= max_leaf_size` primitives with half area `area` and summed
    /// primitive half areas `prim_areas` stays a leaf whatever its best split: every split
    /// costs at least `C_trav·A(N) + C_isect·Σ A(p)` (a child's box contains each of its
    /// primitives' boxes, so `A(L)·|L| ≥ Σ_{p∈L} A(p)`), so when the leaf is no dearer than
    /// that bound the SAH search can be skipped without changing the tree.
    #[inline]
    pub fn leaf_wins_anyway(&self, depth: u32, n: usize, area: f32, prim_areas: f32) -> bool {
        n <= self.config.max_leaf_size as usize
            && !self.depth_forces_median(depth, n)
            && self.leaf_cost(area, n) <= self.split_cost(area, prim_areas)
    }

    /// True when the depth budget forces median splits for a node of `n` primitives at
    /// `depth` (root = 1): an SAH split could leave `n - 1` primitives one level deeper, whose
    /// median-split subtree needs `ceil(log2(n))` more levels.
    #[inline]
    pub fn depth_forces_median(&self, depth: u32, n: usize) -> bool {
        depth + 1 + ceil_log2(n) > MAX_DEPTH
    }
}

#[inline]
fn ceil_log2(n: usize) -> u32 {
    if n <= 1 {
        0
    } else {
        usize::BITS - (n - 1).leading_zeros()
    }
}

/// What a node decides: stay a leaf, or split into two child tasks.
pub(crate) enum Decision<T> {
    Leaf,
    Split(T, T),
}

/// One node under construction: a contiguous range of the primitive order.
pub(crate) trait NodeTask: Sized + Send {
    /// The node's box (union of its primitives' boxes).
    fn bounds(&self) -> Box3A;
    /// First position of the node's range in the final primitive order.
    fn first(&self) -> u32;
    /// Number of primitives in the range.
    fn len(&self) -> usize;
    /// Decide leaf or split; on split, partition the range and return both halves
    /// (left = lower positions).
    fn split(self, ctx: &Ctx<'_>, depth: u32) -> Decision<Self>;
    /// Either builds the task's whole subtree by another builder into `out` (root at slot
    /// `node`, the same layout [`grow`] writes) and returns `Ok`, or gives the task back.
    fn hand_over(
        self,
        _ctx: &Ctx<'_>,
        _node: usize,
        _depth: u32,
        _out: &mut Vec<BvhNode>,
    ) -> Result<(), Self> {
        Err(self)
    }
}

/// Shared leaf/split decision. `best` = scaled cost and `A(L)|L| + A(R)|R|` of the best split
/// found, if any. Returns `None` for a leaf, `Some(true)` to take the SAH split, `Some(false)`
/// for a median split.
pub(crate) fn decide(
    ctx: &Ctx<'_>,
    depth: u32,
    n: usize,
    area: f32,
    best: Option<(f32, f32)>,
) -> Option<bool> {
    let cfg = ctx.config;
    if n <= cfg.min_leaf_size as usize || n <= 1 {
        return None;
    }
    let may_leaf = n <= cfg.max_leaf_size as usize;
    if ctx.depth_forces_median(depth, n) {
        return if may_leaf { None } else { Some(false) };
    }
    match best {
        None => {
            if may_leaf {
                None
            } else {
                Some(false)
            }
        }
        Some((cost, children)) => {
            if may_leaf && ctx.leaf_cost(area, n) <= cost {
                None
            } else if !may_leaf
                && children.partial_cmp(&(area * n as f32)) != Some(std::cmp::Ordering::Less)
            {
                // Forced split that separates nothing: cut at the median instead.
                Some(false)
            } else {
                Some(true)
            }
        }
    }
}

/// Builds the subtree of `task` into `out`, whose slot `node` is the task's node.
fn grow<T: NodeTask>(ctx: &Ctx<'_>, task: T, node: usize, depth: u32, out: &mut Vec<BvhNode>) {
    let Err(task) = task.hand_over(ctx, node, depth, out) else {
        return;
    };
    out[node].set_aabb(task.bounds().to_aabb());
    let first = task.first();
    let count = task.len() as u32;
    match task.split(ctx, depth) {
        Decision::Leaf => {
            out[node].left_or_first = first;
            out[node].count = count;
        }
        Decision::Split(l, r) => {
            let c = out.len();
            out[node].left_or_first = c as u32;
            out[node].count = 0;
            out.push(BvhNode::zeroed());
            out.push(BvhNode::zeroed());
            if ctx.parallel && l.len() + r.len() >= PARALLEL_MIN_PRIMS {
                // Fork: build each subtree into its own vector, then append left, then right —
                // the same order the sequential path writes.
                let (lv, rv) =
                    rayon::join(|| subtree(ctx, l, depth + 1), || subtree(ctx, r, depth + 1));
                append(out, c, &lv);
                append(out, c + 1, &rv);
            } else {
                grow(ctx, l, c, depth + 1, out);
                grow(ctx, r, c + 1, depth + 1, out);
            }
        }
    }
}

/// A subtree built into its own vector (element 0 = its root, children indices local).
fn subtree<T: NodeTask>(ctx: &Ctx<'_>, task: T, depth: u32) -> Vec<BvhNode> {
    let mut v = Vec::with_capacity(2 * task.len());
    v.push(BvhNode::zeroed());
    grow(ctx, task, 0, depth, &mut v);
    v
}

/// Appends a locally indexed subtree: its root goes to `slot`, the rest to the end of `out`.
fn append(out: &mut Vec<BvhNode>, slot: usize, sub: &[BvhNode]) {
    let base = out.len() as u32;
    // Local index k >= 1 lands at base + k - 1.
    let remap = |mut n: BvhNode| {
        if !n.is_leaf() {
            n.left_or_first = base + n.left_or_first - 1;
        }
        n
    };
    out[slot] = remap(sub[0]);
    out.extend(sub[1..].iter().map(|&n| remap(n)));
}

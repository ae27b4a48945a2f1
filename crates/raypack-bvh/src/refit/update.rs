//! The per-frame update policy for animated triangles: refit, rebuild, or refit and rebuild
//! once the refitted tree's SAH cost has drifted too far ([`UpdatePolicy::Auto`], the trigger
//! of Wald, Boulos & Shirley 2007), with the rebuild optionally run in the background while
//! the current tree keeps being refitted (Ize, Wald & Parker, *Asynchronous BVH Construction
//! for Ray Tracing Dynamic Scenes on Parallel Multi-Core Architectures*, EGPGV 2007).

use std::sync::Arc;
use std::sync::mpsc::{Receiver, TryRecvError, sync_channel};

use glam::Vec3;
use rayon::prelude::*;

use super::node_area_term;
use crate::Bvh;

/// How [`BvhUpdater::update`] brings the tree up to date each frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum UpdatePolicy {
    /// Always refit (topology from the first frame forever).
    Refit,
    /// Always rebuild from scratch.
    Rebuild,
    /// Refit, then rebuild if the refitted tree's SAH cost exceeds `(1 + threshold)` × the
    /// cost the tree had right after its last rebuild (Wald, Boulos & Shirley 2007). The cost
    /// at the last rebuild stands in for the cost a fresh build would have now — a cheap
    /// estimate (no trial build) that is exact while the pose's overall shape is steady and
    /// errs towards rebuilding when the pose grows more compact than at the last rebuild.
    Auto { threshold: f32 },
}

impl UpdatePolicy {
    /// The automatic policy with the default 20 % threshold.
    pub const AUTO: Self = Self::Auto { threshold: 0.2 };

    /// Parse `refit`, `rebuild`, `auto` or `auto:THRESHOLD` (e.g. `auto:0.3`).
    pub fn parse(s: &str) -> Option<Self> {
        match s {
            "refit" => Some(Self::Refit),
            "rebuild" => Some(Self::Rebuild),
            "auto" => Some(Self::AUTO),
            _ => {
                let t: f32 = s.strip_prefix("auto:")?.parse().ok()?;
                (t.is_finite() && t >= 0.0).then_some(Self::Auto { threshold: t })
            }
        }
    }
}

/// What one [`BvhUpdater::update`] did.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum UpdateKind {
    /// The boxes were refitted; topology kept.
    Refit,
    /// The tree was built from scratch (policy `Rebuild`, or `Auto` past its threshold, or the
    /// triangle count changed), or a background build was swapped in (and refitted to this
    /// frame). `Auto` refits first, so this frame paid for a refit too.
    Rebuilt,
}

/// Counters of a [`BvhUpdater`].
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct UpdateStats {
    pub refits: usize,
    pub rebuilds: usize,
    /// SAH cost right after the last rebuild.
    pub rebuild_cost: f32,
    /// SAH cost after the last update.
    pub cost: f32,
}

/// A builder a background thread can call.
type SharedBuild = Arc<dyn Fn(&[[Vec3; 3]]) -> Bvh + Send + Sync>;

/// Rebuilds off the frame loop ([`BvhUpdater::with_background_rebuild`]).
struct Background {
    build: SharedBuild,
    /// A build in flight: its tree and that tree's SAH cost when built.
    pending: Option<Receiver<(Bvh, f32)>>,
    /// The rayon pool background builds run on (half the cores), made on first use: on the
    /// global pool, the frame loop's parallel loops would queue behind the builder's tasks.
    pool: Option<Arc<rayon::ThreadPool>>,
}

impl std::fmt::Debug for Background {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Background")
            .field("pending", &self.pending.is_some())
            .field("pool", &self.pool.is_some())
            .finish_non_exhaustive()
    }
}

/// Holds a tree across frames and applies an [`UpdatePolicy`]; the builder is passed in, so
/// this does not depend on any builder's configuration.
#[derive(Debug)]
pub struct BvhUpdater {
    bvh: Bvh,
    policy: UpdatePolicy,
    stats: UpdateStats,
    parallel: bool,
    background: Option<Background>,
}

impl BvhUpdater {
    /// Build the first tree with `build`.
    pub fn new(
        policy: UpdatePolicy,
        tris: &[[Vec3; 3]],
        build: impl Fn(&[[Vec3; 3]]) -> Bvh,
    ) -> Self {
        let bvh = build(tris);
        let cost = bvh.sah_cost_default();
        Self {
            bvh,
            policy,
            stats: UpdateStats {
                refits: 0,
                rebuilds: 0,
                rebuild_cost: cost,
                cost,
            },
            parallel: false,
            background: None,
        }
    }

    /// Refit with [`Bvh::refit_par_area_sum`] (rayon, the SAH cost summed in the refit's own
    /// pass) and cost rebuilt trees with [`sah_cost_par`], instead of the single-threaded
    /// [`Bvh::refit`] and [`Bvh::sah_cost_default`]. The current tree is costed again the same
    /// way, so that every cost the policy compares is summed alike.
    #[must_use]
    pub fn with_parallel_refit(mut self, on: bool) -> Self {
        self.parallel = on;
        let cost = self.tree_cost();
        self.stats.rebuild_cost = cost;
        self.stats.cost = cost;
        self
    }

    /// With [`UpdatePolicy::Auto`]: a triggered rebuild runs `build` on a background thread
    /// (over a copy of that frame's triangles) while the current tree keeps being refitted; the
    /// first update after it finishes swaps the new tree in, refits it to its own pose and
    /// reports [`UpdateKind::Rebuilt`]. Rebuilds for other reasons (policy `Rebuild`, a changed
    /// triangle count) still run inside [`update`](Self::update). No effect on other policies.
    #[must_use]
    pub fn with_background_rebuild(
        mut self,
        build: impl Fn(&[[Vec3; 3]]) -> Bvh + Send + Sync + 'static,
    ) -> Self {
        if matches!(self.policy, UpdatePolicy::Auto { .. }) {
            self.background = Some(Background {
                build: Arc::new(build),
                pending: None,
                pool: None,
            });
        }
        self
    }

    pub fn bvh(&self) -> &Bvh {
        &self.bvh
    }

    /// Swaps the updater's tree with `other`. A caller that keeps the current tree elsewhere
    /// between updates (the renderer's `Prepared`) swaps it in before [`BvhUpdater::update`] and
    /// out after, so no frame copies the tree.
    pub fn exchange(&mut self, other: &mut Bvh) {
        std::mem::swap(&mut self.bvh, other);
    }

    pub fn into_bvh(self) -> Bvh {
        self.bvh
    }

    pub fn policy(&self) -> UpdatePolicy {
        self.policy
    }

    pub fn stats(&self) -> UpdateStats {
        self.stats
    }

    /// Bring the tree up to date for `tris` (same triangles, same order, new positions).
    pub fn update(
        &mut self,
        tris: &[[Vec3; 3]],
        build: impl Fn(&[[Vec3; 3]]) -> Bvh,
    ) -> UpdateKind {
        if self.bvh.prim_indices.len() != tris.len() {
            log::debug!(
                "update: triangle count changed {} -> {}; rebuilding",
                self.bvh.prim_indices.len(),
                tris.len()
            );
            if let Some(bg) = &mut self.background {
                bg.pending = None;
            }
            return self.rebuild(tris, build);
        }
        let threshold = match self.policy {
            UpdatePolicy::Rebuild => return self.rebuild(tris, build),
            UpdatePolicy::Refit => None,
            UpdatePolicy::Auto { threshold } => Some(threshold.max(0.0)),
        };
        if self.swap_in_background_tree(tris) {
            return UpdateKind::Rebuilt;
        }
        self.stats.cost = self.refit(tris);
        // Kept when within the threshold; a NaN cost is not, and rebuilds.
        let within =
            threshold.is_none_or(|t| self.stats.cost <= (1.0 + t) * self.stats.rebuild_cost);
        if within {
            return UpdateKind::Refit;
        }
        if self.background.is_none() {
            return self.rebuild(tris, build);
        }
        self.start_background_rebuild(tris);
        UpdateKind::Refit
    }

    /// The SAH cost of the current tree, summed as
    /// [`with_parallel_refit`](Self::with_parallel_refit) says.
    fn tree_cost(&self) -> f32 {
        if self.parallel {
            sah_cost_par(&self.bvh)
        } else {
            self.bvh.sah_cost_default()
        }
    }

    /// Refits the current tree to `tris`; its SAH cost after.
    fn refit(&mut self, tris: &[[Vec3; 3]]) -> f32 {
        self.stats.refits += 1;
        if self.parallel {
            let sum = self.bvh.refit_par_area_sum(tris);
            cost_of_area_sum(&self.bvh, sum)
        } else {
            self.bvh.refit(tris);
            self.bvh.sah_cost_default()
        }
    }

    fn rebuild(&mut self, tris: &[[Vec3; 3]], build: impl Fn(&[[Vec3; 3]]) -> Bvh) -> UpdateKind {
        self.bvh = build(tris);
        let cost = self.tree_cost();
        self.stats.rebuilds += 1;
        self.stats.rebuild_cost = cost;
        self.stats.cost = cost;
        UpdateKind::Rebuilt
    }

    /// A finished background build: refitted to this frame's pose and made the current tree.
    /// False when none has finished.
    fn swap_in_background_tree(&mut self, tris: &[[Vec3; 3]]) -> bool {
        let Some(bg) = &mut self.background else {
            return false;
        };
        let Some(rx) = &bg.pending else { return false };
        match rx.try_recv() {
            Ok((fresh, cost)) => {
                bg.pending = None;
                self.bvh = fresh;
                self.stats.rebuilds += 1;
                self.stats.rebuild_cost = cost;
                self.stats.cost = self.refit(tris);
                true
            }
            Err(TryRecvError::Empty) => false,
            Err(TryRecvError::Disconnected) => {
                log::warn!("background BVH rebuild ended without a tree; refitting on");
                bg.pending = None;
                false
            }
        }
    }

    /// Builds over a copy of `tris` on a new thread, on a rayon pool of its own (see
    /// `Background::pool`), unless a build is already in flight. The thread is detached: a
    /// build still running when the updater is dropped finishes on its own and its tree is
    /// dropped.
    fn start_background_rebuild(&mut self, tris: &[[Vec3; 3]]) {
        let parallel = self.parallel;
        let Some(bg) = &mut self.background else {
            return;
        };
        if bg.pending.is_some() {
            return;
        }
        if bg.pool.is_none() {
            let threads = std::thread::available_parallelism().map_or(1, |n| (n.get() / 2).max(1));
            match rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .thread_name(|k| format!("raypack rebuild {k}"))
                .build()
            {
                Ok(p) => bg.pool = Some(Arc::new(p)),
                Err(e) => log::warn!("no rebuild pool ({e}); building on the global pool"),
            }
        }
        let (pool, build, tris) = (bg.pool.clone(), Arc::clone(&bg.build), tris.to_vec());
        let (tx, rx) = sync_channel(1);
        let started = std::thread::Builder::new()
            .name("raypack bvh rebuild".into())
            .spawn(move || {
                let t0 = std::time::Instant::now();
                let bvh = match &pool {
                    Some(p) => p.install(|| build(&tris)),
                    None => build(&tris),
                };
                let cost = if parallel {
                    sah_cost_par(&bvh)
                } else {
                    bvh.sah_cost_default()
                };
                log::debug!(
                    "background rebuild: {:.1} ms",
                    t0.elapsed().as_secs_f64() * 1e3
                );
                let _ = tx.send((bvh, cost));
            });
        match started {
            Ok(_) => bg.pending = Some(rx),
            Err(e) => log::warn!("cannot start a background rebuild ({e}); refitting on"),
        }
    }
}

/// SAH cost of `bvh` with `C_trav = C_isect = 1`, equal to [`Bvh::sah_cost_default`] (up to
/// the order of the f64 sum) for a tree whose every node is reachable from the root, as the
/// builders make them: the sum over all nodes runs in parallel instead of walking the tree.
pub fn sah_cost_par(bvh: &Bvh) -> f32 {
    // Fixed chunks added in order: the same sum on every run and thread count (a rayon `sum`
    // adds in an order that follows work stealing), so that rebuild decisions repeat exactly.
    let chunks: Vec<f64> = bvh
        .nodes
        .par_chunks(4096)
        .map(|c| c.iter().map(node_area_term).sum())
        .collect();
    cost_of_area_sum(bvh, chunks.iter().sum())
}

/// `sum / half_area(root)`: the SAH cost from the sum of every node's area term; 0 for an
/// empty tree or a root of no (or NaN) area.
fn cost_of_area_sum(bvh: &Bvh, sum: f64) -> f32 {
    let Some(root) = bvh.nodes.first() else {
        return 0.0;
    };
    let root_area = f64::from(root.aabb().half_area());
    if root_area.is_nan() || root_area <= 0.0 {
        return 0.0;
    }
    (sum / root_area) as f32
}

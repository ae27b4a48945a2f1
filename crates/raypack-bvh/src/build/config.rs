//! What a build is asked for: the [`Strategy`], the [`BuildConfig`] with its named presets
//! (`fast`, `balanced`, `quality`) and the limits its values are clamped to.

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
    pub(super) fn sanitized(&self) -> Self {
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

//! raypack's measuring lab, kept out of the embeddable crate so that embedders compile
//! neither plotters nor obvhs: the speed ↔ accuracy sweep ([`tradeoff`]), small PNG charts
//! ([`plot`], with the dynamic-scene chart in [`animate_plot`]), obvhs as the external
//! reference ([`mod@reference`]), and [`median`] for timed runs.

pub mod animate_plot;
pub mod plot;
pub mod reference;
pub mod tradeoff;

use std::path::PathBuf;

use plot::MAX_SIDE;

/// The one median of timed runs, shared with the embeddable crate's timings.
pub use raypack::stats::median;

/// Everything that can go wrong in the lab.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// A raypack operation failed (scene, BVH validation, GPU, an output beside an input).
    #[error(transparent)]
    Raypack(#[from] raypack::Error),
    /// An option value is out of range or contradicts another.
    #[error("invalid option: {0}")]
    InvalidOption(String),
    /// An output file could not be encoded or written.
    #[error("cannot write {path}: {reason}")]
    Output { path: PathBuf, reason: String },
    /// A chart target would replace one of the caller's input files.
    #[error("refusing to write {path}: it is one of the input files")]
    OutputIsInput { path: PathBuf },
    /// No chart panels were given.
    #[error("nothing to plot: no panels")]
    NoPanels,
    /// A chart panel has no drawable points (all missing, non-finite, or non-positive on a log
    /// axis).
    #[error(
        "panel '{panel}' has no drawable points ({skipped} skipped as non-finite or non-positive on a log axis)"
    )]
    NoData { panel: String, skipped: usize },
    /// A `Mark::Labelled` series has a different number of labels than points.
    #[error("series '{series}' has {points} points but {labels} labels")]
    LabelCount {
        series: String,
        points: usize,
        labels: usize,
    },
    /// The chart size is zero, too large, or too small for the number of panels.
    #[error(
        "invalid image size {width}x{height} for {panels} panel(s) (each panel needs at least 80x80, each side at most {MAX_SIDE})"
    )]
    InvalidSize {
        width: u32,
        height: u32,
        panels: usize,
    },
    /// The shipped font could not be registered with plotters.
    #[error("the built-in font could not be loaded")]
    Font,
    /// plotters failed while drawing.
    #[error("drawing failed: {0}")]
    Draw(String),
}

impl From<raypack_gpu::GpuError> for Error {
    fn from(e: raypack_gpu::GpuError) -> Self {
        Self::Raypack(e.into())
    }
}

impl From<raypack_bvh::validate::BvhError> for Error {
    fn from(e: raypack_bvh::validate::BvhError) -> Self {
        Self::Raypack(e.into())
    }
}

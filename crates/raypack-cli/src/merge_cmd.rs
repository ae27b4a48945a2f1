//! `raypack merge`: join the bands of `raypack render --tile I/N` into one PNG or EXR.

use std::path::PathBuf;

use anyhow::Result;
use clap::Args;

#[derive(Args, Debug, Clone)]
pub struct MergeArgs {
    /// The band files, in any order, each with its metadata beside it (BAND.json, written by
    /// `raypack render --tile`).
    #[arg(required = true)]
    pub bands: Vec<PathBuf>,
    /// The whole image, of the bands' format: .png from .png bands, .exr from .exr bands.
    #[arg(short, long)]
    pub output: PathBuf,
}

pub fn run(args: &MergeArgs) -> Result<i32> {
    let merged = raypack::tile::merge(&args.bands, &args.output)?;
    println!(
        "{}: {} bands -> {}x{} {}",
        merged.scene,
        merged.bands,
        merged.width,
        merged.height,
        args.output.display()
    );
    Ok(0)
}

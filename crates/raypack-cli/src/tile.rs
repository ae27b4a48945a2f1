//! `raypack render --tile I/N`: render one band of rows of the image and write it with its
//! metadata beside it, for `raypack merge` (how bands stay bit for bit the rows of a whole
//! render is `raypack::tile`'s part).

use std::ops::Range;
use std::path::Path;

use anyhow::{Result, bail};
use clap::Args;
use raypack::gpu::GpuContext;
use raypack::shard::Part;
use raypack::tile::{BandInfo, band_rows, sidecar_path, write_band};
use raypack::{Image, Prepared, RenderOptions};

#[derive(Args, Debug, Clone, Default)]
pub struct TileArgs {
    /// Render only band I of N even bands of rows (counted from 0, top first), bit for bit
    /// those rows of the whole image, and write its metadata beside it (OUTPUT.json) for
    /// `raypack merge`.
    #[arg(long, value_name = "I/N", value_parser = parse_part)]
    pub tile: Option<Part>,
}

fn parse_part(s: &str) -> Result<Part, String> {
    s.parse::<Part>().map_err(|e| e.to_string())
}

impl TileArgs {
    /// The image rows to render: the band, or all `height` rows without `--tile`.
    pub fn rows(&self, height: u32) -> Result<Range<u32>> {
        match self.tile {
            Some(part) => {
                Ok(band_rows(part, height).map_err(|e| anyhow::anyhow!("--tile {part}: {e}"))?)
            }
            None => Ok(0..height),
        }
    }

    /// Writes `image` (the rows [`rows`](Self::rows) gave) to `output`, and with `--tile` its
    /// band metadata beside it. `gpu`: the context it was rendered on (`None`: the CPU);
    /// `extra`: what decides the written pixels besides `opts` (the GPU kernel, the tone
    /// map), which the bands of one image must share.
    pub fn write(
        &self,
        image: &Image,
        output: &Path,
        p: &Prepared,
        opts: &RenderOptions,
        gpu: Option<&GpuContext>,
        extra: &str,
    ) -> Result<()> {
        let Some(part) = self.tile else {
            raypack::output::write_image(image, output, &p.scene.source)?;
            return Ok(());
        };
        let rows = self.rows(opts.height)?;
        if image.height as usize != rows.len() {
            bail!(
                "--tile: this shading mode renders whole images only ({} rows came back for a \
                 band of {})",
                image.height,
                rows.len()
            );
        }
        let (device, backend) = match gpu {
            Some(ctx) => (ctx.name(), "gpu"),
            None => ("CPU", "cpu"),
        };
        let extra = format!("; {backend}; {extra}");
        let info = BandInfo::new(part, opts, &p.scene, device, &extra)?;
        write_band(image, &info, output, &p.scene.source)?;
        println!(
            "band {part}: rows {}..{} of {}x{} -> {} (+ {})",
            rows.start,
            rows.end,
            opts.width,
            opts.height,
            output.display(),
            sidecar_path(output).display()
        );
        Ok(())
    }
}

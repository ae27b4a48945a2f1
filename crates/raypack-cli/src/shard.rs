//! `raypack animate`'s options for splitting a sequence between processes (`--frame-range`,
//! `--shard`, `--resume`, `--rebuild-every`): which frames this process renders, and the
//! name of each frame's file. How every frame stays the same however the work is split is
//! `raypack::shard`'s part.

use std::num::NonZeroUsize;
use std::path::{Path, PathBuf};

use anyhow::{Result, bail};
use clap::Args;
use raypack::animate::AnimateOptions;
use raypack::shard::Part;

#[derive(Args, Debug, Clone, Default)]
pub struct ShardArgs {
    /// Render only frames A..B of the sequence (B excluded; A..=B includes it, A.. runs to
    /// the end). Frames keep their numbers, and file names, in the whole sequence.
    #[arg(long, value_name = "A..B", value_parser = parse_frame_range)]
    pub frame_range: Option<FrameRange>,
    /// Render part I of N even, contiguous parts of the frames (of --frame-range when given),
    /// counted from 0: what task I of an N-task job array runs. A part with no frames (N above
    /// the frame count) renders nothing and succeeds.
    #[arg(long, value_name = "I/N", value_parser = parse_part)]
    pub shard: Option<Part>,
    /// Skip the frames whose PNG is already in the output folder. Frames are written to a
    /// temporary file and renamed, so a PNG there is complete.
    #[arg(long)]
    pub resume: bool,
    /// Build the BVH afresh at every multiple of K frames (with --update refit or auto), so
    /// that a run starting mid-sequence with --update auto replays at most K-1 updates
    /// (without it, every update since frame 0). Use the same K for every part of a sequence.
    #[arg(long, value_name = "K")]
    pub rebuild_every: Option<NonZeroUsize>,
}

/// Frames `start..end` of a sequence (`end` `None`: to its end).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct FrameRange {
    pub start: usize,
    pub end: Option<usize>,
}

/// Parses `A..B`, `A..=B` or `A..`.
pub fn parse_frame_range(s: &str) -> Result<FrameRange, String> {
    let bad = || format!("'{s}' is not a frame range A..B, A..=B or A..");
    let (a, b) = s.split_once("..").ok_or_else(bad)?;
    let num = |t: &str| t.trim().parse::<usize>().map_err(|_| bad());
    let start = num(a)?;
    let end = match b.strip_prefix('=') {
        Some(b) => Some(num(b)?.checked_add(1).ok_or_else(bad)?),
        None if b.trim().is_empty() => None,
        None => Some(num(b)?),
    };
    if end.is_some_and(|e| e <= start) {
        return Err(format!("frame range '{s}' is empty"));
    }
    Ok(FrameRange { start, end })
}

fn parse_part(s: &str) -> Result<Part, String> {
    s.parse::<Part>().map_err(|e| e.to_string())
}

/// The file of frame `i` in `folder`.
pub fn frame_path(folder: &Path, i: usize) -> PathBuf {
    folder.join(format!("{i:04}.png"))
}

impl ShardArgs {
    /// Whether any of these options asks for less than the whole sequence.
    fn splits(&self) -> bool {
        self.frame_range.is_some() || self.shard.is_some() || self.resume
    }

    /// Refuses combinations that cannot keep their promise; `writes`: whether frames are
    /// written at all.
    pub fn check(&self, async_rebuild: bool, writes: bool) -> Result<()> {
        if async_rebuild && (self.splits() || self.rebuild_every.is_some()) {
            bail!(
                "--async-rebuild cannot be combined with --shard, --frame-range, --resume or \
                 --rebuild-every: a background rebuild lands on whichever frame is being drawn \
                 when it finishes, so the frames would not match an unsplit run"
            );
        }
        if self.resume && !writes {
            bail!(
                "--resume skips frames already written, but --no-render and --no-write write none"
            );
        }
        Ok(())
    }

    /// The frames of a `total`-frame sequence this process renders into `folder`, in order.
    pub fn frames(&self, total: usize, folder: &Path) -> Result<Vec<usize>> {
        let (start, end) = match self.frame_range {
            Some(FrameRange { start, end }) => (start, end.unwrap_or(total)),
            None => (0, total),
        };
        if end > total || start >= total {
            bail!(
                "--frame-range {start}..{end} reaches past the sequence's {total} frames \
                 (0..{total}); set its length with --frames or --seconds"
            );
        }
        let part = self.shard.unwrap_or(Part::WHOLE);
        let r = part.range((end - start) as u64);
        let mut frames: Vec<usize> = (start + r.start as usize..start + r.end as usize).collect();
        let planned = frames.len();
        if self.resume {
            frames.retain(|&i| !frame_path(folder, i).is_file());
        }
        if self.splits() {
            println!(
                "{}frames {}..{} of {total}: {} to render{}",
                self.shard.map_or(String::new(), |p| format!("shard {p}: ")),
                start + r.start as usize,
                start + r.end as usize,
                frames.len(),
                if self.resume {
                    format!(
                        ", {} already in {}",
                        planned - frames.len(),
                        folder.display()
                    )
                } else {
                    String::new()
                }
            );
        }
        Ok(frames)
    }

    /// `opts` restricted to the frames this process renders into `folder`; `None` when there
    /// are none left.
    pub fn select(&self, opts: AnimateOptions, folder: &Path) -> Result<Option<AnimateOptions>> {
        if !self.splits() {
            return Ok(Some(opts));
        }
        let frames = self.frames(opts.frames, folder)?;
        Ok((!frames.is_empty()).then_some(AnimateOptions {
            only: Some(frames),
            ..opts
        }))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn frame_range_syntax() {
        let r = |s| parse_frame_range(s).map(|r| (r.start, r.end));
        assert_eq!(r("2..5"), Ok((2, Some(5))));
        assert_eq!(r("2..=5"), Ok((2, Some(6))));
        assert_eq!(r("7.."), Ok((7, None)));
        for bad in ["", "5", "5..5", "6..2", "a..3", "1..b", "..4", "1..=x"] {
            assert!(parse_frame_range(bad).is_err(), "{bad}");
        }
    }

    #[test]
    fn shards_split_the_range_and_resume_skips_files_on_disk() {
        let dir = std::env::temp_dir().join(format!("raypack-shard-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("scratch folder");
        let args = |range: Option<&str>, shard: &str, resume| ShardArgs {
            frame_range: range.map(|r| parse_frame_range(r).expect("range")),
            shard: Some(parse_part(shard).expect("part")),
            resume,
            rebuild_every: None,
        };
        let all: Vec<usize> = (0..3)
            .flat_map(|k| {
                args(Some("4..14"), &format!("{k}/3"), false)
                    .frames(20, &dir)
                    .expect("frames")
            })
            .collect();
        assert_eq!(all, (4..14).collect::<Vec<_>>());
        std::fs::write(frame_path(&dir, 1), b"done").expect("write");
        assert_eq!(
            args(None, "0/2", true).frames(4, &dir).expect("frames"),
            [0]
        );
        assert!(args(Some("3..9"), "0/1", false).frames(8, &dir).is_err());
        assert!(
            args(None, "4/6", false)
                .frames(3, &dir)
                .expect("frames")
                .is_empty()
        );
        std::fs::remove_dir_all(&dir).expect("clean up");
    }
}

//! Rendering part of an animation, the way job runners split the work: even parts of a
//! sequence ([`Part`], `i/N`), a subset of its frames ([`AnimateOptions::only`]), and the tree
//! each frame sees ([`TreeTimeline`]), so that a frame's image depends only on the scene, the
//! frame index and the options — never on how the frames were split between processes or on
//! which frames a process rendered before.
//!
//! An unsplit run's tree at frame `i` is the result of every update before it. A run that
//! starts later reaches the same tree without rendering the frames it skips:
//! - **refit**: the tree built at the segment's first frame, refitted to frame `i`. A refit
//!   sets every box from the current triangles alone, so the frames in between change nothing;
//! - **rebuild**: a fresh build over frame `i`;
//! - **auto**: whether a frame rebuilds depends on the SAH costs since the last rebuild, so the
//!   updates from the segment's first frame to frame `i` are replayed (pose and update, no
//!   rendering).
//!
//! A segment starts at frame 0 and, with [`AnimateOptions::rebuild_every`] = `k`, at every
//! multiple of `k`, where every run builds the tree afresh over that frame: the replay then
//! never spans more than `k - 1` frames. Background rebuilds land on whichever frame is being
//! drawn when the builder finishes, so they are refused with a frame subset or periodic
//! rebuilds ([`AnimateOptions::check`]).

use std::num::NonZeroUsize;
use std::ops::Range;
use std::str::FromStr;
use std::time::Instant;

use glam::Vec3;
use raypack_bvh::build::build_triangles;
use raypack_bvh::refit::{BvhUpdater, UpdatePolicy};
use raypack_scene::AnimatedScene;

use crate::Error;
use crate::animate::{AnimateOptions, gather_triangles};
use crate::render::Prepared;

/// Part `index` of `count` even, contiguous parts of a sequence of frames or rows of an image
/// (written `index/count`, counted from 0, as job arrays number their tasks).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct Part {
    index: u32,
    count: u32,
}

impl Part {
    /// Part `index` of `count`; refuses `count = 0` and `index >= count`.
    pub fn new(index: u32, count: u32) -> Result<Self, Error> {
        if count == 0 || index >= count {
            return Err(Error::InvalidOption(format!(
                "part {index}/{count}: need 0 <= index < count"
            )));
        }
        Ok(Self { index, count })
    }

    /// The whole: part 0 of 1.
    pub const WHOLE: Self = Self { index: 0, count: 1 };

    pub fn index(&self) -> u32 {
        self.index
    }

    pub fn count(&self) -> u32 {
        self.count
    }

    /// This part of `0..len`: `index·len/count .. (index+1)·len/count`. The parts are in
    /// order, together exactly `0..len`, and differ in length by at most one (some are empty
    /// when `count > len`).
    pub fn range(&self, len: u64) -> Range<u64> {
        let at = |k: u32| (u128::from(k) * u128::from(len) / u128::from(self.count)) as u64;
        at(self.index)..at(self.index + 1)
    }
}

impl FromStr for Part {
    type Err = Error;

    /// `index/count`, e.g. `3/8`.
    fn from_str(s: &str) -> Result<Self, Error> {
        let bad = || Error::InvalidOption(format!("'{s}' is not INDEX/COUNT (e.g. 0/4)"));
        let (i, n) = s.split_once('/').ok_or_else(bad)?;
        let i: u32 = i.trim().parse().map_err(|_| bad())?;
        let n: u32 = n.trim().parse().map_err(|_| bad())?;
        Self::new(i, n)
    }
}

impl std::fmt::Display for Part {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}/{}", self.index, self.count)
    }
}

impl AnimateOptions {
    /// The frames this run renders, in order: [`only`](Self::only), else `0..frames`.
    pub fn frames_to_render(&self) -> Vec<usize> {
        self.only
            .clone()
            .unwrap_or_else(|| (0..self.frames).collect())
    }

    /// Refuses a frame subset that is not strictly increasing or reaches past the sequence,
    /// and background rebuilds together with a subset or periodic rebuilds (see the module
    /// documentation).
    pub(crate) fn check_frames(&self) -> Result<(), Error> {
        if let Some(only) = &self.only {
            if let Some(w) = only.windows(2).find(|w| w[0] >= w[1]) {
                return Err(Error::InvalidOption(format!(
                    "the frames to render must increase: {} then {}",
                    w[0], w[1]
                )));
            }
            if let Some(&last) = only.last().filter(|&&l| l >= self.frames) {
                return Err(Error::InvalidOption(format!(
                    "frame {last} is past the sequence of {} frames",
                    self.frames
                )));
            }
        }
        let background = self.async_rebuild && matches!(self.policy, UpdatePolicy::Auto { .. });
        if background && (self.only.is_some() || self.rebuild_every.is_some()) {
            return Err(Error::InvalidOption(
                "background rebuilds land on a frame that depends on timing, so neither a frame \
                 subset nor periodic rebuilds can reproduce an unsplit run with them; rebuild \
                 inside the frame instead"
                    .into(),
            ));
        }
        Ok(())
    }
}

/// What [`TreeTimeline::seek`] did before a frame's own update.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Seek {
    /// The tree was built afresh (at the first frame of the frame's segment).
    pub rebuilt: bool,
    /// Frames whose updates were replayed without rendering.
    pub replayed: usize,
    /// Wall time of it all, milliseconds.
    pub ms: f64,
}

/// Where the frame loop's tree is in the sequence: which segment it was built in and which
/// frame's update it expects next. See the module documentation.
#[derive(Clone, Copy, Debug)]
pub struct TreeTimeline {
    every: Option<NonZeroUsize>,
    replays: bool,
    segment: usize,
    next: usize,
}

impl TreeTimeline {
    /// For a loop whose updater was just built over frame 0's pose.
    pub fn new(opts: &AnimateOptions) -> Self {
        Self {
            // Every frame of `rebuild` builds afresh anyway.
            every: opts
                .rebuild_every
                .filter(|_| opts.policy != UpdatePolicy::Rebuild),
            replays: matches!(opts.policy, UpdatePolicy::Auto { .. }),
            segment: 0,
            next: 0,
        }
    }

    /// The first frame of frame `i`'s segment.
    pub fn segment_of(&self, i: usize) -> usize {
        self.every.map_or(0, |k| i - i % k.get())
    }

    /// Brings `updater` to where an unsplit run has it right before frame `i`'s update: a
    /// fresh tree at the segment's first frame when `i` lies in another segment (made by
    /// `new_updater`, as the loop made its first), then, for the automatic policy, the updates
    /// of the frames skipped since. The loop keeps the tree in `p.bvh` between updates, as
    /// here; `p.scene` and `p.tris` are left posed at some frame up to `i`, which the loop
    /// poses next.
    pub fn seek(
        &mut self,
        i: usize,
        anim: &AnimatedScene,
        opts: &AnimateOptions,
        p: &mut Prepared,
        updater: &mut BvhUpdater,
        new_updater: impl Fn(&[[Vec3; 3]]) -> BvhUpdater,
    ) -> Seek {
        let t0 = Instant::now();
        let build = |t: &[[Vec3; 3]]| build_triangles(t, &opts.build);
        let mut seek = Seek::default();
        let segment = self.segment_of(i);
        if segment != self.segment || i < self.next {
            pose_frame(anim, opts, segment, p);
            *updater = new_updater(&p.tris);
            updater.exchange(&mut p.bvh);
            self.segment = segment;
            self.next = segment;
            seek.rebuilt = true;
        }
        if self.replays {
            for f in self.next..i {
                pose_frame(anim, opts, f, p);
                updater.exchange(&mut p.bvh);
                updater.update(&p.tris, build);
                updater.exchange(&mut p.bvh);
                seek.replayed += 1;
            }
        }
        self.next = i + 1;
        seek.ms = t0.elapsed().as_secs_f64() * 1e3;
        if seek.rebuilt || seek.replayed > 0 {
            log::info!(
                "frame {i}: tree {}from frame {segment}, {} update(s) replayed in {:.1} ms",
                if seek.rebuilt { "built " } else { "" },
                seek.replayed,
                seek.ms
            );
        }
        seek
    }
}

/// Poses frame `f` (time `f / fps`, as the frame loop does) into `p.scene` and `p.tris`.
fn pose_frame(anim: &AnimatedScene, opts: &AnimateOptions, f: usize, p: &mut Prepared) {
    anim.pose_at(opts.animation, f as f32 / opts.fps, &mut p.scene);
    gather_triangles(&p.scene, &mut p.tris);
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parts_cover_the_whole_evenly_and_in_order() {
        for len in [0u64, 1, 7, 100, 101] {
            for count in 1..=9 {
                let mut at = 0;
                for index in 0..count {
                    let r = Part::new(index, count).expect("valid part").range(len);
                    assert_eq!(r.start, at, "part {index}/{count} of {len}");
                    let size = r.end - r.start;
                    assert!(
                        size == len / u64::from(count) || size == len.div_ceil(u64::from(count))
                    );
                    at = r.end;
                }
                assert_eq!(at, len);
            }
        }
    }

    #[test]
    fn part_syntax() {
        assert_eq!(
            "2/5".parse::<Part>().ok(),
            Some(Part { index: 2, count: 5 })
        );
        assert_eq!(
            Part::new(3, 8).map(|p| p.to_string()).ok().as_deref(),
            Some("3/8")
        );
        for bad in ["", "1", "5/5", "0/0", "-1/3", "a/3", "1/b", "1/2/3"] {
            assert!(bad.parse::<Part>().is_err(), "{bad}");
        }
    }

    #[test]
    fn segments_start_at_multiples_and_only_where_asked() {
        let mut opts = AnimateOptions::default();
        assert_eq!(TreeTimeline::new(&opts).segment_of(57), 0);
        opts.rebuild_every = NonZeroUsize::new(10);
        let t = TreeTimeline::new(&opts);
        assert_eq!([0, 9, 10, 57].map(|i| t.segment_of(i)), [0, 0, 10, 50]);
        opts.policy = UpdatePolicy::Rebuild;
        assert_eq!(TreeTimeline::new(&opts).segment_of(57), 0);
    }

    #[test]
    fn frame_subsets_are_checked() {
        let ok = |only: Vec<usize>| AnimateOptions {
            frames: 5,
            only: Some(only),
            ..Default::default()
        };
        assert!(ok(vec![0, 2, 4]).check_frames().is_ok());
        assert!(ok(vec![]).check_frames().is_ok());
        assert!(ok(vec![2, 2]).check_frames().is_err());
        assert!(ok(vec![3, 1]).check_frames().is_err());
        assert!(ok(vec![5]).check_frames().is_err());
        let background = AnimateOptions {
            async_rebuild: true,
            ..ok(vec![1])
        };
        assert!(background.check_frames().is_err());
    }
}

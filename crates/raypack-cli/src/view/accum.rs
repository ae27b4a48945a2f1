//! Progressive accumulation: what decides the image (camera, size, kernel, shading,
//! precision), one pass of samples per frame up to the cap, a restart whenever any of it
//! changes, and the frame rate the title bar shows.

use std::collections::VecDeque;
use std::time::{Duration, Instant};

use raypack::CameraOverrides;

use crate::render_cmd::{KernelArg, Precision, ShadingArg};

/// What the viewer lets the user switch while it runs.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Settings {
    pub kernel: KernelArg,
    pub shading: ShadingArg,
    pub precision: Precision,
    /// Stops; display only (changing it keeps the samples).
    pub exposure: f32,
}

impl Settings {
    pub fn next_kernel(&mut self) {
        self.kernel = match self.kernel {
            KernelArg::Single => KernelArg::Subgroup,
            KernelArg::Subgroup => KernelArg::Packet,
            KernelArg::Packet | KernelArg::Plain => KernelArg::Single,
        };
    }

    pub fn next_shading(&mut self) {
        self.shading = match self.shading {
            ShadingArg::Path => ShadingArg::Eyelight,
            ShadingArg::Eyelight => ShadingArg::Lambert,
            ShadingArg::Lambert => ShadingArg::Ao,
            ShadingArg::Ao => ShadingArg::Path,
        };
    }

    pub fn next_precision(&mut self) {
        self.precision = match self.precision {
            Precision::Standard => Precision::Watertight,
            Precision::Watertight => Precision::Robust,
            Precision::Robust => Precision::Standard,
        };
    }

    /// Lower-case names of kernel, shading and precision, as the flags spell them.
    pub fn describe(&self) -> String {
        let name = |v: &dyn std::fmt::Debug| format!("{v:?}").to_lowercase();
        format!(
            "{}, {}, {}",
            name(&self.kernel),
            name(&self.shading),
            name(&self.precision)
        )
    }
}

/// Everything a traced pixel depends on: a change restarts the accumulation.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FrameKey {
    pub camera: CameraOverrides,
    pub width: u32,
    pub height: u32,
    pub kernel: KernelArg,
    pub shading: ShadingArg,
    pub precision: Precision,
}

impl FrameKey {
    pub fn new(camera: CameraOverrides, (width, height): (u32, u32), s: &Settings) -> Self {
        Self {
            camera,
            width,
            height,
            kernel: s.kernel,
            shading: s.shading,
            precision: s.precision,
        }
    }
}

/// What a frame traces.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Work {
    /// Samples `first..first + count` of every pixel, added to the earlier ones.
    Samples { first: u32, count: u32 },
    /// The whole image at once (eyelight, lambert and AO are not progressive).
    Whole,
    /// Nothing: the image is finished, show it again.
    Nothing,
}

/// The samples gathered for the current [`FrameKey`].
#[derive(Clone, Debug)]
pub struct Accumulator {
    key: Option<FrameKey>,
    done: u32,
    /// Path tracing stops at this many samples per pixel.
    pub cap: u32,
}

impl Accumulator {
    pub fn new(cap: u32) -> Self {
        Self {
            key: None,
            done: 0,
            cap: cap.max(1),
        }
    }

    /// What to trace for `key` this frame: one sample more while path tracing below the cap,
    /// the whole image once otherwise; a new key starts over.
    pub fn plan(&mut self, key: &FrameKey) -> Work {
        if self.key.as_ref() != Some(key) {
            self.key = Some(*key);
            self.done = 0;
        }
        match (key.shading, self.done) {
            (ShadingArg::Path, d) if d < self.cap => Work::Samples { first: d, count: 1 },
            (ShadingArg::Path, _) | (_, 1..) => Work::Nothing,
            (_, 0) => Work::Whole,
        }
    }

    /// `work` was traced.
    pub fn traced(&mut self, work: Work) {
        match work {
            Work::Samples { count, .. } => self.done += count,
            Work::Whole => self.done = 1,
            Work::Nothing => {}
        }
    }

    /// Forget the samples (the tracer lost them, or a benchmark goes on past the cap).
    pub fn restart(&mut self) {
        self.key = None;
        self.done = 0;
    }

    /// Samples per pixel gathered (1 for a whole non-progressive image).
    pub fn spp(&self) -> u32 {
        self.done
    }

    /// True when the current image is finished.
    pub fn idle(&self) -> bool {
        match self.key {
            Some(k) if k.shading == ShadingArg::Path => self.done >= self.cap,
            Some(_) => self.done >= 1,
            None => false,
        }
    }
}

/// Frames per second and camera rays per second over the last second.
#[derive(Clone, Debug, Default)]
pub struct Meter {
    frames: VecDeque<(Instant, u64)>,
}

/// How far back [`Meter`] looks.
const WINDOW: Duration = Duration::from_secs(1);

impl Meter {
    /// A frame that traced `rays` camera rays ended at `now`.
    pub fn frame(&mut self, now: Instant, rays: u64) {
        self.frames.push_back((now, rays));
        while self
            .frames
            .front()
            .is_some_and(|(t, _)| now.duration_since(*t) > WINDOW)
            && self.frames.len() > 2
        {
            self.frames.pop_front();
        }
    }

    /// (frames per second, millions of camera rays per second) between the oldest and the
    /// newest frame kept; zeros until there are two.
    pub fn rates(&self) -> (f64, f64) {
        let (Some((t0, _)), Some((t1, _))) = (self.frames.front(), self.frames.back()) else {
            return (0.0, 0.0);
        };
        let s = t1.duration_since(*t0).as_secs_f64();
        if self.frames.len() < 2 || s <= 0.0 {
            return (0.0, 0.0);
        }
        // The first frame's rays were traced before the interval started.
        let rays: u64 = self.frames.iter().skip(1).map(|(_, r)| r).sum();
        ((self.frames.len() - 1) as f64 / s, rays as f64 / s / 1e6)
    }
}

/// A rate in millions, to a tenth above 10 and to three places below 1 (a CPU driver traces
/// thousands of rays a second, not millions).
pub fn millions(m: f64) -> String {
    let digits = if m >= 10.0 {
        1
    } else if m >= 1.0 {
        2
    } else {
        3
    };
    format!("{m:.digits$}")
}

#[cfg(test)]
mod tests {
    use super::*;

    fn key(shading: ShadingArg, width: u32) -> FrameKey {
        let s = Settings {
            kernel: KernelArg::Single,
            shading,
            precision: Precision::Standard,
            exposure: 0.0,
        };
        FrameKey::new(CameraOverrides::default(), (width, 8), &s)
    }

    #[test]
    fn path_tracing_accumulates_to_the_cap_and_restarts_on_change() {
        let mut a = Accumulator::new(3);
        let k = key(ShadingArg::Path, 8);
        for i in 0..3 {
            let w = a.plan(&k);
            assert_eq!(w, Work::Samples { first: i, count: 1 });
            a.traced(w);
        }
        assert_eq!((a.plan(&k), a.spp(), a.idle()), (Work::Nothing, 3, true));
        // The camera moved (here: the size changed): back to sample 0.
        let moved = key(ShadingArg::Path, 9);
        assert_eq!(a.plan(&moved), Work::Samples { first: 0, count: 1 });
        assert!(!a.idle());
    }

    #[test]
    fn other_shadings_trace_once() {
        let mut a = Accumulator::new(64);
        let k = key(ShadingArg::Ao, 8);
        let w = a.plan(&k);
        assert_eq!(w, Work::Whole);
        a.traced(w);
        assert_eq!((a.plan(&k), a.idle()), (Work::Nothing, true));
        a.restart();
        assert_eq!(a.plan(&k), Work::Whole);
    }

    #[test]
    fn settings_cycle_back_to_the_start() {
        let mut s = Settings {
            kernel: KernelArg::Single,
            shading: ShadingArg::Path,
            precision: Precision::Standard,
            exposure: 0.0,
        };
        let start = s;
        let mut kernels = Vec::new();
        for _ in 0..3 {
            s.next_kernel();
            s.next_precision();
            kernels.push(s.kernel);
        }
        for _ in 0..4 {
            s.next_shading();
        }
        assert_eq!(
            kernels,
            [KernelArg::Subgroup, KernelArg::Packet, KernelArg::Single]
        );
        assert_eq!(s, start);
        assert_eq!(s.describe(), "single, path, standard");
    }

    #[test]
    fn the_meter_counts_frames_and_rays_per_second() {
        let mut m = Meter::default();
        let t0 = Instant::now();
        assert_eq!(m.rates(), (0.0, 0.0));
        for i in 0..=10 {
            m.frame(t0 + Duration::from_millis(50 * i), 1_000_000);
        }
        let (fps, mrays) = m.rates();
        assert!((fps - 20.0).abs() < 1e-6, "{fps}");
        assert!((mrays - 20.0).abs() < 1e-6, "{mrays}");
    }
}

//! Tone mapping of linear HDR images for 8-bit output: an exposure in stops, then a named
//! curve; the sRGB transfer function follows when the PNG is written. EXR output stays linear.

use crate::Error;
use crate::output::Image;

/// The curve that compresses linear radiance into [0, 1].
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Curve {
    /// Narkowicz's fit of the ACES filmic curve, "ACES Filmic Tone Mapping Curve" (2016):
    /// `x (2.51 x + 0.03) / (x (2.43 x + 0.59) + 0.14)`.
    #[default]
    Aces,
    /// Reinhard et al., "Photographic Tone Reproduction for Digital Images" (SIGGRAPH 2002):
    /// `x / (1 + x)`, per channel.
    Reinhard,
    /// Clip to [0, 1] (no compression).
    Clamp,
}

impl std::str::FromStr for Curve {
    type Err = Error;
    fn from_str(s: &str) -> Result<Self, Error> {
        match s {
            "aces" => Ok(Self::Aces),
            "reinhard" => Ok(Self::Reinhard),
            "clamp" | "none" => Ok(Self::Clamp),
            _ => Err(Error::InvalidOption(format!(
                "unknown tone curve '{s}': use aces, reinhard or clamp"
            ))),
        }
    }
}

/// Exposure, then a curve.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct ToneMap {
    /// Stops: linear values are scaled by `2^exposure` first.
    pub exposure: f32,
    pub curve: Curve,
}

impl ToneMap {
    /// One linear channel value mapped into [0, 1] (NaN and negatives to 0).
    #[inline]
    pub fn map(&self, x: f32) -> f32 {
        let x = x * self.exposure.exp2();
        let x = if x > 0.0 { x } else { 0.0 };
        let y = match self.curve {
            Curve::Aces => x * (2.51 * x + 0.03) / (x * (2.43 * x + 0.59) + 0.14),
            Curve::Reinhard => x / (1.0 + x),
            Curve::Clamp => x,
        };
        y.clamp(0.0, 1.0)
    }

    /// A copy of `image` with its colour tone-mapped (depth, normal and albedo unchanged).
    pub fn apply(&self, image: &Image) -> Image {
        let mut out = image.clone();
        for c in &mut out.color {
            *c = c.map(|x| self.map(x));
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn curves_are_monotone_and_bounded() {
        for curve in [Curve::Aces, Curve::Reinhard, Curve::Clamp] {
            let t = ToneMap {
                exposure: 0.0,
                curve,
            };
            let mut prev = 0.0;
            for i in 0..2000 {
                let y = t.map(i as f32 * 0.01);
                assert!(
                    (0.0..=1.0).contains(&y) && y >= prev,
                    "{curve:?} at {i}: {y}"
                );
                prev = y;
            }
            assert_eq!(t.map(f32::NAN), 0.0);
        }
        let one_stop = ToneMap {
            exposure: 1.0,
            curve: Curve::Clamp,
        };
        assert_eq!(one_stop.map(0.25), 0.5);
    }
}

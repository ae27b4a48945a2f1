//! Keyframe evaluation (glTF 2.0 Appendix C): STEP, LINEAR (slerp for rotations) and
//! CUBICSPLINE samplers at any time.

use glam::Quat;

use super::{Interpolation, Sampler};

impl Sampler {
    /// The value at time `t` into `out` (`width` floats). `rotation` selects slerp for LINEAR.
    pub fn sample(&self, t: f32, rotation: bool, out: &mut [f32]) {
        let w = self.width;
        let n = self.times.len();
        let cubic = self.interpolation == Interpolation::CubicSpline;
        // Keyframe k's value: element k (or the middle of three for CUBICSPLINE).
        let value = |k: usize| {
            let e = if cubic { 3 * k + 1 } else { k };
            &self.values[e * w..(e + 1) * w]
        };
        if n == 0 {
            return;
        }
        if n == 1 || t <= self.times[0] {
            out.copy_from_slice(value(0));
            return;
        }
        if t >= self.times[n - 1] {
            out.copy_from_slice(value(n - 1));
            return;
        }
        let k = self
            .times
            .partition_point(|&x| x <= t)
            .saturating_sub(1)
            .min(n - 2);
        let (t0, t1) = (self.times[k], self.times[k + 1]);
        let dt = t1 - t0;
        let u = if dt > 0.0 {
            ((t - t0) / dt).clamp(0.0, 1.0)
        } else {
            0.0
        };
        match self.interpolation {
            Interpolation::Step => out.copy_from_slice(value(k)),
            Interpolation::Linear if rotation && w == 4 => {
                let a = Quat::from_slice(value(k));
                let b = Quat::from_slice(value(k + 1));
                out.copy_from_slice(&slerp(a, b, u).to_array());
            }
            Interpolation::Linear => {
                let (a, b) = (value(k), value(k + 1));
                for i in 0..w {
                    out[i] = a[i] + (b[i] - a[i]) * u;
                }
            }
            Interpolation::CubicSpline => {
                // glTF 2.0 Appendix C: p(u) = (2u³−3u²+1)v_k + (u³−2u²+u)·dt·b_k
                //                           + (−2u³+3u²)v_{k+1} + (u³−u²)·dt·a_{k+1}
                let el = |e: usize| &self.values[e * w..(e + 1) * w];
                let (vk, bk) = (el(3 * k + 1), el(3 * k + 2));
                let (ak1, vk1) = (el(3 * (k + 1)), el(3 * (k + 1) + 1));
                let (u2, u3) = (u * u, u * u * u);
                let h00 = 2.0 * u3 - 3.0 * u2 + 1.0;
                let h10 = u3 - 2.0 * u2 + u;
                let h01 = -2.0 * u3 + 3.0 * u2;
                let h11 = u3 - u2;
                for i in 0..w {
                    out[i] = h00 * vk[i] + h10 * dt * bk[i] + h01 * vk1[i] + h11 * dt * ak1[i];
                }
                if rotation && w == 4 {
                    let q = Quat::from_slice(out).normalize();
                    out.copy_from_slice(&q.to_array());
                }
            }
        }
    }
}

/// Shortest-arc spherical linear interpolation of unit quaternions (Shoemake 1985), falling
/// back to normalised lerp when they are nearly parallel.
fn slerp(a: Quat, b: Quat, u: f32) -> Quat {
    let mut d = a.dot(b);
    let b = if d < 0.0 {
        d = -d;
        -b
    } else {
        b
    };
    if d > 0.9995 {
        return (a + (b - a) * u).normalize();
    }
    let theta = d.clamp(-1.0, 1.0).acos();
    let s = theta.sin();
    let (wa, wb) = (((1.0 - u) * theta).sin() / s, (u * theta).sin() / s);
    Quat::from_xyzw(
        wa * a.x + wb * b.x,
        wa * a.y + wb * b.y,
        wa * a.z + wb * b.z,
        wa * a.w + wb * b.w,
    )
    .normalize()
}

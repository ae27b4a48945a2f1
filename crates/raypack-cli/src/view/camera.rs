//! The viewer's camera: orbit about a pivot or fly, the scene's glTF cameras, and the camera
//! as the `raypack render` flags that reproduce it.
//!
//! The camera is kept as the four values `render` takes (`--eye`, `--look-at`, `--up`,
//! `--fov`) and handed to the tracer as [`CameraOverrides`] with all four set, so that the
//! flags it prints give `render` the very same rays. Moving only ever rewrites those values.

use glam::{Quat, Vec3};
use raypack::{CameraOverrides, PinholeCamera, Prepared};

/// How mouse drags and the arrow keys turn the camera.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Mode {
    /// Around the pivot (`--look-at`), which stays put.
    #[default]
    Orbit,
    /// Around the eye, which stays put.
    Fly,
}

/// Closest the view direction comes to the up axis, radians: turning through the pole would
/// flip the image.
const POLE_MARGIN: f32 = 0.01;

/// Closest the eye zooms to the pivot, in units of [`Controller::speed`].
const MIN_DISTANCE: f32 = 1e-3;

/// Where the camera is and how it moves.
#[derive(Clone, Debug, PartialEq)]
pub struct Controller {
    pub eye: Vec3,
    pub target: Vec3,
    /// The world's up: orbits turn about it.
    pub up: Vec3,
    /// Vertical field of view, degrees.
    pub fov_deg: f32,
    pub mode: Mode,
    /// Scene units per second of the movement keys: half the scene's diagonal.
    pub speed: f32,
    /// Which of the scene's cameras this started from (`None`: the default framing or the
    /// user's flags).
    pub camera: Option<usize>,
}

impl Controller {
    /// The camera `render` would use for `p` with the overrides `ov` (the file's first camera,
    /// else the default framing, then the flags): the same eye, pivot, up and field of view
    /// that [`PinholeCamera::for_bounds`] starts from, so the first frame is `render`'s image.
    pub fn for_scene(p: &Prepared, ov: &CameraOverrides) -> Self {
        let cam = PinholeCamera::for_prepared(p, ov);
        let (lo, hi) = p.bounds().unwrap_or((Vec3::splat(-1.0), Vec3::splat(1.0)));
        let (target, up, fov) = match (p.scene.cameras.first(), ov.fill) {
            (Some(c), false) => (c.target, c.up, c.yfov.to_degrees()),
            _ => (
                (lo + hi) * 0.5,
                Vec3::Y,
                raypack::gpu::CameraParams::FRAME_VFOV_DEG,
            ),
        };
        Self {
            eye: cam.eye,
            target: ov.look_at.unwrap_or(target),
            up: ov.up.unwrap_or(up),
            fov_deg: ov.fov_deg.unwrap_or(fov),
            mode: Mode::Orbit,
            speed: 0.5 * p.diagonal().max(f32::MIN_POSITIVE),
            camera: None,
        }
    }

    /// The scene's camera `index` (a glTF camera), keeping the mode and speed.
    pub fn select(&mut self, p: &Prepared, index: usize) -> bool {
        let Some(c) = p.scene.cameras.get(index) else {
            return false;
        };
        self.eye = c.eye;
        self.target = c.target;
        self.up = c.up;
        self.fov_deg = c.yfov.to_degrees();
        self.camera = Some(index);
        true
    }

    /// The next of the scene's cameras after the current one, then back to `home` (the
    /// camera the viewer started with). Returns what is now shown.
    pub fn next_camera(&mut self, p: &Prepared, home: &Self) -> String {
        let next = self.camera.map_or(0, |i| i + 1);
        if self.select(p, next) {
            format!("camera {next} of {}", p.scene.cameras.len())
        } else {
            let (mode, speed) = (self.mode, self.speed);
            *self = Self {
                mode,
                speed,
                ..home.clone()
            };
            "the starting camera".into()
        }
    }

    /// What the tracer takes: every value set, nothing left to the scene.
    pub fn overrides(&self) -> CameraOverrides {
        CameraOverrides {
            eye: Some(self.eye),
            look_at: Some(self.target),
            up: Some(self.up),
            fov_deg: Some(self.fov_deg),
            fill: false,
        }
    }

    /// The `render` flags of this camera; floats print in their shortest form that reads
    /// back to the same value.
    pub fn render_flags(&self) -> String {
        let v = |v: Vec3| format!("{},{},{}", v.x, v.y, v.z);
        format!(
            "--eye {} --look-at {} --up {} --fov {}",
            v(self.eye),
            v(self.target),
            v(self.up),
            self.fov_deg
        )
    }

    /// Unit forward, right and true-up directions.
    pub fn frame(&self) -> (Vec3, Vec3, Vec3) {
        let c = PinholeCamera::look_at(self.eye, self.target, self.up, self.fov_deg);
        (c.forward, c.right, c.up)
    }

    /// Turns the view direction by `yaw` about the world's up and `pitch` about the camera's
    /// right (radians; positive: to the right and upward), swinging the eye about the pivot
    /// (orbit) or the pivot about the eye (fly).
    pub fn turn(&mut self, yaw: f32, pitch: f32) {
        let up = self.up.normalize_or(Vec3::Y);
        let (forward, right, _) = self.frame();
        // Keep the view direction off the poles of `up`.
        let angle = forward.dot(up).clamp(-1.0, 1.0).acos();
        let pitch = pitch.clamp(
            -(std::f32::consts::PI - POLE_MARGIN - angle).max(0.0),
            (angle - POLE_MARGIN).max(0.0),
        );
        let q = Quat::from_axis_angle(up, -yaw) * Quat::from_axis_angle(right, pitch);
        match self.mode {
            Mode::Orbit => self.eye = self.target + q * (self.eye - self.target),
            Mode::Fly => self.target = self.eye + q * (self.target - self.eye),
        }
    }

    /// Moves eye and pivot together by `(right, up, forward)` in the camera's frame.
    pub fn translate(&mut self, d: Vec3) {
        let (forward, right, up) = self.frame();
        let step = right * d.x + up * d.y + forward * d.z;
        self.eye += step;
        self.target += step;
    }

    /// Drags the scene by `(dx, dy)` fractions of the view height (a right-button drag).
    pub fn pan(&mut self, dx: f32, dy: f32) {
        let dist = (self.target - self.eye).length();
        let h = 2.0 * dist * (self.fov_deg.to_radians() * 0.5).tan();
        self.translate(Vec3::new(-dx * h, dy * h, 0.0));
    }

    /// Zooms by `steps` wheel notches: toward the pivot (orbit, never through it) or forward
    /// (fly).
    pub fn zoom(&mut self, steps: f32) {
        match self.mode {
            Mode::Orbit => {
                let offset = self.eye - self.target;
                let dist = offset.length();
                let closest = MIN_DISTANCE * self.speed;
                let to = (dist * (-0.1 * steps).exp()).max(closest.min(dist));
                self.eye = self.target + offset * (to / dist.max(f32::MIN_POSITIVE));
            }
            Mode::Fly => self.translate(Vec3::new(0.0, 0.0, steps * 0.1 * self.speed)),
        }
    }

    /// Switches orbit ↔ fly; the pivot of orbiting is where the camera looks.
    pub fn toggle_mode(&mut self) -> Mode {
        self.mode = match self.mode {
            Mode::Orbit => Mode::Fly,
            Mode::Fly => Mode::Orbit,
        };
        self.mode
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use raypack::bvh::build::BuildConfig;

    fn cornell() -> Prepared {
        let scene = raypack::scene::load("gen:cornell").expect("gen:cornell");
        Prepared::new(scene, &BuildConfig::balanced())
    }

    fn close(a: Vec3, b: Vec3) -> bool {
        (a - b).length() < 1e-4 * (1.0 + a.length())
    }

    #[test]
    fn the_first_camera_is_renders_camera_exactly() {
        let p = cornell();
        for ov in [
            CameraOverrides::default(),
            CameraOverrides {
                fill: true,
                ..Default::default()
            },
            CameraOverrides {
                eye: Some(Vec3::new(1.0, 2.0, 3.0)),
                fov_deg: Some(30.0),
                ..Default::default()
            },
        ] {
            let c = Controller::for_scene(&p, &ov);
            let want = PinholeCamera::for_prepared(&p, &ov);
            let got = PinholeCamera::for_prepared(&p, &c.overrides());
            assert_eq!(got, want, "{ov:?}");
        }
    }

    #[test]
    fn printed_flags_read_back_to_the_same_camera() {
        let p = cornell();
        let mut c = Controller::for_scene(&p, &CameraOverrides::default());
        c.turn(0.37, -0.21);
        c.pan(0.013, 0.071);
        let flags = c.render_flags();
        let words: Vec<&str> = flags.split_whitespace().collect();
        let get = |name: &str| {
            let i = words.iter().position(|w| *w == name).expect(name);
            words[i + 1]
        };
        let vec = |name: &str| crate::common::parse_vec3(get(name)).expect(name);
        assert_eq!(vec("--eye"), c.eye);
        assert_eq!(vec("--look-at"), c.target);
        assert_eq!(vec("--up"), c.up);
        assert_eq!(get("--fov").parse::<f32>().expect("fov"), c.fov_deg);
    }

    #[test]
    fn orbit_keeps_the_pivot_and_distance_fly_keeps_the_eye() {
        let p = cornell();
        let mut c = Controller::for_scene(&p, &CameraOverrides::default());
        let (target, dist) = (c.target, (c.eye - c.target).length());
        c.turn(1.0, 0.3);
        assert_eq!(c.target, target);
        assert!(((c.eye - c.target).length() - dist).abs() < 1e-4 * dist);
        let eye = c.eye;
        assert_eq!(c.toggle_mode(), Mode::Fly);
        c.turn(-0.4, 0.2);
        assert_eq!(c.eye, eye);
        assert!(!close(c.target, target), "fly turned the view");
    }

    #[test]
    fn turning_up_stops_short_of_the_pole() {
        let p = cornell();
        let mut c = Controller::for_scene(&p, &CameraOverrides::default());
        for _ in 0..50 {
            c.turn(0.0, 0.5);
        }
        let (forward, _, _) = c.frame();
        let angle = forward.dot(Vec3::Y).acos();
        assert!(angle > 0.5 * POLE_MARGIN && angle < 0.2, "angle {angle}");
        assert!(c.eye.is_finite());
    }

    #[test]
    fn zoom_never_passes_the_pivot_and_pan_moves_both() {
        let p = cornell();
        let mut c = Controller::for_scene(&p, &CameraOverrides::default());
        let before = c.clone();
        c.pan(0.1, 0.0);
        assert!(close(c.eye - c.target, before.eye - before.target));
        assert!(!close(c.eye, before.eye));
        for _ in 0..200 {
            c.zoom(3.0);
        }
        let dist = (c.eye - c.target).length();
        assert!(
            (dist - MIN_DISTANCE * c.speed).abs() < 1e-3 * dist,
            "{dist}"
        );
    }

    #[test]
    fn cameras_cycle_through_the_scenes_and_back_home() {
        let mut p = cornell();
        let base = raypack::scene::Camera {
            eye: Vec3::new(0.0, 1.0, 5.0),
            target: Vec3::ZERO,
            up: Vec3::Y,
            yfov: 0.5,
            aspect: None,
        };
        p.scene.cameras = vec![
            base,
            raypack::scene::Camera {
                eye: Vec3::new(4.0, 0.0, 0.0),
                ..base
            },
        ];
        let home = Controller::for_scene(&p, &CameraOverrides::default());
        assert_eq!(
            home.eye,
            PinholeCamera::for_prepared(&p, &Default::default()).eye
        );
        let mut c = home.clone();
        c.toggle_mode();
        assert_eq!(c.next_camera(&p, &home), "camera 0 of 2");
        assert_eq!(c.next_camera(&p, &home), "camera 1 of 2");
        assert_eq!(
            (c.eye, c.fov_deg),
            (Vec3::new(4.0, 0.0, 0.0), 0.5f32.to_degrees())
        );
        assert_eq!(c.next_camera(&p, &home), "the starting camera");
        assert_eq!((c.eye, c.mode), (home.eye, Mode::Fly));
    }
}

//! The viewer's key map: which key does what, the table `raypack view --help` and the README
//! print, and the movement keys held down.
//!
//! Keys are physical (their place on a US layout), so W A S D sit under the left hand on any
//! layout.

use glam::Vec3;
use winit::keyboard::KeyCode;

/// What a key press does once.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Action {
    Quit,
    /// Orbit ↔ fly.
    ToggleMode,
    /// The scene's next glTF camera, then back to the starting one.
    NextCamera,
    /// Back to the starting camera.
    ResetCamera,
    /// Print the camera as `raypack render` flags.
    PrintCamera,
    Screenshot,
    /// single → subgroup → packet.
    NextKernel,
    /// path → eyelight → lambert → ao.
    NextShading,
    /// standard → watertight → robust.
    NextPrecision,
    /// Exposure up or down by half a stop (display only: the samples stay).
    Exposure(i8),
    /// Print the key map.
    Help,
}

/// The single-press keys.
pub fn action(key: KeyCode) -> Option<Action> {
    Some(match key {
        KeyCode::Escape => Action::Quit,
        KeyCode::Tab => Action::ToggleMode,
        KeyCode::KeyC => Action::NextCamera,
        KeyCode::KeyR | KeyCode::Home => Action::ResetCamera,
        KeyCode::KeyV => Action::PrintCamera,
        KeyCode::F12 | KeyCode::KeyP => Action::Screenshot,
        KeyCode::KeyK => Action::NextKernel,
        KeyCode::KeyL => Action::NextShading,
        KeyCode::KeyT => Action::NextPrecision,
        KeyCode::Equal | KeyCode::NumpadAdd => Action::Exposure(1),
        KeyCode::Minus | KeyCode::NumpadSubtract => Action::Exposure(-1),
        KeyCode::KeyH | KeyCode::F1 => Action::Help,
        _ => return None,
    })
}

/// What a key held down does, per second: a move in the camera's frame, or a turn.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Held {
    /// `(right, up, forward)` in units of the camera's speed.
    Move(Vec3),
    /// `(yaw, pitch)` in radians.
    Turn(f32, f32),
    /// Moves and turns go this many times faster.
    Fast,
}

/// Radians per second of the arrow keys.
const TURN_RATE: f32 = 1.2;
/// How many times faster Shift moves.
pub const FAST: f32 = 4.0;

/// The keys that act while held.
pub fn held(key: KeyCode) -> Option<Held> {
    Some(match key {
        KeyCode::KeyW => Held::Move(Vec3::Z),
        KeyCode::KeyS => Held::Move(Vec3::NEG_Z),
        KeyCode::KeyA => Held::Move(Vec3::NEG_X),
        KeyCode::KeyD => Held::Move(Vec3::X),
        KeyCode::KeyE | KeyCode::Space => Held::Move(Vec3::Y),
        KeyCode::KeyQ => Held::Move(Vec3::NEG_Y),
        KeyCode::ArrowLeft => Held::Turn(-TURN_RATE, 0.0),
        KeyCode::ArrowRight => Held::Turn(TURN_RATE, 0.0),
        KeyCode::ArrowUp => Held::Turn(0.0, TURN_RATE),
        KeyCode::ArrowDown => Held::Turn(0.0, -TURN_RATE),
        KeyCode::ShiftLeft | KeyCode::ShiftRight => Held::Fast,
        _ => return None,
    })
}

/// The keys held down now.
#[derive(Clone, Debug, Default)]
pub struct HeldKeys(Vec<KeyCode>);

impl HeldKeys {
    pub fn press(&mut self, key: KeyCode) {
        if held(key).is_some() && !self.0.contains(&key) {
            self.0.push(key);
        }
    }

    pub fn release(&mut self, key: KeyCode) {
        self.0.retain(|k| *k != key);
    }

    /// Everything released (the window lost focus: its key-ups go elsewhere).
    pub fn clear(&mut self) {
        self.0.clear();
    }

    /// The sum of the held moves and turns, Shift applied: `(move, (yaw, pitch))` per second.
    pub fn motion(&self) -> (Vec3, (f32, f32)) {
        let (mut mv, mut turn, mut scale) = (Vec3::ZERO, (0.0, 0.0), 1.0);
        for h in self.0.iter().filter_map(|k| held(*k)) {
            match h {
                Held::Move(d) => mv += d,
                Held::Turn(y, p) => turn = (turn.0 + y, turn.1 + p),
                Held::Fast => scale = FAST,
            }
        }
        (mv * scale, (turn.0 * scale, turn.1 * scale))
    }

    /// True while a held key moves or turns the camera.
    pub fn moving(&self) -> bool {
        let (mv, (y, p)) = self.motion();
        mv != Vec3::ZERO || y != 0.0 || p != 0.0
    }
}

/// The key map as (keys, what they do): `--help`, the `H` key and the README print it.
pub const KEY_MAP: &[(&str, &str)] = &[
    ("left drag", "orbit about the pivot (fly: look around)"),
    ("right or middle drag", "pan"),
    ("wheel", "zoom toward the pivot (fly: move forward)"),
    ("W A S D, Q E", "move forward, left, back, right, down, up"),
    ("arrow keys", "orbit (fly: look around)"),
    ("Shift", "move and turn 4x faster"),
    ("Tab", "orbit / fly"),
    (
        "C",
        "next glTF camera of the scene, then the starting camera",
    ),
    ("R", "back to the starting camera"),
    ("V", "print the camera as `raypack render` flags"),
    ("K", "kernel: single, subgroup, packet"),
    ("L", "shading: path, eyelight, lambert, ao"),
    ("T", "precision: standard, watertight, robust"),
    ("+ / -", "exposure up / down half a stop"),
    ("P or F12", "screenshot (PNG of the presented frame)"),
    ("H or F1", "print this key map"),
    ("Esc", "quit"),
];

/// [`KEY_MAP`] as aligned lines.
pub fn key_map_text() -> String {
    let w = KEY_MAP.iter().map(|(k, _)| k.len()).max().unwrap_or(0);
    KEY_MAP
        .iter()
        .map(|(k, what)| format!("  {k:<w$}  {what}\n"))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn no_key_does_two_things() {
        let all = [
            KeyCode::Escape,
            KeyCode::Tab,
            KeyCode::KeyC,
            KeyCode::KeyR,
            KeyCode::KeyV,
            KeyCode::KeyP,
            KeyCode::F12,
            KeyCode::KeyK,
            KeyCode::KeyL,
            KeyCode::KeyT,
            KeyCode::Equal,
            KeyCode::Minus,
            KeyCode::KeyH,
            KeyCode::KeyW,
            KeyCode::KeyA,
            KeyCode::KeyS,
            KeyCode::KeyD,
            KeyCode::KeyQ,
            KeyCode::KeyE,
            KeyCode::ArrowUp,
            KeyCode::ShiftLeft,
        ];
        for k in all {
            assert!(
                action(k).is_some() != held(k).is_some(),
                "{k:?} must be exactly one of a press key and a held key"
            );
        }
    }

    #[test]
    fn held_keys_sum_and_shift_speeds_up() {
        let mut h = HeldKeys::default();
        assert!(!h.moving());
        h.press(KeyCode::KeyW);
        h.press(KeyCode::KeyD);
        h.press(KeyCode::KeyW);
        assert_eq!(h.motion().0, Vec3::new(1.0, 0.0, 1.0));
        h.press(KeyCode::ShiftLeft);
        assert_eq!(h.motion().0, Vec3::new(FAST, 0.0, FAST));
        h.release(KeyCode::KeyW);
        h.release(KeyCode::KeyD);
        assert!(!h.moving(), "Shift alone does not move");
        h.press(KeyCode::ArrowLeft);
        assert!(h.motion().1.0 < 0.0);
        h.clear();
        assert!(!h.moving());
    }

    #[test]
    fn the_key_map_names_every_action() {
        let text = key_map_text();
        for word in [
            "single",
            "subgroup",
            "packet",
            "path",
            "screenshot",
            "render",
        ] {
            assert!(text.contains(word), "{word} missing:\n{text}");
        }
    }
}

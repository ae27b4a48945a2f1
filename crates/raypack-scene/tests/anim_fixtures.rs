//! Animation sampling on the project's own tiny fixtures (`assets/fixtures/anim`, written by
//! `make_fixtures.py` there): STEP, CUBICSPLINE (translation and rotation), LINEAR slerp,
//! STEP morph weights, two-set skinning with renormalised weights, and one file per kind of bad
//! data, each of which must give an error (never a panic).

use std::path::PathBuf;

use glam::{Quat, Vec3};
use raypack_scene::{AnimatedScene, SceneError};

fn fixture(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../../assets/fixtures/anim")
        .join(name)
}

fn load(name: &str) -> AnimatedScene {
    AnimatedScene::load(fixture(name)).unwrap_or_else(|e| panic!("{name}: {e}"))
}

fn close(a: Vec3, b: Vec3, what: &str) {
    assert!(
        (a - b).abs().max_element() < 1e-5,
        "{what}: got {a}, expected {b}"
    );
}

/// Positions of the `mover` triangle (vertices 0..3) at time `t` of animation `name`.
fn mover(s: &AnimatedScene, name: &str, t: f32) -> [Vec3; 3] {
    let a = s.select(name).expect("animation exists");
    let mut sc = s.scene();
    s.pose_at(a, t, &mut sc);
    [sc.positions[0], sc.positions[1], sc.positions[2]]
}

const TRI: [Vec3; 3] = [Vec3::ZERO, Vec3::X, Vec3::Y];

#[test]
fn lists_and_selects_animations() {
    let s = load("interp.gltf");
    let names: Vec<_> = s
        .animations()
        .into_iter()
        .map(|(_, n, d)| (n.unwrap_or_default(), d))
        .collect();
    assert_eq!(
        names,
        vec![
            ("step".into(), 2.0),
            ("cubic".into(), 2.0),
            ("cubic_rot".into(), 2.0),
            ("slerp".into(), 2.0),
            ("weights_step".into(), 2.0)
        ]
    );
    assert_eq!(s.select("cubic").ok(), Some(1));
    assert_eq!(s.select("3").ok(), Some(3));
    let e = s.select("nope").expect_err("unknown animation");
    assert!(
        e.to_string().contains("cubic_rot"),
        "error lists the animations: {e}"
    );
    assert!(s.select("9").is_err());
    assert_eq!(s.triangle_count(), 2);
}

#[test]
fn step_holds_the_earlier_keyframe() {
    let s = load("interp.gltf");
    // keys: t=0 (0,0,0), t=1 (1,0,0), t=2 (2,5,0)
    for (t, off) in [
        (-1.0, Vec3::ZERO),
        (0.0, Vec3::ZERO),
        (0.99, Vec3::ZERO),
        (1.0, Vec3::X),
        (1.5, Vec3::X),
        (2.0, Vec3::new(2.0, 5.0, 0.0)),
        (7.0, Vec3::new(2.0, 5.0, 0.0)),
    ] {
        let p = mover(&s, "step", t);
        for k in 0..3 {
            close(p[k], TRI[k] + off, &format!("step t={t} vertex {k}"));
        }
    }
}

#[test]
fn cubic_spline_translation_follows_hermite() {
    let s = load("interp.gltf");
    // keys t0=0: v=(0,0,0) out=(1,0,0); t1=2: in=(3,0,0) v=(4,0,0); dt = 2.
    let hermite = |u: f32| {
        let (v0, b0, a1, v1) = (0.0, 1.0, 3.0, 4.0);
        let dt = 2.0;
        (2.0 * u.powi(3) - 3.0 * u * u + 1.0) * v0
            + (u.powi(3) - 2.0 * u * u + u) * dt * b0
            + (-2.0 * u.powi(3) + 3.0 * u * u) * v1
            + (u.powi(3) - u * u) * dt * a1
    };
    for t in [0.0f32, 0.25, 0.5, 1.0, 1.7, 2.0] {
        let x = hermite(t / 2.0);
        let p = mover(&s, "cubic", t);
        close(p[0], Vec3::new(x, 0.0, 0.0), &format!("cubic t={t}"));
    }
    // At the keys the value itself (the tangents' 9s never leak in).
    close(mover(&s, "cubic", 0.0)[1], Vec3::X, "cubic key 0");
    close(
        mover(&s, "cubic", 2.0)[1],
        Vec3::X + Vec3::new(4.0, 0.0, 0.0),
        "cubic key 1",
    );
}

#[test]
fn cubic_spline_rotation_is_normalised_hermite() {
    let s = load("interp.gltf");
    // q0 = identity, out-tangent (0,0,0.5,0); q1 = 90° about z, in-tangent (0,0,0.5,0); dt = 2.
    let h = std::f32::consts::FRAC_1_SQRT_2;
    for t in [0.0f32, 0.6, 1.0, 1.5, 2.0] {
        let u = t / 2.0;
        let (h00, h10, h01, h11) = (
            2.0 * u.powi(3) - 3.0 * u * u + 1.0,
            u.powi(3) - 2.0 * u * u + u,
            -2.0 * u.powi(3) + 3.0 * u * u,
            u.powi(3) - u * u,
        );
        let z = h10 * 2.0 * 0.5 + h01 * h + h11 * 2.0 * 0.5;
        let w = h00 * 1.0 + h01 * h;
        let q = Quat::from_xyzw(0.0, 0.0, z, w).normalize();
        let p = mover(&s, "cubic_rot", t);
        close(p[1], q * Vec3::X, &format!("cubic_rot t={t}"));
    }
}

#[test]
fn linear_rotation_is_slerp() {
    let s = load("interp.gltf");
    // identity -> 180° about z over 2 s: angle = 90° · t
    for t in [0.0f32, 0.5, 1.0, 1.5] {
        let ang = std::f32::consts::FRAC_PI_2 * t;
        let p = mover(&s, "slerp", t);
        close(
            p[1],
            Vec3::new(ang.cos(), ang.sin(), 0.0),
            &format!("slerp t={t}"),
        );
    }
}

#[test]
fn step_morph_weights_and_mesh_defaults() {
    let s = load("interp.gltf");
    // Morphed triangle: vertices 3..6, node at z=5; targets: +z on all; +x on vertex 0.
    // Mesh default weights (0.25, 0) apply when no animation drives them.
    let mut sc = s.scene();
    s.pose_at(usize::MAX, 0.0, &mut sc);
    close(
        sc.positions[3],
        Vec3::new(0.0, 0.0, 5.25),
        "rest pose uses mesh weights",
    );
    let a = s.select("weights_step").expect("exists");
    // keys: t=0 (0,0), t=1 (1,0), t=2 (0.5,1)
    for (t, w) in [(0.5, [0.0, 0.0]), (1.2, [1.0, 0.0]), (2.0, [0.5, 1.0])] {
        s.pose_at(a, t, &mut sc);
        let z = 5.0 + w[0];
        close(
            sc.positions[3],
            Vec3::new(w[1], 0.0, z),
            &format!("weights t={t} v0"),
        );
        close(
            sc.positions[4],
            Vec3::new(1.0, 0.0, z),
            &format!("weights t={t} v1"),
        );
    }
    assert!(!s.instances[1].rigid && s.instances[0].rigid);
}

#[test]
fn skinning_two_sets_renormalised() {
    let s = load("skin.gltf");
    let a = s.select("bend").expect("exists");
    let mut sc = s.scene();
    // At t = 0.5 the tip joint (at (0,1,0)) has turned 45° about z.
    let t = 0.5;
    s.pose_at(a, t, &mut sc);
    let r = Quat::from_rotation_z(std::f32::consts::FRAC_PI_4);
    let tip = |p: Vec3| Vec3::Y + r * (p - Vec3::Y);
    close(sc.positions[0], Vec3::ZERO, "v0 root joint");
    close(sc.positions[1], Vec3::X, "v1 root joint");
    close(
        sc.positions[2],
        tip(Vec3::new(0.0, 2.0, 0.0)),
        "v2 tip joint",
    );
    // v3: file weights (1.0 j0, 0.5 j1) + set 1 (0.5 j1), sum 2 -> renormalised 0.5 / 0.5.
    let p3 = Vec3::new(1.0, 2.0, 0.0);
    close(
        sc.positions[3],
        0.5 * p3 + 0.5 * tip(p3),
        "v3 blended, renormalised",
    );
    // The skinned mesh node's own translation (100, 0, 0) is ignored (glTF §3.7.3).
    assert!(sc.positions.iter().all(|p| p.x < 10.0));
    assert_eq!(s.meshes[0].primitives[0].influences, 8);
}

#[test]
fn copies_place_and_phase() {
    let s = load("skin.gltf");
    let c = s.copies(4, 7);
    assert_eq!(c.triangle_count(), 4 * s.triangle_count());
    let mut sc = c.scene();
    assert_eq!(sc.indices.len(), 8);
    c.pose_at(0, 0.25, &mut sc);
    let mut one = s.scene();
    s.pose_at(0, 0.25, &mut one);
    // Copy 0 has no phase and no offset.
    for v in 0..4 {
        close(
            sc.positions[v],
            one.positions[v],
            "copy 0 equals the original",
        );
    }
    // Other copies sit elsewhere.
    assert!(
        sc.positions[4..]
            .iter()
            .zip(one.positions.iter().cycle())
            .any(|(a, b)| (*a - *b).length() > 0.5)
    );
    // Deterministic.
    let mut again = c.scene();
    s.copies(4, 7).pose_at(0, 0.25, &mut again);
    assert_eq!(sc.positions, again.positions);
}

#[test]
fn pose_at_replaces_a_mismatched_scene() {
    let s = load("interp.gltf");
    let mut sc = raypack_scene::Scene::default();
    s.pose_at(0, 1.0, &mut sc);
    assert_eq!(sc.indices.len(), 2);
    assert_eq!(sc.positions.len(), 6);
}

#[test]
fn bad_data_is_an_error_not_a_panic() {
    let cases: &[(&str, &str)] = &[
        ("count_mismatch.gltf", "output values"),
        ("missing_input.gltf", "glTF"),
        ("input_no_data.gltf", "Missing data"),
        ("input_wrong_type.gltf", "expected Scalar"),
        ("joint_out_of_range.gltf", "joint index 5 out of range"),
        ("joints_without_weights.gltf", "pairs"),
        ("times_decrease.gltf", "decrease"),
        ("cubic_needs_3x.gltf", "3 × 3"),
        ("weights_without_targets.gltf", "no morph targets"),
        ("accessor_past_buffer.gltf", "outside its buffer"),
    ];
    for (file, needle) in cases {
        let r = std::panic::catch_unwind(|| AnimatedScene::load(fixture(&format!("bad/{file}"))));
        let r = r.unwrap_or_else(|_| panic!("{file}: load panicked"));
        match r {
            Ok(_) => panic!("{file}: loaded without error"),
            Err(e @ SceneError::Malformed { .. }) => {
                let msg = e.to_string();
                assert!(
                    msg.contains(needle),
                    "{file}: error '{msg}' should mention '{needle}'"
                );
            }
            Err(e) => panic!("{file}: unexpected error kind {e:?}"),
        }
    }
    assert!(matches!(
        AnimatedScene::load(fixture("nope.gltf")),
        Err(SceneError::Io { .. })
    ));
}

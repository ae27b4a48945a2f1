//! Animation sampling on the shared scenes: every animated file loads and poses without NaNs;
//! rigged_simple's skinning and animated_morph_cube's morphing agree with values computed here
//! from the files' raw bytes with independent, straightforward matrix math.

use glam::Vec3;
use raypack_scene::AnimatedScene;
use raypack_testkit::shared_scenes_dir;

/// The animated shared scenes: (file, animations, triangles).
const ANIMATED: &[(&str, usize, usize)] = &[
    ("cesium_man/CesiumMan.gltf", 1, 4_672),
    ("rigged_figure/RiggedFigure.gltf", 1, 256),
    ("rigged_simple/RiggedSimple.gltf", 1, 188),
    ("brain_stem/BrainStem.gltf", 1, 61_666),
    ("animated_morph_cube/AnimatedMorphCube.gltf", 1, 12),
    ("animated_morph_sphere/AnimatedMorphSphere.gltf", 1, 960),
    ("cesium_milk_truck/CesiumMilkTruck.gltf", 1, 3_624),
    ("fox/Fox.glb", 3, 576),
];

#[test]
fn every_animated_scene_poses() {
    let dir = shared_scenes_dir();
    for &(file, nanim, ntris) in ANIMATED {
        let s = AnimatedScene::load(dir.join(file)).unwrap_or_else(|e| panic!("{file}: {e}"));
        assert_eq!(s.animations().len(), nanim, "{file}: animations");
        assert_eq!(s.triangle_count(), ntris, "{file}: triangles");
        let mut sc = s.scene();
        let rest_idx = sc.indices.clone();
        for a in 0..nanim {
            let d = s.duration(a);
            assert!(d > 0.0, "{file}: animation {a} duration {d}");
            let mut moved = false;
            let first = {
                s.pose_at(a, 0.0, &mut sc);
                sc.positions.clone()
            };
            for t in [0.0, 0.37 * d, d] {
                s.pose_at(a, t, &mut sc);
                assert_eq!(sc.indices, rest_idx, "{file}: topology changed");
                assert!(
                    sc.positions.iter().all(|p| p.is_finite()),
                    "{file} t={t}: non-finite position"
                );
                if let Some(n) = &sc.normals {
                    assert!(
                        n.iter().all(|v| v.is_finite()),
                        "{file} t={t}: non-finite normal"
                    );
                }
                moved |= sc
                    .positions
                    .iter()
                    .zip(&first)
                    .any(|(a, b)| (*a - *b).length() > 1e-4);
            }
            assert!(moved, "{file}: animation {a} moves nothing");
        }
    }
}

#[test]
fn fox_animations_by_name() {
    let s = AnimatedScene::load(shared_scenes_dir().join("fox/Fox.glb")).expect("fox loads");
    for (i, name) in ["Survey", "Walk", "Run"].iter().enumerate() {
        assert_eq!(s.select(name).ok(), Some(i), "{name}");
    }
}

#[test]
fn milk_truck_wheels_are_rigid_instances() {
    let s = AnimatedScene::load(shared_scenes_dir().join("cesium_milk_truck/CesiumMilkTruck.gltf"))
        .expect("loads");
    assert!(s.instances.iter().all(|i| i.rigid));
    // Rigid instances: posed vertices = instance transform × mesh-local positions.
    let d = s.duration(0);
    let mut sc = s.scene();
    s.pose_at(0, 0.4 * d, &mut sc);
    let xf = s.instance_transforms(0, 0.4 * d);
    for (inst, m) in s.instances.iter().zip(&xf) {
        let prim = &s.meshes[inst.mesh].primitives[inst.primitive];
        for v in [0, prim.positions.len() / 2, prim.positions.len() - 1] {
            let want = m.transform_point3(prim.positions[v]);
            let got = sc.positions[inst.first_vertex + v];
            assert!(
                (want - got).length() < 1e-5,
                "node {} vertex {v}: {got} vs {want}",
                inst.node
            );
        }
    }
}

// ---- independent reference: raw bytes + hand-written math -------------------------------

type M4 = [[f32; 4]; 4]; // column-major: m[col][row]

fn mul(a: &M4, b: &M4) -> M4 {
    let mut r = [[0.0; 4]; 4];
    for c in 0..4 {
        for rr in 0..4 {
            r[c][rr] = (0..4).map(|k| a[k][rr] * b[c][k]).sum();
        }
    }
    r
}

fn apply(m: &M4, p: [f32; 3]) -> [f32; 3] {
    let mut o = [0.0; 3];
    for r in 0..3 {
        o[r] = m[0][r] * p[0] + m[1][r] * p[1] + m[2][r] * p[2] + m[3][r];
    }
    o
}

/// T · R · S from translation, unit quaternion (x, y, z, w) and scale.
fn trs(t: [f32; 3], q: [f32; 4], s: [f32; 3]) -> M4 {
    let [x, y, z, w] = q;
    let r = [
        [
            1.0 - 2.0 * (y * y + z * z),
            2.0 * (x * y + z * w),
            2.0 * (x * z - y * w),
        ],
        [
            2.0 * (x * y - z * w),
            1.0 - 2.0 * (x * x + z * z),
            2.0 * (y * z + x * w),
        ],
        [
            2.0 * (x * z + y * w),
            2.0 * (y * z - x * w),
            1.0 - 2.0 * (x * x + y * y),
        ],
    ];
    let mut m = [[0.0; 4]; 4];
    for c in 0..3 {
        for rr in 0..3 {
            m[c][rr] = r[c][rr] * s[c];
        }
    }
    m[3] = [t[0], t[1], t[2], 1.0];
    m
}

/// Raw JSON + bin, read without the crate's readers except for JSON field access.
struct Raw {
    doc: gltf::Document,
    bin: Vec<u8>,
}

impl Raw {
    fn open(dir: &str, gltf_file: &str, bin_file: &str) -> Self {
        let d = shared_scenes_dir().join(dir);
        let g = gltf::Gltf::open(d.join(gltf_file)).expect("json");
        let bin = std::fs::read(d.join(bin_file)).expect("bin");
        Raw {
            doc: g.document,
            bin,
        }
    }
    /// Little-endian components of accessor `i` (tightly packed views only).
    fn comps(&self, i: usize) -> Vec<f32> {
        let a = self.doc.accessors().nth(i).expect("accessor");
        let v = a.view().expect("view");
        assert!(
            v.stride().is_none() || v.stride() == Some(a.size()),
            "packed view"
        );
        let start = v.offset() + a.offset();
        let n = a.count() * a.dimensions().multiplicity();
        let b = &self.bin[start..];
        (0..n)
            .map(|k| match a.data_type() {
                gltf::accessor::DataType::F32 => {
                    f32::from_le_bytes([b[4 * k], b[4 * k + 1], b[4 * k + 2], b[4 * k + 3]])
                }
                gltf::accessor::DataType::U16 => {
                    f32::from(u16::from_le_bytes([b[2 * k], b[2 * k + 1]]))
                }
                gltf::accessor::DataType::U8 => f32::from(b[k]),
                t => panic!("type {t:?}"),
            })
            .collect()
    }
    /// Linear (or slerp for width 4) sample of sampler (input, output) at t.
    fn sample(&self, input: usize, output: usize, width: usize, t: f32) -> Vec<f32> {
        let ts = self.comps(input);
        let vs = self.comps(output);
        let k = ts
            .iter()
            .rposition(|&x| x <= t)
            .unwrap_or(0)
            .min(ts.len() - 2);
        let u = ((t - ts[k]) / (ts[k + 1] - ts[k])).clamp(0.0, 1.0);
        let a = &vs[k * width..(k + 1) * width];
        let b = &vs[(k + 1) * width..(k + 2) * width];
        if width != 4 {
            return a.iter().zip(b).map(|(x, y)| x + (y - x) * u).collect();
        }
        let mut d: f32 = a.iter().zip(b).map(|(x, y)| x * y).sum();
        let sign = if d < 0.0 { -1.0 } else { 1.0 };
        d *= sign;
        let th = d.min(1.0).acos();
        let (wa, wb) = if th < 1e-4 {
            (1.0 - u, u)
        } else {
            (((1.0 - u) * th).sin() / th.sin(), (u * th).sin() / th.sin())
        };
        let q: Vec<f32> = a
            .iter()
            .zip(b)
            .map(|(x, y)| wa * x + wb * sign * y)
            .collect();
        let n = q.iter().map(|x| x * x).sum::<f32>().sqrt();
        q.into_iter().map(|x| x / n).collect()
    }
}

#[test]
fn rigged_simple_skinning_by_hand() {
    // From RiggedSimple.gltf: node 0 (matrix) -> node 4 -> node 2 (joint 0) -> node 3 (joint 1);
    // node 1 holds the skinned mesh. Samplers: node 2 T/R/S = (5,6) (5,7) (5,8),
    // node 3 T/R/S = (9,10) (9,11) (9,12). Mesh: JOINTS_0 = 1, POSITION = 3, WEIGHTS_0 = 4;
    // inverse bind matrices = 13.
    let raw = Raw::open("rigged_simple", "RiggedSimple.gltf", "RiggedSimple0.bin");
    let t = 1.3;
    let local = |ti: usize, ri: usize, si: usize, input: usize| {
        let tt = raw.sample(input, ti, 3, t);
        let r = raw.sample(input, ri, 4, t);
        let s = raw.sample(input, si, 3, t);
        trs(
            [tt[0], tt[1], tt[2]],
            [r[0], r[1], r[2], r[3]],
            [s[0], s[1], s[2]],
        )
    };
    let m0: M4 = [
        [1.0, 0.0, 0.0, 0.0],
        [0.0, 0.0, -1.0, 0.0],
        [0.0, 1.0, 0.0, 0.0],
        [0.0, 0.0, 0.0, 1.0],
    ];
    let w2 = mul(&m0, &local(6, 7, 8, 5)); // node 4 is identity
    let w3 = mul(&w2, &local(10, 11, 12, 9));
    let ibm = raw.comps(13);
    let ib = |j: usize| -> M4 {
        let c = &ibm[16 * j..16 * j + 16];
        [
            [c[0], c[1], c[2], c[3]],
            [c[4], c[5], c[6], c[7]],
            [c[8], c[9], c[10], c[11]],
            [c[12], c[13], c[14], c[15]],
        ]
    };
    let jm = [mul(&w2, &ib(0)), mul(&w3, &ib(1))];
    let (pos, joints, weights) = (raw.comps(3), raw.comps(1), raw.comps(4));

    let s = AnimatedScene::load(shared_scenes_dir().join("rigged_simple/RiggedSimple.gltf"))
        .expect("loads");
    let mut sc = s.scene();
    s.pose_at(0, t, &mut sc);
    let mut checked = 0;
    for v in [0usize, 20, 47, 70, 95] {
        let p = [pos[3 * v], pos[3 * v + 1], pos[3 * v + 2]];
        let mut want = [0.0f32; 3];
        let wsum: f32 = (0..4).map(|k| weights[4 * v + k]).sum();
        for k in 0..4 {
            let w = weights[4 * v + k] / wsum;
            if w > 0.0 {
                let q = apply(&jm[joints[4 * v + k] as usize], p);
                (0..3).for_each(|i| want[i] += w * q[i]);
            }
        }
        let got = sc.positions[v];
        let want = Vec3::from_array(want);
        assert!(
            (got - want).length() < 1e-4,
            "vertex {v}: got {got}, by hand {want}"
        );
        checked += usize::from((0..4).filter(|&k| weights[4 * v + k] > 0.0).count() > 1);
    }
    assert!(
        checked >= 1,
        "at least one checked vertex blends two joints"
    );
}

#[test]
#[expect(
    clippy::approx_constant,
    reason = "the rotation is the file's raw numbers"
)]
fn animated_morph_cube_by_hand() {
    // Node 0: rotation (0, 0.7071067, -0.7071068, 0), scale 100, mesh 0; POSITION = 2,
    // target POSITIONs = 4 and 7, NORMAL = 0 with target NORMALs 3 and 6; weights sampler (10, 11).
    let raw = Raw::open(
        "animated_morph_cube",
        "AnimatedMorphCube.gltf",
        "AnimatedMorphCube.bin",
    );
    let s =
        AnimatedScene::load(shared_scenes_dir().join("animated_morph_cube/AnimatedMorphCube.gltf"))
            .expect("loads");
    let m = trs([0.0; 3], [0.0, 0.7071067, -0.7071068, 0.0], [100.0; 3]);
    let (base, d0, d1) = (raw.comps(2), raw.comps(4), raw.comps(7));
    let mut sc = s.scene();
    let d = s.duration(0);
    for t in [0.3 * d, 0.5 * d, 0.81 * d] {
        let w = raw.sample(10, 11, 2, t);
        assert!(
            w.iter().any(|&x| x > 0.05),
            "t={t}: weights {w:?} too small to test anything"
        );
        s.pose_at(0, t, &mut sc);
        for v in 0..24 {
            let p: [f32; 3] = std::array::from_fn(|i| {
                base[3 * v + i] + w[0] * d0[3 * v + i] + w[1] * d1[3 * v + i]
            });
            let want = Vec3::from_array(apply(&m, p));
            let got = sc.positions[v];
            assert!(
                (got - want).length() < 1e-4,
                "t={t} vertex {v}: got {got}, by hand {want}"
            );
        }
    }
}

#[test]
fn animated_scenes_keep_their_textures_and_uvs() {
    let dir = shared_scenes_dir();
    for file in [
        "cesium_milk_truck/CesiumMilkTruck.gltf",
        "cesium_man/CesiumMan.gltf",
        "fox/Fox.glb",
    ] {
        let anim = AnimatedScene::load(dir.join(file)).expect("loads");
        let still = raypack_scene::gltf_load::load(&dir.join(file)).expect("loads");
        let s = anim.scene();
        assert!(!s.textures.is_empty(), "{file}: no textures");
        assert_eq!(s.textures, still.textures, "{file}: textures");
        let uvs = s.uvs.as_ref().expect("uvs");
        assert_eq!(uvs.len(), s.positions.len(), "{file}");
        // Both loaders place primitives in the same order: the same uv per vertex and the
        // same material per triangle (the rest pose's texture lookups).
        assert_eq!(Some(uvs), still.uvs.as_ref(), "{file}: uvs");
        let name = |ids: &Option<Vec<u32>>, mats: &[raypack_scene::Material]| -> Vec<String> {
            let ids = ids.as_ref().expect("material ids");
            ids.iter().map(|&i| mats[i as usize].name.clone()).collect()
        };
        assert_eq!(
            name(&s.material_ids, &s.materials),
            name(&still.material_ids, &still.materials),
            "{file}: materials"
        );
    }
}

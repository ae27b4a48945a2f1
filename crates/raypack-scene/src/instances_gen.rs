//! Scenes as meshes and instances from a scene spec ([`load_instanced`]): a glTF file
//! ([`crate::gltf_instances`]) or the generated `gen:instances:src=SCENE,n=N[,seed=S]`
//! ([`instances`]: one mesh placed `n` times on the copies' grid, each placement also scaled),
//! and the flattening of any [`InstancedScene`] into one [`Scene`] ([`InstancedScene::flatten`]),
//! which is what `gen:instances` gives every command that takes a flat scene.

use std::path::Path;

use glam::{DMat3, DMat4, DVec3, Mat3, Vec3};
use rayon::prelude::*;

use crate::generate::copy_placements;
use crate::gltf_instances::{InstancedScene, SceneInstance, SceneMesh};
use crate::rng::SplitMix64;
use crate::spec::{Params, bad, split_top_level};
use crate::{Scene, SceneError};

/// The uniform scale of each placement of `gen:instances` is drawn from this range.
pub const SCALE_RANGE: (f64, f64) = (0.5, 1.5);

/// `n` placements of `src`'s triangles, kept as one mesh in `src`'s own coordinates: the
/// rotations and grid cells of [`crate::generate::copies`] with the same seed (the mesh
/// centred and scaled to a bounding-box diagonal of 1), each also scaled uniformly by a value
/// in [`SCALE_RANGE`] drawn from a second stream of `seed`. Placement `k`'s triangles are
/// flattened triangles `k · |src| ..`; all transforms are composed in f64 and rounded once.
pub fn instances(src: &Scene, n: usize, seed: u64) -> Result<InstancedScene, SceneError> {
    let fail = |reason: String| SceneError::BadSpec {
        spec: format!("instances of {}", src.name),
        reason,
    };
    if n == 0 {
        return Err(fail("n must be at least 1".into()));
    }
    let (lo, hi) = src.bounds().ok_or_else(|| SceneError::Empty {
        name: src.name.clone(),
    })?;
    let (lo, hi) = (lo.as_dvec3(), hi.as_dvec3());
    let diag = (hi - lo).length();
    if !(diag > 0.0 && diag.is_finite()) {
        return Err(fail(format!(
            "the source's bounding box has diagonal {diag}; cannot normalise"
        )));
    }
    let tris = src.triangles();
    let placed = tris.len() as u64 * n as u64;
    // The flattened scene has three vertices per placed triangle, indexed by u32.
    if 3 * placed > u64::from(u32::MAX) {
        return Err(fail(format!(
            "{placed} placed triangles: at most {} fit the flattened scene's 32-bit indices",
            u32::MAX / 3
        )));
    }
    let normalise =
        DMat4::from_scale(DVec3::splat(1.0 / diag)) * DMat4::from_translation(-0.5 * (lo + hi));
    let mut scales = SplitMix64::new(seed ^ 0xA076_1D64_78BD_642F);
    let instances = copy_placements(n, seed)
        .into_iter()
        .enumerate()
        .map(|(k, (rotation, centre)): (usize, (DMat3, DVec3))| {
            let s = scales.uniform(SCALE_RANGE.0, SCALE_RANGE.1);
            let world =
                DMat4::from_translation(centre) * DMat4::from_mat3(rotation * s) * normalise;
            SceneInstance {
                mesh: 0,
                world: world.as_mat4(),
                node: None,
                first_flat: (k * tris.len()) as u32,
            }
        })
        .collect();
    Ok(InstancedScene {
        name: format!("{}, {n} instances", src.name),
        meshes: vec![SceneMesh {
            name: src.name.clone(),
            tris,
            flat_index: Vec::new(),
        }],
        instances,
    })
}

/// `gen:instances` from its parsed keys (`spec` names errors).
pub(crate) fn from_params(spec: &str, mut p: Params<'_>) -> Result<InstancedScene, SceneError> {
    let src = p
        .raw("src")
        .ok_or_else(|| bad(spec, "gen:instances needs src=SCENE".into()))?;
    let n = p
        .get::<u64>("n", "a positive integer")?
        .ok_or_else(|| bad(spec, "gen:instances needs n=N".into()))?;
    let seed = p.seed()?;
    p.finish("instances", "src, n, seed")?;
    if n == 0 {
        return Err(bad(spec, "n must be at least 1".into()));
    }
    let n = usize::try_from(n).map_err(|_| bad(spec, format!("n={n} is too large")))?;
    // Any error in the source names the source, not this spec.
    let source = crate::load(src)?;
    let mut out = instances(&source, n, seed).map_err(|e| match e {
        SceneError::BadSpec { reason, .. } => bad(spec, reason),
        other => other,
    })?;
    out.name = spec.to_owned();
    Ok(out)
}

/// A scene spec as meshes and instances: a `.gltf` / `.glb` path
/// ([`crate::gltf_instances::load_instanced`]) or `gen:instances:...`; anything else is
/// [`SceneError::BadSpec`].
pub fn load_instanced(spec: &str) -> Result<InstancedScene, SceneError> {
    if let Some(keys) = spec.strip_prefix("gen:instances") {
        let keys = keys.strip_prefix(':').unwrap_or(keys);
        if split_top_level(keys)
            .iter()
            .any(|k| k.matches('(').count() != k.matches(')').count())
        {
            return Err(bad(spec, "unbalanced parentheses".into()));
        }
        return from_params(spec, Params::parse(spec, keys)?);
    }
    let path = Path::new(spec);
    let ext = path
        .extension()
        .map(|e| e.to_string_lossy().to_ascii_lowercase());
    match ext.as_deref() {
        Some("gltf" | "glb") => crate::gltf_instances::load_instanced(path),
        _ => Err(bad(
            spec,
            "scenes as instances are .gltf/.glb files or gen:instances:src=SCENE,n=N".into(),
        )),
    }
}

impl InstancedScene {
    /// The scene as one flat [`Scene`]: instance after instance, each mesh's triangles in
    /// order under its world transform (`Mat4::transform_point3`, the winding flipped under a
    /// mirror as the glTF loader does), three vertices per triangle.
    pub fn flatten(&self) -> Scene {
        let per: Vec<&[[Vec3; 3]]> = self
            .instances
            .iter()
            .map(|i| self.meshes[i.mesh as usize].tris.as_slice())
            .collect();
        let mut offsets = Vec::with_capacity(per.len());
        let mut total = 0usize;
        for t in &per {
            offsets.push(total);
            total += t.len();
        }
        let mut positions = vec![Vec3::ZERO; 3 * total];
        let mut rest: &mut [Vec3] = &mut positions;
        let mut jobs = Vec::with_capacity(per.len());
        for (inst, tris) in self.instances.iter().zip(&per) {
            let (out, tail) = rest.split_at_mut(3 * tris.len());
            rest = tail;
            jobs.push((inst.world, *tris, out));
        }
        jobs.into_par_iter().for_each(|(world, tris, out)| {
            let mirrored = Mat3::from_mat4(world).determinant() < 0.0;
            for (t, o) in tris.iter().zip(out.chunks_exact_mut(3)) {
                let [a, b, c] = t.map(|v| world.transform_point3(v));
                o.copy_from_slice(&if mirrored { [a, c, b] } else { [a, b, c] });
            }
        });
        let indices = (0..total as u32)
            .into_par_iter()
            .map(|k| [3 * k, 3 * k + 1, 3 * k + 2])
            .collect();
        Scene {
            name: self.name.clone(),
            positions,
            indices,
            ..Scene::default()
        }
    }
}

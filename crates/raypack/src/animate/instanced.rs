//! The frame loop of an animated scene whose moving parts are rigid (CesiumMilkTruck's
//! wheels): every placed primitive becomes an instance of its mesh-local triangles
//! ([`AnimInstances`]), built and uploaded once, and each frame sets the instances'
//! transforms ([`AnimatedScene::instance_transforms`]) on an [`InstancedAccel`], which refits
//! or rebuilds the top level alone: the meshes are never touched again. Frames are eye-light
//! renders of the instanced hits (geometric normals), on the GPU's instanced kernel or the
//! CPU's two-level traversal.

use std::time::Instant;

use glam::Vec3;
use raypack_bvh::refit::{UpdateKind, UpdatePolicy};
use raypack_bvh::tlas::{Instance, InstanceHit, Transform3x4};
use raypack_gpu::{GpuContext, InstancedAccel, InstancedDesc};
use raypack_scene::AnimatedScene;

use super::{AnimateOptions, FrameTiming, ms, render_timed};
use crate::Error;
use crate::camera::PinholeCamera;
use crate::output::Image;
use crate::render::BACKGROUND;

/// An animated scene's placed primitives as meshes and instances.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct AnimInstances {
    /// One mesh per glTF (mesh, primitive) that the scene places, in mesh-local space.
    pub meshes: Vec<Vec<[Vec3; 3]>>,
    /// Each mesh's base colour (its primitive's material).
    pub albedo: Vec<Vec3>,
    /// Per instance, copy-major in [`AnimatedScene::instance_transforms`]' order: its mesh.
    pub mesh_of: Vec<u32>,
    /// Per instance: the index in the posed scene ([`AnimatedScene::pose_at`]) of its first
    /// triangle.
    pub first_flat: Vec<u32>,
}

impl AnimInstances {
    /// The instances of `anim`; an error when a placed primitive is skinned or morphed (its
    /// vertices move on their own, which a transform cannot express).
    pub fn new(anim: &AnimatedScene) -> Result<Self, Error> {
        if let Some(i) = anim.instances.iter().find(|i| !i.rigid) {
            return Err(Error::InvalidOption(format!(
                "{}: node {} places a skinned or morphed primitive; only rigid parts animate \
                 as instances",
                anim.name, i.node
            )));
        }
        let mut out = Self::default();
        let mut id = std::collections::HashMap::new();
        let per_copy = anim.triangle_count() / anim.placements.len().max(1);
        for c in 0..anim.placements.len() {
            for inst in &anim.instances {
                let m = *id.entry((inst.mesh, inst.primitive)).or_insert_with(|| {
                    let prim = &anim.meshes[inst.mesh].primitives[inst.primitive];
                    out.meshes.push(
                        prim.triangles
                            .iter()
                            .map(|t| t.map(|v| prim.positions[v as usize]))
                            .collect(),
                    );
                    let albedo = anim
                        .materials
                        .get(prim.material as usize)
                        .map_or(Vec3::splat(crate::render::DEFAULT_ALBEDO), |m| m.base_color);
                    out.albedo.push(albedo);
                    (out.meshes.len() - 1) as u32
                });
                out.mesh_of.push(m);
                out.first_flat
                    .push((c * per_copy + inst.first_triangle) as u32);
            }
        }
        Ok(out)
    }

    /// The instances' object-to-world transforms at time `t` of animation `animation`.
    pub fn transforms(&self, anim: &AnimatedScene, animation: usize, t: f32) -> Vec<Transform3x4> {
        anim.instance_transforms(animation, t)
            .iter()
            .map(Transform3x4::from_mat4)
            .collect()
    }

    /// The posed scene's index of triangle `prim` of instance `instance`.
    pub fn flat_prim(&self, instance: u32, prim: u32) -> u32 {
        self.first_flat[instance as usize] + prim
    }

    /// The two-level accel of the instances at time `t`, on `gpu` when given.
    pub fn accel(
        &self,
        anim: &AnimatedScene,
        animation: usize,
        t: f32,
        desc: &InstancedDesc,
        gpu: Option<&GpuContext>,
    ) -> Result<InstancedAccel, Error> {
        let instances = self
            .transforms(anim, animation, t)
            .into_iter()
            .zip(&self.mesh_of)
            .map(|(transform, &mesh)| Instance { transform, mesh })
            .collect();
        let meshes = self.meshes.clone();
        Ok(match gpu {
            Some(ctx) => InstancedAccel::new(ctx, meshes, instances, desc)?,
            None => InstancedAccel::new_cpu(meshes, instances, desc)?,
        })
    }
}

/// [`crate::animate::animate`] for a scene of rigid parts, through top-level updates only:
/// the meshes are built and uploaded before frame 0, and each frame poses the instances'
/// transforms (`sample_ms`), refits or rebuilds the top level by `opts.policy` (auto: rebuild
/// when the refitted top level's SAH cost exceeds (1 + threshold) × its cost at the last
/// rebuild) and uploads it (`update_bvh_ms`, the upload's staging included; `upload_ms` 0),
/// then renders eye-light shading of the primary hits (`trace_shade_ms`). `async_rebuild`
/// and `rebuild_every` do not apply (each frame's transforms are absolute).
pub fn animate_instanced(
    anim: &AnimatedScene,
    opts: &AnimateOptions,
    gpu: Option<&GpuContext>,
    mut sink: impl FnMut(usize, &Image) -> Result<(), Error>,
) -> Result<Vec<FrameTiming>, Error> {
    opts.check_for(anim)?;
    let inst = AnimInstances::new(anim)?;
    let desc = InstancedDesc {
        build: opts.build.clone(),
        options: opts.render.trace,
        ..InstancedDesc::default()
    };
    let gpu = gpu.filter(|_| opts.render_frames);
    let mut accel = inst.accel(anim, opts.animation, 0.0, &desc, gpu)?;
    // The camera is framed once, on frame 0's pose.
    let mut scene = anim.scene();
    anim.pose_at(opts.animation, 0.0, &mut scene);
    let cam = PinholeCamera::for_scene(&scene, &opts.render.camera);
    let (w, h) = (opts.render.width, opts.render.height);
    let rays = cam.rays(w, h);
    let mut rebuilt_cost = accel.bvh().top.sah_cost_default();

    let mut out = Vec::new();
    for i in opts.frames_to_render() {
        let t = i as f32 / opts.fps;
        let t0 = Instant::now();
        let transforms = inst.transforms(anim, opts.animation, t);
        let sample_ms = ms(t0);

        let t0 = Instant::now();
        let rebuild = opts.policy == UpdatePolicy::Rebuild;
        accel.set_transforms(&transforms, rebuild)?;
        let mut kind = if rebuild {
            UpdateKind::Rebuilt
        } else {
            UpdateKind::Refit
        };
        if let UpdatePolicy::Auto { threshold } = opts.policy
            && accel.bvh().top.sah_cost_default() > (1.0 + threshold) * rebuilt_cost
        {
            accel.set_transforms(&transforms, true)?;
            kind = UpdateKind::Rebuilt;
        }
        let sah_cost = accel.bvh().top.sah_cost_default();
        if kind == UpdateKind::Rebuilt {
            rebuilt_cost = sah_cost;
        }
        let update_bvh_ms = ms(t0);

        let (trace_shade_ms, write_ms) = render_timed(opts, i, &mut sink, || {
            let hits = accel.intersect(&rays)?;
            Ok(Some(eye_light(&inst, &accel, &rays, &hits, w, h)))
        })?;
        out.push(FrameTiming {
            frame: i,
            time_s: t,
            sample_ms,
            update_bvh_ms,
            upload_ms: 0.0,
            trace_shade_ms,
            write_ms,
            kind,
            sah_cost,
            gpu_recreated: false,
        });
    }
    Ok(out)
}

/// Eye-light shading (`albedo × |n · d|`, the geometric normal in world space) of `hits`.
fn eye_light(
    inst: &AnimInstances,
    accel: &InstancedAccel,
    rays: &[raypack_bvh::Ray],
    hits: &[InstanceHit],
    w: u32,
    h: u32,
) -> Image {
    let mut image = Image::new(w, h);
    let bvh = accel.bvh();
    for (k, (r, hit)) in rays.iter().zip(hits).enumerate() {
        if !hit.is_hit() {
            image.color[k] = BACKGROUND;
            continue;
        }
        let i = hit.instance as usize;
        let mesh = inst.mesh_of[i] as usize;
        let m = &bvh.instances()[i].transform;
        let [a, b, c] = bvh.meshes[mesh].tris[hit.hit.prim as usize].map(|v| m.transform_point(v));
        let d = r.d().normalize_or_zero();
        let mut n = (b - a).cross(c - a).normalize_or_zero();
        if n.dot(d) > 0.0 {
            n = -n;
        }
        image.color[k] = (inst.albedo[mesh] * n.dot(-d).abs()).to_array();
        image.depth[k] = hit.hit.t;
        image.normal[k] = n.to_array();
    }
    image
}

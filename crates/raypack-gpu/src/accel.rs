//! One object per acceleration structure, after Embree's scenes and Warp's `wp.Mesh`: built in
//! one call from triangles, refitted or rebuilt in place in each layout, queried through one
//! API with one result type on the CPU and the GPU, and traversed from the caller's own WGSL
//! (`accel_module.rs`).
//!
//! Buffer layouts of the `*_into` calls, shared with `shaders/types.wgsl`:
//! - rays: [`Ray`] (`repr(C)`, 32 bytes): `origin: [f32; 3]`, `tmin: f32`, `dir: [f32; 3]`,
//!   `tmax: f32`; a hit needs `tmin < t < tmax`;
//! - hits: [`Hit`] (`repr(C)`, 16 bytes): `t: f32`, `prim: u32` (the triangle's index in the
//!   geometry given, [`INVALID_PRIM`](raypack_bvh::INVALID_PRIM) for a miss, whose `t` is
//!   `+inf`), `u: f32`, `v: f32` (barycentrics of vertices 1 and 2);
//! - occlusion: a bitset of `u32` words, bit `i % 32` of word `i / 32` set when ray `i` is
//!   occluded ([`occlusion_words`]).

use glam::Vec3;
use raypack_bvh::build::{BuildConfig, build_triangles};
use raypack_bvh::traverse::{self, AnyHit, TraceOptions, intersect_cwbvh_per_ray};
use raypack_bvh::{Bvh, CwBvh, Hit, INVALID_PRIM, Ray, WideBvh};

use crate::{
    GpuContext, GpuError, GpuScene, Kernel, Result, SceneOptions, SceneSource, SceneUpdate,
    TraceConfig, TraceParams, Tracer,
};

/// The triangles an [`Accel`] is built over.
#[derive(Clone, Copy, Debug)]
pub enum Geometry<'a> {
    /// Three vertices a triangle; triangle `i` is primitive `i` of the hits.
    Triangles(&'a [[[f32; 3]; 3]]),
    /// Shared positions and three indices into them a triangle.
    Indexed {
        positions: &'a [[f32; 3]],
        indices: &'a [[u32; 3]],
    },
}

/// How an [`Accel`] lays out its tree and triangles on the GPU; the kernel follows from it.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub enum Layout {
    /// A binary tree and 48-byte triangles (three padded vertices): the fastest
    /// ([`Kernel::Single`]).
    #[default]
    Triangles,
    /// A binary tree, shared positions and 16-byte index records: about 50–60 bytes a
    /// triangle instead of ~82, the same hits, slower by a dependent load
    /// (benches/NOTES.md).
    Indexed,
    /// A 4-wide tree collapsed from the binary one, 48-byte triangles ([`Kernel::Wide`]).
    Wide,
    /// A compressed 8-wide BVH (80-byte nodes, 8-bit child boxes; Ylitie et al. 2017)
    /// collapsed from the binary one, 48-byte triangles in its order ([`Kernel::Cwbvh`]): the
    /// fewest node bytes per incoherent ray (benches/NOTES.md).
    Cwbvh,
    /// [`Layout::Cwbvh`] over shared positions and 16-byte index records: ~30 GPU bytes a
    /// triangle, the smallest layout.
    CwbvhIndexed,
}

impl Layout {
    /// The kernel that traces this layout: [`Kernel::Wide`] for [`Layout::Wide`],
    /// [`Kernel::Cwbvh`] for the compressed ones, else [`Kernel::Single`]. A [`Tracer`] of
    /// another kernel refuses the scene with an error that names both.
    pub fn kernel(self) -> Kernel {
        match self {
            Self::Wide => Kernel::Wide,
            Self::Cwbvh | Self::CwbvhIndexed => Kernel::Cwbvh,
            Self::Triangles | Self::Indexed => Kernel::Single,
        }
    }
}

/// How an [`Accel`] is built and traced.
#[derive(Clone, Debug, Default)]
pub struct AccelDesc {
    /// Build quality (Embree's `RTC_BUILD_QUALITY_*`): [`BuildConfig::fast`], `balanced`
    /// (the default) or `quality`.
    pub build: BuildConfig,
    pub layout: Layout,
    /// Triangle test and slab precision, the same on the CPU and the GPU.
    pub options: TraceOptions,
    /// Upload options (binding chunk size; the structure check).
    pub scene: SceneOptions,
}

/// Where an [`Accel`]'s queries run.
#[derive(Debug)]
enum Backend {
    Cpu,
    Gpu(Box<GpuPart>),
}

#[derive(Debug)]
pub(crate) struct GpuPart {
    pub(crate) ctx: GpuContext,
    pub(crate) scene: GpuScene,
    pub(crate) tracer: Tracer,
    /// [`TraceParams`] of the user module ([`Accel::wgsl_module`]).
    pub(crate) params: wgpu::Buffer,
    /// Work was recorded whose status nobody has read yet ([`Accel::finish`]).
    pub(crate) pending: std::sync::atomic::AtomicBool,
}

/// An acceleration structure over one triangle mesh, on the CPU or on a GPU device.
///
/// Errors of the GPU kernels (an iteration cap or stack overflow: a corrupt tree) land in a
/// status buffer. The blocking queries ([`intersect`](Self::intersect),
/// [`occluded`](Self::occluded)) read it and return the error. Work recorded on the caller's
/// encoder ([`intersect_into`](Self::intersect_into), [`occluded_into`](Self::occluded_into),
/// a user kernel with [`bind_group`](Self::bind_group)) is checked by [`finish`](Self::finish)
/// after the caller submitted it; a status left unread is read by the next blocking query, and
/// by `drop`, which logs the error: it is never silently lost.
#[derive(Debug)]
pub struct Accel {
    desc: AccelDesc,
    /// Original-order triangles (what the CPU traverses and the builder reads).
    tris: Vec<[Vec3; 3]>,
    /// The indexed geometry's indices and the vertex count, for refits.
    indices: Option<Vec<[u32; 3]>>,
    positions: Vec<[f32; 3]>,
    bvh: Bvh,
    /// The compressed layouts' tree, collapsed from `bvh` at every build and refitted in place
    /// with it; the CPU queries traverse it too, so that they equal the GPU's.
    cw: Option<CwBvh>,
    backend: Backend,
}

impl Accel {
    /// Builds the tree over `geometry` and uploads it to `ctx`'s device in `desc.layout`.
    pub fn new(ctx: &GpuContext, geometry: Geometry<'_>, desc: &AccelDesc) -> Result<Self> {
        let mut a = Self::build_cpu(geometry, desc)?;
        a.backend = Backend::Gpu(Box::new(a.upload(ctx)?));
        Ok(a)
    }

    /// Builds the tree over `geometry` for CPU queries (`raypack_bvh::traverse`, on rayon).
    pub fn new_cpu(geometry: Geometry<'_>, desc: &AccelDesc) -> Result<Self> {
        Self::build_cpu(geometry, desc)
    }

    /// An accel over a tree built elsewhere: `bvh` must be a tree over `geometry`'s triangles
    /// in their order (it is checked before upload unless
    /// [`SceneOptions::skip_structure_check`]). `desc.build` is used by [`Self::rebuild`].
    pub fn with_bvh(
        ctx: Option<&GpuContext>,
        geometry: Geometry<'_>,
        bvh: Bvh,
        desc: &AccelDesc,
    ) -> Result<Self> {
        let (tris, indices, positions) = flatten(geometry)?;
        let mut a = Self {
            cw: collapse(desc.layout, &bvh, &tris),
            desc: desc.clone(),
            tris,
            indices,
            positions,
            bvh,
            backend: Backend::Cpu,
        };
        if let Some(ctx) = ctx {
            a.backend = Backend::Gpu(Box::new(a.upload(ctx)?));
        }
        Ok(a)
    }

    fn build_cpu(geometry: Geometry<'_>, desc: &AccelDesc) -> Result<Self> {
        let (tris, indices, positions) = flatten(geometry)?;
        let bvh = build_triangles(&tris, &desc.build);
        Ok(Self {
            cw: collapse(desc.layout, &bvh, &tris),
            desc: desc.clone(),
            tris,
            indices,
            positions,
            bvh,
            backend: Backend::Cpu,
        })
    }

    fn upload(&self, ctx: &GpuContext) -> Result<GpuPart> {
        let scene = with_source(
            self.desc.layout,
            &self.bvh,
            self.cw.as_ref(),
            &self.tris,
            self.indices.as_deref(),
            &self.positions,
            |source| GpuScene::upload(ctx, source, &self.desc.scene),
        )?;
        let tracer = Tracer::new(ctx, self.trace_config())?;
        let params = ctx.scoped("accel parameters", || {
            ctx.device.create_buffer(&wgpu::BufferDescriptor {
                label: Some("raypack accel parameters"),
                size: size_of::<TraceParams>() as u64,
                usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
                mapped_at_creation: false,
            })
        })?;
        let part = GpuPart {
            ctx: ctx.clone(),
            scene,
            tracer,
            params,
            pending: false.into(),
        };
        part.write_params();
        Ok(part)
    }

    /// The configuration of the kernel the layout takes.
    pub fn trace_config(&self) -> TraceConfig {
        TraceConfig {
            kernel: self.desc.layout.kernel(),
            options: self.desc.options,
            ..TraceConfig::default()
        }
    }

    /// Moves the vertices to `positions` and refits the tree (same topology, new boxes):
    /// `positions` has the layout of the geometry given, the indexed geometry's positions or,
    /// for flat triangles, their vertices three a triangle (vertex `k` of triangle `i` at
    /// `3 i + k`). The same handle stays valid in every layout; a user module stays current
    /// unless the upload had to grow its buffers ([`AccelModule::is_current`](crate::AccelModule::is_current)).
    pub fn refit(&mut self, positions: &[[f32; 3]]) -> Result<SceneUpdate> {
        self.set_positions(positions)?;
        self.bvh.refit_par(&self.tris);
        // The compressed tree keeps its topology too: requantised in place, not collapsed again.
        if let Some(cw) = &mut self.cw {
            cw.refit(&self.tris);
        }
        self.sync()
    }

    /// Builds the tree afresh over the current positions with `desc.build` (after large
    /// motion, when a refit's boxes have grown loose). A deeper tree may need a larger stack:
    /// regenerate the user module then ([`AccelModule::is_current`](crate::AccelModule::is_current)).
    pub fn rebuild(&mut self) -> Result<SceneUpdate> {
        self.bvh = build_triangles(&self.tris, &self.desc.build);
        self.cw = collapse(self.desc.layout, &self.bvh, &self.tris);
        self.sync()
    }

    fn set_positions(&mut self, positions: &[[f32; 3]]) -> Result<()> {
        if positions.len() != self.positions.len() {
            return Err(GpuError::InvalidConfig {
                reason: format!(
                    "refit with {} positions; the accel has {}",
                    positions.len(),
                    self.positions.len()
                ),
            });
        }
        let v = |p: [f32; 3]| Vec3::from_array(p);
        match &self.indices {
            Some(idx) => {
                for (t, i) in self.tris.iter_mut().zip(idx) {
                    *t = i.map(|k| v(positions[k as usize]));
                }
            }
            None => {
                for (t, p) in self.tris.iter_mut().zip(positions.chunks_exact(3)) {
                    *t = [v(p[0]), v(p[1]), v(p[2])];
                }
            }
        }
        self.positions.copy_from_slice(positions);
        Ok(())
    }

    /// Uploads the current tree and positions.
    fn sync(&mut self) -> Result<SceneUpdate> {
        let Backend::Gpu(g) = &mut self.backend else {
            return Ok(SceneUpdate::InPlace);
        };
        let kind = with_source(
            self.desc.layout,
            &self.bvh,
            self.cw.as_ref(),
            &self.tris,
            self.indices.as_deref(),
            &self.positions,
            |source| g.scene.update_from(&g.ctx, source),
        )?;
        g.write_params();
        Ok(kind)
    }

    /// Closest hit of every ray; hit `i` is for `rays[i]`.
    pub fn intersect(&self, rays: &[Ray]) -> Result<Vec<Hit>> {
        match &self.backend {
            Backend::Cpu => Ok(match &self.cw {
                Some(cw) => {
                    intersect_cwbvh_per_ray(cw, &self.tris, rays, &self.desc.options, false).0
                }
                None => traverse::intersect(&self.bvh, &self.tris, rays, &self.desc.options),
            }),
            Backend::Gpu(g) => {
                g.take_pending();
                g.tracer.intersect(&g.scene, rays)
            }
        }
    }

    /// Whether anything lies on each ray in `(tmin, tmax)` (shadow and visibility rays).
    pub fn occluded(&self, rays: &[Ray]) -> Result<Vec<bool>> {
        match &self.backend {
            Backend::Cpu => Ok(match &self.cw {
                Some(cw) => intersect_cwbvh_per_ray(cw, &self.tris, rays, &self.desc.options, true)
                    .0
                    .iter()
                    .map(|h| h.prim != INVALID_PRIM)
                    .collect(),
                None => {
                    traverse::intersect(&self.bvh, &self.tris, rays, &AnyHit(self.desc.options))
                }
            }),
            Backend::Gpu(g) => {
                g.take_pending();
                let words = g.tracer.occluded(&g.scene, rays)?;
                Ok(occlusion_bools(&words, rays.len()))
            }
        }
    }

    /// Records closest-hit traversal of `count` rays from the caller's `rays` buffer
    /// (`STORAGE`, [`Ray`]s) into `hits` (`STORAGE`, [`Hit`]s) on `encoder`. Nothing is read
    /// back: call [`finish`](Self::finish) after submitting to learn of kernel errors.
    pub fn intersect_into(
        &self,
        rays: &wgpu::Buffer,
        hits: &wgpu::Buffer,
        count: u32,
        encoder: &mut wgpu::CommandEncoder,
    ) -> Result<()> {
        self.record("intersect_into", |g| {
            g.tracer
                .intersect_buffers(&g.scene, rays, hits, count, encoder)
        })
    }

    /// Records any-hit traversal of `count` rays into the bitset `bits` (`STORAGE |
    /// COPY_DST`, [`occlusion_words`]`(count)` words, cleared first on the same encoder).
    /// Call [`finish`](Self::finish) after submitting.
    pub fn occluded_into(
        &self,
        rays: &wgpu::Buffer,
        bits: &wgpu::Buffer,
        count: u32,
        encoder: &mut wgpu::CommandEncoder,
    ) -> Result<()> {
        self.record("occluded_into", |g| {
            g.tracer
                .occluded_buffers(&g.scene, rays, bits, count, encoder)
        })
    }

    /// Records work on the caller's encoder and marks the status unread, so that
    /// [`finish`](Self::finish), the next blocking query or `drop` reads it.
    fn record(&self, what: &str, work: impl FnOnce(&GpuPart) -> Result<()>) -> Result<()> {
        let g = self.gpu(what)?;
        work(g)?;
        g.mark_pending();
        Ok(())
    }

    /// Waits for the submitted work and reads the kernels' status: an error if any traversal
    /// since the last check (through `*_into` or a user kernel) hit its iteration cap or
    /// overflowed its stack, in which case its results are invalid. Clears the status. On the
    /// CPU, always `Ok`.
    pub fn finish(&self) -> Result<()> {
        match &self.backend {
            Backend::Cpu => Ok(()),
            Backend::Gpu(g) => {
                g.take_pending();
                g.tracer.check_status(&g.scene).map(|_| ())
            }
        }
    }

    pub(crate) fn gpu(&self, what: &str) -> Result<&GpuPart> {
        match &self.backend {
            Backend::Gpu(g) => Ok(g),
            Backend::Cpu => Err(GpuError::InvalidConfig {
                reason: format!("{what} needs an accel on a GPU device (Accel::new)"),
            }),
        }
    }

    /// The binary tree (the wide and compressed layouts' are collapsed from it).
    pub fn bvh(&self) -> &Bvh {
        &self.bvh
    }

    /// The compressed tree of [`Layout::Cwbvh`] and [`Layout::CwbvhIndexed`]; `None` in the
    /// other layouts.
    pub fn cwbvh(&self) -> Option<&CwBvh> {
        self.cw.as_ref()
    }

    pub fn layout(&self) -> Layout {
        self.desc.layout
    }

    pub fn triangle_count(&self) -> usize {
        self.tris.len()
    }

    /// The uploaded scene, for [`Tracer`]'s other kernels; `None` on the CPU.
    pub fn gpu_scene(&self) -> Option<&GpuScene> {
        match &self.backend {
            Backend::Gpu(g) => Some(&g.scene),
            Backend::Cpu => None,
        }
    }
}

impl Drop for Accel {
    fn drop(&mut self) {
        if let Backend::Gpu(g) = &self.backend
            && g.take_pending()
            && let Err(e) = g.tracer.check_status(&g.scene)
        {
            log::error!("an accel dropped with an unchecked kernel error: {e}");
        }
    }
}

impl GpuPart {
    pub(crate) fn mark_pending(&self) {
        self.pending
            .store(true, std::sync::atomic::Ordering::Relaxed);
    }

    /// Clears the pending flag; true when it was set.
    fn take_pending(&self) -> bool {
        self.pending
            .swap(false, std::sync::atomic::Ordering::Relaxed)
    }

    fn write_params(&self) {
        let p = TraceParams::for_scene(&self.scene, 0);
        self.ctx
            .queue
            .write_buffer(&self.params, 0, bytemuck::bytes_of(&p));
    }
}

/// `u32` words of the occlusion bitset of `count` rays.
pub fn occlusion_words(count: u32) -> u32 {
    count.div_ceil(32)
}

/// The first `count` bits of an occlusion bitset, one `bool` a ray.
pub(crate) fn occlusion_bools(words: &[u32], count: usize) -> Vec<bool> {
    (0..count)
        .map(|i| (words[i / 32] >> (i % 32)) & 1 == 1)
        .collect()
}

/// Calls `f` with the [`SceneSource`] of `layout` over `bvh` and the original-order `tris`
/// (`indices` into `positions` for the indexed layout; a flat geometry's vertices, three a
/// triangle, when `None`).
fn with_source<R>(
    layout: Layout,
    bvh: &Bvh,
    cw: Option<&CwBvh>,
    tris: &[[Vec3; 3]],
    indices: Option<&[[u32; 3]]>,
    positions: &[[f32; 3]],
    f: impl FnOnce(SceneSource<'_>) -> R,
) -> R {
    match layout {
        Layout::Triangles => f(SceneSource::Triangles {
            bvh,
            tris: &bvh.gpu_triangles(tris),
        }),
        Layout::Indexed => {
            let flat = flat_indices(indices, tris.len());
            f(SceneSource::Indexed {
                bvh,
                positions,
                indices: flat.as_deref().or(indices).unwrap_or_default(),
            })
        }
        Layout::Wide => f(SceneSource::Wide {
            wide: &WideBvh::from_binary(bvh),
            tris: &bvh.gpu_triangles(tris),
        }),
        Layout::Cwbvh | Layout::CwbvhIndexed => {
            let cw = cw.expect("a compressed layout's accel keeps its CWBVH");
            match layout {
                Layout::Cwbvh => f(SceneSource::Cwbvh {
                    cw,
                    tris: &cw.gpu_triangles(tris),
                }),
                _ => {
                    let flat = flat_indices(indices, tris.len());
                    f(SceneSource::CwbvhIndexed {
                        cw,
                        positions,
                        indices: flat.as_deref().or(indices).unwrap_or_default(),
                    })
                }
            }
        }
    }
}

/// The compressed tree of `layout`, collapsed from `bvh` over the original-order `tris`.
fn collapse(layout: Layout, bvh: &Bvh, tris: &[[Vec3; 3]]) -> Option<CwBvh> {
    matches!(layout, Layout::Cwbvh | Layout::CwbvhIndexed).then(|| CwBvh::from_binary(bvh, tris))
}

/// A flat geometry's indices (`3 t + k` for vertex `k` of triangle `t`) when `indices` is
/// `None`.
fn flat_indices(indices: Option<&[[u32; 3]]>, n: usize) -> Option<Vec<[u32; 3]>> {
    indices.is_none().then(|| {
        (0..n as u32)
            .map(|t| [3 * t, 3 * t + 1, 3 * t + 2])
            .collect()
    })
}

type Flat = (Vec<[Vec3; 3]>, Option<Vec<[u32; 3]>>, Vec<[f32; 3]>);

/// Original-order triangles, the indices (indexed geometry) and the positions a refit takes.
fn flatten(geometry: Geometry<'_>) -> Result<Flat> {
    let v = |p: [f32; 3]| Vec3::from_array(p);
    match geometry {
        Geometry::Triangles(t) => Ok((
            t.iter().map(|t| t.map(v)).collect(),
            None,
            t.iter().flatten().copied().collect(),
        )),
        Geometry::Indexed { positions, indices } => {
            let n = positions.len();
            let mut tris = Vec::with_capacity(indices.len());
            for (k, t) in indices.iter().enumerate() {
                if t.iter().any(|&i| i as usize >= n) {
                    return Err(GpuError::InvalidConfig {
                        reason: format!("triangle {k} indexes a vertex beyond the {n} given"),
                    });
                }
                tris.push(t.map(|i| v(positions[i as usize])));
            }
            Ok((tris, Some(indices.to_vec()), positions.to_vec()))
        }
    }
}

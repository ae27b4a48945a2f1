//! What raypack needs of a device it did not open: the limits every kernel needs (a device
//! below one is refused, naming it), and the optional features it uses when present and does
//! without otherwise.

use crate::compose::VERTEX_BINDING;
use crate::{GpuError, Result};

/// Binding numbers the kernels and the user module declare in one group go up to this (the
/// user module's parameters and status follow the shared vertices).
pub(crate) const MAX_BINDING: u32 = VERTEX_BINDING + 2;

/// One limit raypack needs, and what it is needed for.
#[derive(Clone, Copy, Debug)]
pub struct RequiredLimit {
    /// The `wgpu::Limits` field.
    pub name: &'static str,
    /// Its smallest value raypack works with.
    pub min: u64,
    pub needed_for: &'static str,
    get: fn(&wgpu::Limits) -> u64,
}

impl RequiredLimit {
    /// The value `limits` has for this limit.
    pub fn value(&self, limits: &wgpu::Limits) -> u64 {
        (self.get)(limits)
    }
}

/// A [`RequiredLimit`] on the `wgpu::Limits` field `$field`, so its name and its value
/// cannot disagree.
macro_rules! limit {
    ($field:ident, $min:expr, $needed_for:expr) => {
        RequiredLimit {
            name: stringify!($field),
            min: $min,
            needed_for: $needed_for,
            get: |l| u64::from(l.$field),
        }
    };
}

/// An [`OPTIONAL_FEATURES`] entry: the name of `wgpu::Features::$flag`, the flag, and what
/// raypack does without it.
macro_rules! feature {
    ($flag:ident, $without:expr) => {
        (stringify!($flag), wgpu::Features::$flag, $without)
    };
}

/// Every limit raypack checks on a device, with its minimum. Larger scenes need more (bigger
/// bindings, more of them); those are checked when a scene is uploaded
/// ([`GpuError::SceneTooLarge`]).
pub const REQUIRED_LIMITS: [RequiredLimit; 6] = [
    limit!(max_bind_groups, 2, "the dispatch group and the scene group"),
    // Rays, hits, bits, status; nodes, triangles, shared vertices.
    limit!(
        max_storage_buffers_per_shader_stage,
        7,
        "the traversal kernels' storage bindings (one chunk per scene array)"
    ),
    limit!(
        max_uniform_buffers_per_shader_stage,
        2,
        "the dispatch parameters and the camera"
    ),
    limit!(
        max_bindings_per_bind_group,
        MAX_BINDING as u64 + 1,
        "the scene group's binding numbers"
    ),
    limit!(
        max_compute_invocations_per_workgroup,
        64,
        "the default workgroup of 64 rays"
    ),
    limit!(
        max_compute_workgroup_size_x,
        64,
        "the default workgroup of 64 rays"
    ),
];

/// Features raypack needs: none (every kernel but the subgroup ones runs on plain WGSL).
pub const REQUIRED_FEATURES: wgpu::Features = wgpu::Features::empty();

/// Features raypack uses when the device has them, each with what it does without.
pub const OPTIONAL_FEATURES: [(&str, wgpu::Features, &str); 6] = [
    feature!(
        SUBGROUP,
        "the subgroup kernels are refused; the default kernel does not need it"
    ),
    feature!(SUBGROUP_BARRIER, "none of the default kernels needs it"),
    feature!(
        TIMESTAMP_QUERY,
        "timed runs measure wall-clock time around queue submissions"
    ),
    feature!(
        TIMESTAMP_QUERY_INSIDE_ENCODERS,
        "timed runs measure whole passes"
    ),
    feature!(SHADER_F16, "no kernel needs it"),
    feature!(
        PASSTHROUGH_SHADERS,
        "kernels compile through wgpu's WGSL path with a zero-filled stack (a few % slower, \
         identical hits)"
    ),
];

/// What to ask of an adapter for a device raypack can use: pass [`Self::descriptor`] to
/// `Adapter::request_device`, adding the caller's own features and limits where it needs
/// more (a window's surface needs nothing extra).
///
/// ```no_run
/// # async fn open(adapter: wgpu::Adapter) -> Result<(), raypack_gpu::GpuError> {
/// let req = raypack_gpu::DeviceRequirements::for_adapter(&adapter)?;
/// let (device, queue) = adapter
///     .request_device(&req.descriptor(Some("my app")))
///     .await
///     .expect("device");
/// let ctx = raypack_gpu::GpuContext::from_device(&device, &queue)?;
/// # Ok(()) }
/// ```
#[derive(Clone, Debug)]
pub struct DeviceRequirements {
    /// [`REQUIRED_FEATURES`] plus the [`OPTIONAL_FEATURES`] the adapter has.
    pub features: wgpu::Features,
    /// The adapter's own limits (not wgpu's 128 MiB defaults: scenes are split into
    /// bindings of at most `max_storage_buffer_binding_size`).
    pub limits: wgpu::Limits,
}

impl DeviceRequirements {
    /// The features and limits to request from `adapter`; an error naming the first required
    /// limit the adapter falls short of.
    pub fn for_adapter(adapter: &wgpu::Adapter) -> Result<Self> {
        let limits = adapter.limits();
        let name = adapter.get_info().name;
        check_limits(&name, &limits)?;
        check_features(&name, adapter.features())?;
        let mut features = REQUIRED_FEATURES;
        for (_, f, _) in OPTIONAL_FEATURES {
            if adapter.features().contains(f) {
                features |= f;
            }
        }
        Ok(Self { features, limits })
    }

    /// A device descriptor asking for exactly these features and limits.
    pub fn descriptor<'a>(&self, label: Option<&'a str>) -> wgpu::DeviceDescriptor<'a> {
        wgpu::DeviceDescriptor {
            label,
            required_features: self.features,
            required_limits: self.limits.clone(),
            experimental_features: wgpu::ExperimentalFeatures::disabled(),
            memory_hints: wgpu::MemoryHints::Performance,
            trace: wgpu::Trace::Off,
        }
    }
}

/// An error naming the first of [`REQUIRED_LIMITS`] that `limits` falls short of.
pub(crate) fn check_limits(adapter: &str, limits: &wgpu::Limits) -> Result<()> {
    for l in REQUIRED_LIMITS {
        let have = l.value(limits);
        if have < l.min {
            return Err(GpuError::InsufficientLimit {
                adapter: adapter.to_string(),
                limit: l.name,
                have,
                need: l.min,
                needed_for: l.needed_for,
            });
        }
    }
    Ok(())
}

/// An error naming the first of [`REQUIRED_FEATURES`] that `features` lacks.
pub(crate) fn check_features(adapter: &str, features: wgpu::Features) -> Result<()> {
    let missing = REQUIRED_FEATURES - features;
    if let Some(f) = missing.iter().next() {
        return Err(GpuError::MissingFeature {
            adapter: adapter.to_string(),
            feature: feature_name(f),
            needed_for: "raypack's kernels",
        });
    }
    Ok(())
}

/// The name of one of raypack's features.
fn feature_name(f: wgpu::Features) -> &'static str {
    OPTIONAL_FEATURES
        .iter()
        .find(|(_, x, _)| *x == f)
        .map_or("a required feature", |(n, _, _)| n)
}

/// Logs, once per context, each optional feature the device lacks and what raypack does
/// instead.
pub(crate) fn log_fallbacks(adapter: &str, features: wgpu::Features) {
    for (name, f, instead) in OPTIONAL_FEATURES {
        if !features.contains(f) {
            log::info!("'{adapter}' has no {name}: {instead}");
        }
    }
}

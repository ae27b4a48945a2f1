//! The measured configurations: the defaults, one knob at a time, the named combinations.

use raypack_bvh::build::{BuildConfig, Strategy};
use raypack_bvh::traverse::{TraceOptions, TriangleTest};
use raypack_gpu::{GpuContext, Kernel, TraceConfig};

use super::{Backend, Measure, TradeoffOptions, Variant};

/// The precision modes by name, as `--precision` maps them.
pub fn precision_modes() -> [(&'static str, TraceOptions); 3] {
    [
        ("standard", TraceOptions::default()),
        (
            "watertight",
            TraceOptions {
                test: TriangleTest::Watertight,
                conservative_slabs: false,
            },
        ),
        ("robust", TraceOptions::robust()),
    ]
}

/// The GPU kernels that exist (and this device runs), with their usual configuration.
pub fn kernels(ctx: Option<&GpuContext>) -> Vec<(&'static str, TraceConfig)> {
    let Some(ctx) = ctx else {
        return vec![("single", TraceConfig::default())];
    };
    let mut v = vec![
        ("plain", TraceConfig::for_kernel(Kernel::Plain, ctx)),
        ("single", TraceConfig::for_kernel(Kernel::Single, ctx)),
        ("packet", TraceConfig::for_kernel(Kernel::Packet, ctx)),
    ];
    if ctx.has_subgroups() {
        v.push(("subgroup", TraceConfig::for_kernel(Kernel::Subgroup, ctx)));
    }
    v
}

/// The variants: defaults, then one knob at a time, then the named combinations.
pub fn variants(backend: Backend<'_>, opts: &TradeoffOptions) -> Vec<Variant> {
    let gpu = matches!(backend, Backend::Gpu(_));
    let ctx = match backend {
        Backend::Gpu(c) => Some(c),
        Backend::Cpu => None,
    };
    let base_build = BuildConfig::balanced();
    let base_trace = TraceConfig::default();
    let v = |knob, value: String, build: BuildConfig, trace: TraceConfig| Variant {
        knob,
        value,
        build,
        trace,
        applies: true,
        measure: Measure::Hits,
        note: String::new(),
    };
    let mut out = vec![v(
        "default",
        format!(
            "{}, leaf {}, standard, single, bounds checks on",
            base_build.strategy, base_build.max_leaf_size
        ),
        base_build.clone(),
        base_trace,
    )];
    for s in Strategy::ALL {
        out.push(v(
            "builder",
            s.name().into(),
            base_build.clone().with_strategy(s),
            base_trace,
        ));
    }
    for bins in [4, 8, 16, 32, 64] {
        let mut row = v(
            "bins",
            bins.to_string(),
            base_build
                .clone()
                .with_strategy(Strategy::Binned3d)
                .with_bins(bins),
            base_trace,
        );
        row.note = "plain binned_3d (fixed bin count)".into();
        out.push(row);
    }
    for leaf in [1, 2, 4, 8, 16] {
        let mut b = base_build.clone();
        b.max_leaf_size = leaf;
        out.push(v("max leaf size", leaf.to_string(), b, base_trace));
    }
    for (name, o) in precision_modes() {
        out.push(v(
            "precision",
            name.into(),
            base_build.clone(),
            base_trace.with_options(o),
        ));
    }
    for (name, k) in kernels(ctx) {
        let mut row = v("kernel", name.into(), base_build.clone(), k);
        if !gpu {
            row.applies = false;
            row.value = "cpu reference".into();
            row.note = "GPU kernels need an adapter; the CPU has one traversal".into();
        }
        out.push(row);
    }
    let mut node = v(
        "node precision",
        "f32".into(),
        base_build.clone(),
        base_trace,
    );
    node.note = "only f32 child bounds exist (no quantised/f16 layout yet)".into();
    out.push(node);
    for on in [true, false] {
        let mut row = v(
            "bounds checks",
            if on { "on" } else { "off" }.into(),
            base_build.clone(),
            TraceConfig {
                bounds_checks: on,
                ..base_trace
            },
        );
        if !gpu {
            row.applies = false;
            row.note = "a wgpu shader setting; no effect on the CPU".into();
        }
        out.push(row);
    }
    for &spp in &opts.spp {
        let mut row = v("ao spp", spp.to_string(), base_build.clone(), base_trace);
        row.measure = Measure::AoSpp(spp);
        row.note = format!("vs {} spp", opts.reference_spp);
        out.push(row);
    }
    let mut fastest = base_build.clone().with_strategy(Strategy::Binned1d);
    fastest.max_leaf_size = 8;
    let mut row = v(
        "combination",
        "fastest".into(),
        fastest,
        TraceConfig {
            bounds_checks: false,
            ..base_trace
        },
    );
    row.note = "binned_1d + standard + leaf 8 + bounds checks off".into();
    out.push(row);
    let mut row = v(
        "combination",
        "most accurate".into(),
        BuildConfig::quality(),
        base_trace.with_options(TraceOptions::robust()),
    );
    row.note = "sweep_sah + robust".into();
    out.push(row);
    out.push(v("combination", "default".into(), base_build, base_trace));
    out
}

//! `raypack`: render, build, verify and benchmark from the command line.

mod animate_cmd;
mod bench_cmd;
mod bench_cwbvh;
mod bench_instanced;
mod bench_path;
mod bench_report;
mod bench_stats;
mod bvh_cmd;
mod common;
mod info_cmd;
mod layouts_cmd;
mod merge_cmd;
mod path_args;
mod render_cmd;
mod secondary;
mod shard;
mod tile;
mod tradeoff_cmd;
mod verify_cmd;
#[cfg(feature = "view")]
mod view;

use clap::{Parser, Subcommand};

const SCENE_HELP: &str = "SCENE is a path to .obj/.gltf/.glb, raw:DIR (a shared/peers/scene.py dump), \
or gen:NAME[:key=value,...] (a procedural scene). Default: gen:cornell.";

#[derive(Parser, Debug)]
#[command(name = "raypack", version, about = "A real-time GPU ray tracer (BVH packet traversal on wgpu).",
    long_about = None, after_long_help = after_help())]
struct Cli {
    #[command(subcommand)]
    command: Option<Command>,
}

fn after_help() -> String {
    format!(
        "{SCENE_HELP}\n\nGenerated scenes:\n{}",
        raypack::scene::spec::GEN_HELP
    )
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Render an image (PNG or EXR with depth and normal channels).
    Render(render_cmd::RenderArgs),
    /// Build BVHs and print build time and SAH quality (the paper's build table with --compare).
    Bvh(bvh_cmd::BvhArgs),
    /// Trace the same rays through our BVH and obvhs's and compare every hit.
    Verify(verify_cmd::VerifyArgs),
    /// GPU traversal throughput per kernel and ray type, with an obvhs CPU baseline.
    Bench(bench_cmd::BenchArgs),
    /// Scene statistics, and the GPU adapter.
    Info(info_cmd::InfoArgs),
    /// Render an animated glTF to a PNG sequence with a per-frame time breakdown.
    Animate(animate_cmd::AnimateArgs),
    /// Speed against accuracy, one knob at a time: tradeoff.md, tradeoff.png, tradeoff.json.
    Tradeoff(tradeoff_cmd::TradeoffArgs),
    /// Join the bands of `render --tile I/N` into one PNG or EXR.
    Merge(merge_cmd::MergeArgs),
    /// The scene in a window, path-traced progressively; --offscreen times the same loop.
    #[cfg(feature = "view")]
    #[command(after_long_help = view::after_help())]
    View(view::ViewArgs),
}

/// Mesa's device-select Vulkan layer asks Wayland for the default GPU; without a login's runtime
/// folder (`XDG_RUNTIME_DIR` unset: CI, ssh, containers) libwayland prints `error: XDG_RUNTIME_DIR is
/// invalid or not set` twice on every run. raypack ranks the adapters itself
/// (`RAYPACK_ADAPTER`), so the layer is switched off there unless the user configured it.
fn quiet_device_select() {
    let set = |k: &str| std::env::var_os(k).is_some();
    if !set("XDG_RUNTIME_DIR") && !set("NODEVICE_SELECT") && !set("MESA_VK_DEVICE_SELECT") {
        // SAFETY: the first thing `main` does, before any other thread exists.
        unsafe { std::env::set_var("NODEVICE_SELECT", "1") };
    }
}

fn main() {
    quiet_device_select();
    env_logger::Builder::from_env(env_logger::Env::default().default_filter_or("warn")).init();
    let cli = Cli::parse();
    let result = match cli.command {
        None => render_cmd::run(&render_cmd::RenderArgs::default()),
        Some(Command::Render(a)) => render_cmd::run(&a),
        Some(Command::Bvh(a)) => bvh_cmd::run(&a),
        Some(Command::Verify(a)) => verify_cmd::run(&a),
        Some(Command::Bench(a)) => bench_cmd::run(&a),
        Some(Command::Info(a)) => info_cmd::run(&a),
        Some(Command::Animate(a)) => animate_cmd::run(&a),
        Some(Command::Tradeoff(a)) => tradeoff_cmd::run(&a),
        Some(Command::Merge(a)) => merge_cmd::run(&a),
        #[cfg(feature = "view")]
        Some(Command::View(a)) => view::run(&a),
    };
    match result {
        Ok(code) => std::process::exit(code),
        Err(e) => {
            eprintln!("error: {e:#}");
            std::process::exit(2);
        }
    }
}

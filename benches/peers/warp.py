"""NVIDIA Warp's closest-hit ray query on the peers' inputs, timed the way `raypack bench` times.

Needs a CUDA GPU, numpy and `pip install warp-lang`. Reads a dump of benches/peers/scene.py:
tris.f32, ray_origins.f32, ray_dirs.f32, meta.json, and an optional per-ray ray_tmax.f32 (without
it every ray has tmax = 1e30). For each BVH builder it builds Warp's mesh, launches the trace for
at least --warm-s seconds (the GPU clocks up from idle; shorter kernels otherwise read several
times too slow), then times --repeats launches with CUDA events and reports the median.

Prints one JSON line per builder and input: Mrays/s, build ms and the checksums (hits, sum of t)
that must equal raypack's on the same input.

Usage: python3 benches/peers/warp.py DIR [DIR...] [--constructors cubql,sah,lbvh]
"""
import argparse
import json
import os
import statistics
import sys
import time

import numpy as np

# This file is named warp.py too: keep its own folder off the import path, or `import warp`
# would import this script instead of NVIDIA Warp.
HERE = os.path.dirname(os.path.abspath(__file__))
sys.path = [p for p in sys.path if os.path.abspath(p or os.curdir) != HERE]


def load(d):
    tris = np.fromfile(os.path.join(d, "tris.f32"), dtype="<f4").reshape(-1, 3, 3)
    o = np.fromfile(os.path.join(d, "ray_origins.f32"), dtype="<f4").reshape(-1, 3)
    r = np.fromfile(os.path.join(d, "ray_dirs.f32"), dtype="<f4").reshape(-1, 3)
    with open(os.path.join(d, "meta.json")) as fh:
        meta = json.load(fh)
    tp = os.path.join(d, "ray_tmax.f32")
    if os.path.exists(tp):
        tmax = np.fromfile(tp, dtype="<f4")
        if len(tmax) != len(r):
            raise ValueError(f"{tp}: {len(tmax)} values for {len(r)} rays")
    else:
        tmax = np.full(len(r), 1.0e30, dtype=np.float32)
    return tris, o, r, tmax, meta


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("dirs", nargs="+", help="dumps made by benches/peers/scene.py --dump")
    ap.add_argument("--constructors", default="cubql,sah,lbvh", help="Warp BVH builders")
    ap.add_argument("--repeats", type=int, default=30, help="timed launches (median reported)")
    ap.add_argument("--warm-s", type=float, default=0.5, help="seconds of launches before timing")
    ap.add_argument("--device", default=os.environ.get("WARP_DEVICE", "cuda:0"),
                    help="cuda:N (CUDA events) or cpu (wall clock); default $WARP_DEVICE or cuda:0")
    a = ap.parse_args()
    try:
        import warp as wp
        import warp.config as wp_config  # not imported by `import warp` since Warp 1.20
    except ImportError:
        print("warp.py: Warp is not installed: pip install warp-lang", file=sys.stderr)
        return 2
    # Warp's start-up banner and compile messages would mix with the JSON lines.
    wp_config.quiet = True
    if hasattr(wp, "LOG_WARNING"):
        wp_config.log_level = wp.LOG_WARNING
    wp.init()
    dev = a.device
    card = wp.get_device(dev).name

    @wp.kernel
    def trace(mesh: wp.uint64, orig: wp.array(dtype=wp.vec3), dirs_: wp.array(dtype=wp.vec3),
              tmax: wp.array(dtype=wp.float32), t_out: wp.array(dtype=wp.float32)):
        i = wp.tid()
        q = wp.mesh_query_ray(mesh, orig[i], dirs_[i], tmax[i])
        if q.result:
            t_out[i] = q.t
        else:
            t_out[i] = wp.inf

    failed = False
    for d in a.dirs:
        name = os.path.basename(d.rstrip("/"))
        tris, o, r, tm, meta = load(d)
        pts = wp.array(np.ascontiguousarray(tris.reshape(-1, 3)), dtype=wp.vec3, device=dev)
        idx = wp.array(np.arange(len(tris) * 3, dtype=np.int32), dtype=wp.int32, device=dev)
        oa = wp.array(o, dtype=wp.vec3, device=dev)
        da = wp.array(r, dtype=wp.vec3, device=dev)
        tma = wp.array(tm, dtype=wp.float32, device=dev)
        ta = wp.zeros(len(r), dtype=wp.float32, device=dev)
        wp.load_module(device=dev)
        for ctor in a.constructors.split(","):
            try:
                wp.synchronize_device(dev)
                s = time.perf_counter()
                mesh = wp.Mesh(points=pts, indices=idx, bvh_constructor=ctor)
                wp.synchronize_device(dev)
                build_ms = (time.perf_counter() - s) * 1e3

                def launch():
                    wp.launch(trace, dim=len(r), inputs=[mesh.id, oa, da, tma, ta], device=dev)

                s = time.perf_counter()
                n = 0
                while time.perf_counter() - s < a.warm_s or n < 5:
                    launch()
                    wp.synchronize_device(dev)
                    n += 1
                ms = []
                for _ in range(a.repeats):
                    if dev.startswith("cuda"):
                        e0 = wp.Event(dev, enable_timing=True)
                        e1 = wp.Event(dev, enable_timing=True)
                        wp.record_event(e0)
                        launch()
                        wp.record_event(e1)
                        wp.synchronize_event(e1)
                        ms.append(wp.get_event_elapsed_time(e0, e1))
                    else:
                        s = time.perf_counter()
                        launch()
                        wp.synchronize_device(dev)
                        ms.append((time.perf_counter() - s) * 1e3)
                t = ta.numpy().astype(np.float64)
                fin = np.isfinite(t)
                med = statistics.median(ms)
                print(json.dumps({
                    "peer": "warp", "version": wp_config.version, "device": card,
                    "constructor": ctor, "input": name, "triangles": len(tris), "rays": len(r),
                    "build_ms": round(build_ms, 3), "warmup_launches": n,
                    "trace_ms_median": round(med, 5), "trace_ms_min": round(min(ms), 5),
                    "mrays_per_s": round(len(r) / med / 1e3, 1),
                    "hits": int(fin.sum()), "sum_t": float(t[fin].sum()), "meta": meta,
                }), flush=True)
                del mesh
            except Exception as e:  # one builder failing (e.g. out of memory) must not stop the rest
                failed = True
                print(json.dumps({"peer": "warp", "constructor": ctor, "input": name,
                                  "error": repr(e)}), flush=True)
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())

#!/usr/bin/env python3
"""Prints the bench/animate JSON files given on the command line as tables (used for the
H100 runs' summaries in benches/NOTES.md)."""
import json, os, sys

for f in sys.argv[1:]:
    try:
        d = json.load(open(f))
    except Exception as e:  # noqa: BLE001
        print(f, "unreadable:", e)
        continue
    name = os.path.basename(f)
    if "results" not in d:
        s = d.get("summary", {})
        print("##", name, json.dumps(s)[:600])
        continue
    print("##", name, d["scene"], d["triangles"], d["device"], f"{d['bytes_per_triangle']:.1f} B/tri build {d['build_ms']:.0f} ms")
    for r in d["results"]:
        print(f"  {r['kernel']:<32} {r['ray_type']:<8} {r['mrays_per_s']:9.1f} Mrays/s  hits {r['hits']:8d} sum_t {r['sum_t']:14.3f} bad {r['mismatches_vs_cpu']}")
    for r in d.get("frames", []):
        fps = r["fps_gpu"] or 0
        print(f"  frame {r['kernel']:<26} {r['shading']:<8} {fps:9.1f} FPS (GPU {r['gpu_ms'] or 0:.3f} ms, wall {r['wall_ms']:.3f} ms) hit {r['hit_fraction']:.2f}")

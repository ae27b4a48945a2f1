"""Prints the dynamic-scene markdown table from the --compare-updates JSONs of this folder.

Usage: python3 table.py [FOLDER [LINK_PREFIX]]
"""
import json, pathlib, sys

d = pathlib.Path(sys.argv[1] if len(sys.argv) > 1 else pathlib.Path(__file__).parent)
# Prefix of the plot links (the folder as seen from the markdown file the table goes into).
link = sys.argv[2] if len(sys.argv) > 2 else ""
order = ["cesium_man", "brain_stem", "fox_survey", "fox_walk", "fox_run", "cesium_milk_truck",
         "animated_morph_sphere", "brain_stem_x17"]
names = {"fox_survey": "Fox (Survey)", "fox_walk": "Fox (Walk)", "fox_run": "Fox (Run)",
         "brain_stem_x17": "BrainStem × 17 copies"}
first = json.loads((d / f"{order[0]}.json").read_text())
print(f"Machine: {first['machine']}; {first['date']}; BVH update + SAH only (no rendering), "
      f"builder {first['builder']}, 30 fps over the whole animation (30 frames for the copies).\n")
print("| scene | tris | frames | mean frame ms: refit / rebuild / auto | mean BVH update ms: refit / rebuild / auto "
      "| refit SAH drift over rebuild, max / mean | auto rebuilds |")
print("|---|---|---|---|---|---|---|")
for n in order:
    p = d / f"{n}.json"
    if not p.exists():
        continue
    v = json.loads(p.read_text())
    c = v["comparison"]
    f, u = c["mean_frame_ms"], c["mean_update_bvh_ms"]
    print(f"| [{names.get(n, v['scene'])}]({link}{n}.png) | {v['triangles']:,} | {v['frames_per_run']} | "
          f"{f['refit']:.2f} / {f['rebuild']:.2f} / {f['auto']:.2f} | "
          f"{u['refit']:.2f} / {u['rebuild']:.2f} / {u['auto']:.2f} | "
          f"{c['sah_drift_max_pct']:.1f} % / {c['sah_drift_mean_pct']:.1f} % | "
          f"{c['auto_rebuilds']} of {v['frames_per_run']} |")
r = d / "brain_stem_render_cpu.json"
if r.exists():
    v = json.loads(r.read_text())
    print(f"\nRendered on the CPU ({v['width']}x{v['height']}, {v['frames_per_run']} frames, "
          f"eyelight), BrainStem — mean ms per frame:\n")
    print("| update | sample | update BVH | trace + shade | write PNG | total | SAH mean |")
    print("|---|---|---|---|---|---|---|")
    for run in v["runs"]:
        s = run["summary"]
        sah = sum(fr["sah_cost"] for fr in run["frames"]) / len(run["frames"])
        print(f"| {run['update']} | {s['sample_ms']['mean']:.2f} | {s['update_bvh_ms']['mean']:.2f} | "
              f"{s['trace_shade_ms']['mean']:.2f} | {s['write_ms']['mean']:.2f} | "
              f"{s['total_ms']['mean']:.2f} | {sah:.2f} |")

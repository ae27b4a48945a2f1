#!/usr/bin/env python3
"""Markdown tables for the README from one H100 results folder (benches/results/h100-*/):
PEERS inputs (raypack kernels next to PEERS.md's figures), the paper's results table, large models.
Usage: python3 benches/readme_tables.py benches/results/h100-2026-12-13d [KERNELS]
(PREFIX=noinit_ for a folder whose PEERS files are named noinit_camera1.json, ...)"""
import json, os, sys

d = sys.argv[1]
def load(name):
    p = os.path.join(d, name)
    return json.load(open(p)) if os.path.exists(p) else None

# PEERS.md figures (H100, their run): Warp best (cuBQL), OptiX kernel, plain WGSL kernel, checksums.
PEERS = {
    "camera1": (5368, 3454, 5142, "151,266 / 57,084.6"),
    "camera16": (3277, 2361, 3307, "77,056 / 597,100.5"),
    "camera64": (2151, 1714, 2314, "137,347 / 1,462,734.7"),
    "camera256": (1790, 1321, 1972, "156,826 / 2,948,716"),
    "random1": (1779, 1222, 1942, "452,382 / 15,409.12"),
    "random16": (1343, 1013, 1892, "186,558 / 141,267.4"),
    "random64": (845, 680, 1224, "356,203 / 338,517.9"),
}
def mr(b, k):
    for r in b["results"]:
        if r["kernel"] == k and r["ray_type"] == "primary":
            return r
    return None

kern = sys.argv[2].split(",") if len(sys.argv) > 2 else ["plain", "single", "single+unchecked", "subgroup"]
print("| input | tris | " + " | ".join(f"raypack `{k}`" for k in kern) + " | best / Warp best | peers' plain WGSL | Warp best (cuBQL) | OptiX kernel | hits / Σt ours (PEERS) |")
print("|---|---|" + "---|" * len(kern) + "---|---|---|---|---|")
for s, (warp, optix, plain, ck) in PEERS.items():
    b = load(f"{os.environ.get('PREFIX', 'bench_')}{s}.json")
    if not b:
        continue
    rs = [mr(b, k) for k in kern]
    vals = [r["mrays_per_s"] if r else 0 for r in rs]
    best = max(vals)
    r0 = next(r for r in rs if r)
    name = s.replace("camera", "camera, copies ").replace("random", "random, copies ")
    cells = " | ".join(f"**{v:,.0f}**" if v == best else f"{v:,.0f}" for v in vals)
    print(f"| {name} | {b['triangles']:,} | {cells} | {best / warp:.2f}× | {plain:,} | {warp:,} | {optix:,} | {r0['hits']:,} / {r0['sum_t']:,.1f} ({ck}) |")

print()
PAPER = {"282000": ("Conference", 16, 6.1), "2100000": ("Soda Hall", 13.6, 5.7), "12700000": ("Power Plant", 6.4, 2.9)}
files = sorted(f for f in os.listdir(d) if f.startswith("paper_"))
rows = []
for f in files:
    b = json.load(open(os.path.join(d, f)))
    ks = []
    for fr in b.get("frames", []):
        if fr["kernel"] not in ks:
            ks.append(fr["kernel"])
    paper = next((v for k, v in PAPER.items() if k in b["scene"]), None)
    fps = {(fr["kernel"], fr["shading"]): fr["fps_gpu"] for fr in b["frames"]}
    hit = b["frames"][0]["hit_fraction"] if b["frames"] else 0
    rows.append((b["scene"].replace(".carry/", "").replace("gen:copies:src=bunny.obj,tris=", "bunny copies, "), b["triangles"], hit, ks, fps, paper))
if rows:
    ks = rows[0][3]
    print("| scene | tris | hit share | " + " | ".join(f"`{k}` primary / shaded" for k in ks) + " | paper (8800 GTX) primary / shaded |")
    print("|---|---|---|" + "---|" * len(ks) + "---|")
    for name, tris, hit, _, fps, paper in rows:
        cells = " | ".join(f"{fps.get((k, 'primary'), 0):,.0f} / {fps.get((k, 'shaded'), 0):,.0f}" for k in ks)
        p = f"{paper[0]}: {paper[1]} / {paper[2]}" if paper else "—"
        print(f"| {name} | {tris:,} | {hit:.2f} | {cells} | {p} |")

print()
large = sorted((f for f in os.listdir(d) if f.startswith("large_") or f.startswith("paper_pies")), key=lambda f: json.load(open(os.path.join(d, f)))["triangles"])
if large:
    print("| triangles | GPU bytes / tri | build ms (16 cores) | " + " | ".join(f"`{k}` primary / shadow Mrays/s" for k in kern[:3]) + " |")
    print("|---|---|---|" + "---|" * 3)
    for f in large:
        b = json.load(open(os.path.join(d, f)))
        cell = []
        for k in kern[:3]:
            pr = [r for r in b["results"] if r["kernel"] == k]
            p = next((r["mrays_per_s"] for r in pr if r["ray_type"] == "primary"), 0)
            sh = next((r["mrays_per_s"] for r in pr if r["ray_type"] == "shadow"), 0)
            cell.append(f"{p:,.0f} / {sh:,.0f}")
        print(f"| {b['triangles']:,} | {b['bytes_per_triangle']:.1f} | {b['build_ms']:,.0f} | " + " | ".join(cell) + " |")

#!/usr/bin/env python3
"""Builds the fuzz seed corpora at run time from the shared scenes (never committed).

    python3 crates/raypack-fuzz/seed_corpus.py [SHARED_DIR] [OUT_DIR]

SHARED_DIR defaults to $RAYPACK_SHARED or <workspace>/../shared; OUT_DIR to
crates/raypack-fuzz/corpus (git-ignored). Writes OUT_DIR/{obj_loader,gltf_loader,bvh_builder}/
plus the committed minimised corpus of assets/fuzz-corpus/<target>/ (so a run starts from it).

- obj_loader: small self-contained OBJ files cut from the shared OBJs (the first V vertices
  and every face using only them), plus the files' first few KiB as they are (truncated files).
- gltf_loader: the small .gltf files with their .bin buffers embedded as base64 data: URIs
  (a fuzz input is one file), and the small .glb files as they are.
- bvh_builder: the shared meshes' first triangles and their boxes, encoded in the target's
  input format (see raypack_fuzz::bvh_builder), with every flag combination.
"""
import base64, json, os, struct, sys
from pathlib import Path

here = Path(__file__).resolve().parent
root = here.parent.parent
shared = Path(sys.argv[1]) if len(sys.argv) > 1 else Path(os.environ.get("RAYPACK_SHARED", root.parent / "shared"))
out = Path(sys.argv[2]) if len(sys.argv) > 2 else here / "corpus"
scenes = shared / "scenes"
if not scenes.is_dir():
    sys.exit(f"shared scenes not found at {scenes} (set RAYPACK_SHARED)")

def put(target, name, data):
    d = out / target
    d.mkdir(parents=True, exist_ok=True)
    (d / name).write_bytes(data)

# Committed corpus first.
for target in ["obj_loader", "gltf_loader", "bvh_builder"]:
    c = root / "assets" / "fuzz-corpus" / target
    if c.is_dir():
        for f in c.iterdir():
            if f.is_file():
                put(target, "committed-" + f.name, f.read_bytes())

# OBJ: cut small meshes.
objs = sorted(scenes.glob("*/*.obj"))
meshes = {}
for obj in objs:
    lines = obj.read_bytes().splitlines()
    vs = [l for l in lines if l.startswith(b"v ")]
    fs = [l for l in lines if l.startswith(b"f ")]
    other = [l for l in lines if l.startswith((b"vn ", b"vt "))][:50]
    meshes[obj.stem] = (vs, fs)
    for nv in (8, 40, 200):
        keep = []
        for f in fs:
            idx = [int(tok.split(b"/")[0]) for tok in f.split()[1:]]
            if all(0 < i <= nv for i in idx):
                keep.append(f)
            if len(keep) >= 2 * nv:
                break
        text = b"\n".join([b"# cut from " + obj.name.encode()] + vs[:nv] + other[:10] + keep) + b"\n"
        put("obj_loader", f"{obj.stem}-v{nv}.obj", text)
    put("obj_loader", f"{obj.stem}-head.obj", obj.read_bytes()[:3000])

# glTF: embed buffers.
for g in sorted(scenes.glob("*/*.gltf")):
    doc = json.loads(g.read_text())
    size = sum((g.parent / b["uri"]).stat().st_size for b in doc.get("buffers", []) if "uri" in b and not b["uri"].startswith("data:"))
    if size > 120_000:
        continue
    for b in doc.get("buffers", []):
        uri = b.get("uri", "")
        if uri and not uri.startswith("data:"):
            data = (g.parent / uri).read_bytes()
            b["uri"] = "data:application/octet-stream;base64," + base64.b64encode(data).decode()
    doc.pop("images", None)
    doc.pop("textures", None)
    doc.pop("samplers", None)
    for m in doc.get("materials", []):
        for k in list(m.get("pbrMetallicRoughness", {})):
            if k.endswith("Texture"):
                del m["pbrMetallicRoughness"][k]
        for k in list(m):
            if k.endswith("Texture"):
                del m[k]
    put("gltf_loader", g.stem + ".gltf", json.dumps(doc, separators=(",", ":")).encode())
for g in sorted(scenes.glob("*/*.glb")):
    if g.stat().st_size <= 200_000:
        put("gltf_loader", g.name, g.read_bytes())

# BVH builder: real triangles in the target's format (grid class: top bits 0..3 are raw
# grid values, so encode coordinates as class-4 raw f32 bit patterns: bits>>29 == 4 needs
# 0x80000000..0x9FFFFFFF, i.e. negative floats of small magnitude only; use the grid class
# instead: value = i16/64, bits = (class 0) | (u16 of round(x*64))).
def grid(x):
    q = max(-32768, min(32767, round(x * 64)))
    return struct.pack("<I", q & 0xFFFF)

for name, (vs, fs) in meshes.items():
    pts = [tuple(float(t) for t in v.split()[1:4]) for v in vs]
    tris = []
    for f in fs:
        idx = [int(tok.split(b"/")[0]) - 1 for tok in f.split()[1:4]]
        if all(0 <= i < len(pts) for i in idx):
            tris.append([pts[i] for i in idx])
        if len(tris) >= 24:
            break
    # Scale into the grid's ±512 range so distinct vertices stay distinct.
    m = max([abs(c) for t in tris for p in t for c in p] or [1.0]) or 1.0
    s = 400.0 / m
    for flags in (0, 1, 2, 3, 4, 7, 12, 15, 23):
        head = bytes([flags, 16, 4, 1, 2])
        rays = b"".join(grid(c) for c in (0, 0, -500, 0.01, 0.02, 1, 0, 500)) * 2
        edits = bytes([3]) + b"".join(struct.pack("<HI", k * 7, k * 3) for k in range(3)) if flags & 8 else b""
        body = b""
        for t in tris:
            if flags & 4:
                body += b"".join(grid(c * s) for p in t for c in p)
            else:
                lo = [min(p[k] for p in t) * s for k in range(3)]
                hi = [max(p[k] for p in t) * s for k in range(3)]
                ce = [(a + b) / 2 for a, b in zip(lo, hi)]
                body += b"".join(grid(c) for c in lo + hi + ce)
        put("bvh_builder", f"{name}-f{flags}.bin", head + rays + edits + body)

for t in ["obj_loader", "gltf_loader", "bvh_builder"]:
    files = list((out / t).iterdir())
    print(f"{t}: {len(files)} seeds, {sum(f.stat().st_size for f in files)} bytes in {out / t}")

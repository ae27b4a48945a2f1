# Makes the peers' benchmark inputs (triangles and rays as raw float32 dumps) for benches/run.sh --suite peers.
"""Shared scene and ray generation for the peer ray-casting benchmark.

Every peer (and any other implementation that wants to be compared with the
peers) must trace exactly the rays produced here against exactly the triangles
produced here.  The simplest way to guarantee that is to dump them with

    python scene.py --obj bunny.obj --copies 16 --seed 0 --size 1024 --dump DIR

which writes little-endian raw float32 files (see ``dump``), but the camera is
also specified precisely in ``camera_rays`` so it can be re-implemented.

Functions
---------
load_obj(path)                     -> (N,3,3) float32 triangles
copies(tris, n, seed)              -> (n*N,3,3) float32 triangles
bounds(tris)                       -> (bmin, bmax) float64 (3,) each
camera_rays(bmin, bmax, w, h)      -> origins (w*h,3) float32, unit dirs (w*h,3) float32
make_scene(obj, copies, seed)      -> triangles (copies == 1: the mesh as loaded)
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys

import numpy as np


# --------------------------------------------------------------------------
# OBJ loading
# --------------------------------------------------------------------------

def _obj_index(tok: str, nverts: int, lineno: int) -> int:
    """Vertex index from a face token 'v', 'v/vt', 'v//vn' or 'v/vt/vn'.

    OBJ indices are 1-based; negative indices are relative to the number of
    vertices defined so far (-1 = the last one)."""
    s = tok.split("/", 1)[0]
    i = int(s)
    if i > 0:
        i -= 1
    elif i < 0:
        i = nverts + i
    else:
        raise ValueError(f"OBJ line {lineno}: vertex index 0 is invalid")
    if not (0 <= i < nverts):
        raise ValueError(f"OBJ line {lineno}: vertex index {s} out of range (have {nverts})")
    return i


def load_obj(path: str) -> np.ndarray:
    """Parse the ``v`` and ``f`` lines of a Wavefront OBJ.

    Everything else (vt, vn, o, g, usemtl, s, l, p, ...) is ignored.  Faces
    with more than three vertices are triangulated as a fan around their first
    vertex: (0,1,2), (0,2,3), ...  Faces with fewer than three vertices are
    dropped.  Returns an (N,3,3) float32 array: triangle, corner, xyz.
    """
    verts: list[tuple[float, float, float]] = []
    faces: list[tuple[int, int, int]] = []
    with open(path, "r", encoding="utf-8", errors="replace") as fh:
        for lineno, line in enumerate(fh, 1):
            parts = line.split()
            if not parts:
                continue
            tag = parts[0]
            if tag == "v":
                if len(parts) < 4:
                    raise ValueError(f"OBJ line {lineno}: vertex needs 3 coordinates")
                verts.append((float(parts[1]), float(parts[2]), float(parts[3])))
            elif tag == "f":
                nv = len(verts)
                idx = [_obj_index(t, nv, lineno) for t in parts[1:]]
                for k in range(1, len(idx) - 1):
                    faces.append((idx[0], idx[k], idx[k + 1]))
    if not faces:
        raise ValueError(f"{path}: no faces")
    v = np.asarray(verts, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64)
    return v[f].astype(np.float32)


# --------------------------------------------------------------------------
# Scene replication
# --------------------------------------------------------------------------

def bounds(tris: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    p = tris.reshape(-1, 3)
    return p.min(axis=0).astype(np.float64), p.max(axis=0).astype(np.float64)


def _random_rotation(rng: np.random.Generator) -> np.ndarray:
    """Uniform random rotation (Haar measure on SO(3)) from a normalised
    4D Gaussian quaternion (w, x, y, z): one ``rng.standard_normal(4)`` draw."""
    q = rng.standard_normal(4)
    q /= np.linalg.norm(q)
    w, x, y, z = q
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ])


def copies(tris: np.ndarray, n: int, seed: int = 0,
           spacing: float = 1.0, jitter: float = 0.2) -> np.ndarray:
    """``n`` randomly rotated copies of a mesh on a jittered 3D grid.

    n == 1 returns the mesh unchanged.  Otherwise, deterministically from
    ``np.random.default_rng(seed)``:

    * the mesh is centred on its bounding-box centre and uniformly scaled so
      its bounding-box diagonal is 1 (so every copy has the same size and lies
      inside a sphere of radius 0.5 around its centre, whatever its rotation);
    * g = ceil(n ** (1/3)); the g**3 cells of a grid with cell size
      ``spacing`` are numbered x-fastest (cell c -> (c % g, (c // g) % g,
      c // g**2)); ``rng.permutation(g**3)[:n]`` picks the cells used;
    * then for copy k = 0..n-1 in order: a rotation from
      ``rng.standard_normal(4)`` (see ``_random_rotation``) and a jitter
      ``rng.uniform(-jitter, jitter, 3) * spacing`` added to the cell centre.
      Copy k = R_k @ p + (cell_k + 0.5) * spacing + jitter_k.

    With the defaults, two copy centres are at least 0.6 apart, so copies
    touch only where both protrude toward each other: rare for typical meshes.
    Computation is float64, output float32, copies concatenated in order k.
    """
    if n < 1:
        raise ValueError("n must be >= 1")
    if n == 1:
        return tris
    rng = np.random.default_rng(seed)
    bmin, bmax = bounds(tris)
    centre = 0.5 * (bmin + bmax)
    diag = float(np.linalg.norm(bmax - bmin))
    base = (tris.astype(np.float64) - centre) / diag  # (N,3,3)
    g = int(math.ceil(n ** (1.0 / 3.0) - 1e-9))
    while g ** 3 < n:
        g += 1
    cells = rng.permutation(g ** 3)[:n]
    out = np.empty((n,) + tris.shape, dtype=np.float32)
    for k in range(n):
        R = _random_rotation(rng)
        c = int(cells[k])
        cell = np.array([c % g, (c // g) % g, c // (g * g)], dtype=np.float64)
        offset = (cell + 0.5) * spacing + rng.uniform(-jitter, jitter, 3) * spacing
        out[k] = (base @ R.T + offset).astype(np.float32)
    return out.reshape(-1, 3, 3)


def make_scene(obj: str, n_copies: int, seed: int = 0) -> np.ndarray:
    return copies(load_obj(obj), n_copies, seed)


# --------------------------------------------------------------------------
# Camera
# --------------------------------------------------------------------------

CAMERA_OFFSET = (0.6, 0.4, 1.0)
CAMERA_DISTANCE = 1.6  # in bounding-box diagonals
CAMERA_VFOV_DEG = 45.0


def camera_rays(bounds_min, bounds_max, width: int, height: int):
    """One primary ray per pixel centre of a pinhole camera.

    Exact definition (all in float64, cast to float32 at the end):

        c     = (bmin + bmax) / 2              bounding-box centre
        diag  = |bmax - bmin|                  bounding-box diagonal length
        o     = (0.6, 0.4, 1.0) / |(0.6, 0.4, 1.0)|
        eye   = c + o * 1.6 * diag             (outside the box: 1.6 > 0.5)
        f     = normalize(c - eye)             forward (looks at the centre)
        r     = normalize(cross(f, (0,1,0)))   right   (up is +Y)
        u     = cross(r, f)                    true up
        th    = tan(45deg / 2)                 vertical field of view 45 deg
        a     = width / height                 aspect ratio

    For pixel column i in [0, width) (left to right) and row j in [0, height)
    (top to bottom):

        sx = (2 * (i + 0.5) / width - 1) * th * a
        sy = (1 - 2 * (j + 0.5) / height) * th
        d  = normalize(f + sx * r + sy * u)

    Ray index = j * width + i (row-major, top row first).  Every ray's origin
    is ``eye`` and its direction ``d`` (unit length); tmin = 0 and tmax is
    unbounded (peers use 1e30 or +inf).  The whole bounding box is in view
    (its half-diagonal subtends atan(0.5/1.6) = 17.4 deg < 22.5 deg).

    Returns (origins, directions), each (width*height, 3) float32.
    """
    bmin = np.asarray(bounds_min, dtype=np.float64)
    bmax = np.asarray(bounds_max, dtype=np.float64)
    c = 0.5 * (bmin + bmax)
    diag = float(np.linalg.norm(bmax - bmin))
    o = np.asarray(CAMERA_OFFSET, dtype=np.float64)
    o /= np.linalg.norm(o)
    eye = c + o * CAMERA_DISTANCE * diag
    f = c - eye
    f /= np.linalg.norm(f)
    r = np.cross(f, np.array([0.0, 1.0, 0.0]))
    r /= np.linalg.norm(r)
    u = np.cross(r, f)
    th = math.tan(math.radians(CAMERA_VFOV_DEG) / 2.0)
    a = width / height
    i = np.arange(width, dtype=np.float64)
    j = np.arange(height, dtype=np.float64)
    sx = (2.0 * (i + 0.5) / width - 1.0) * th * a          # (W,)
    sy = (1.0 - 2.0 * (j + 0.5) / height) * th             # (H,)
    d = (f[None, None, :] + sx[None, :, None] * r[None, None, :]
         + sy[:, None, None] * u[None, None, :])            # (H,W,3)
    d /= np.linalg.norm(d, axis=-1, keepdims=True)
    d = d.reshape(-1, 3).astype(np.float32)
    origins = np.broadcast_to(eye.astype(np.float32), d.shape).copy()
    return origins, d


# --------------------------------------------------------------------------
# Dump for other implementations
# --------------------------------------------------------------------------

def random_rays(bounds_min, bounds_max, count: int, seed: int = 1):
    """Incoherent rays: origins uniform in the bounding box, unit directions uniform on the sphere.

    rng = numpy default_rng(seed); origins = bmin + rng.random((count, 3)) * (bmax - bmin) drawn first,
    then directions = normalize(rng.standard_normal((count, 3))). float32.
    """
    bmin = np.asarray(bounds_min, dtype=np.float64)
    bmax = np.asarray(bounds_max, dtype=np.float64)
    rng = np.random.default_rng(seed)
    o = bmin + rng.random((count, 3)) * (bmax - bmin)
    d = rng.standard_normal((count, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    return o.astype(np.float32), d.astype(np.float32)


def make_rays(kind: str, bmin, bmax, size: int):
    """'camera' (size x size pinhole rays) or 'random' (size*size incoherent rays)."""
    if kind == "random":
        return random_rays(bmin, bmax, size * size)
    return camera_rays(bmin, bmax, size, size)


def dump(outdir: str, tris: np.ndarray, origins: np.ndarray, dirs: np.ndarray, meta: dict):
    """Write tris.f32 (N*9 floats: tri, corner, xyz), ray_origins.f32 and
    ray_dirs.f32 (M*3 floats each), all raw little-endian float32, plus
    meta.json."""
    os.makedirs(outdir, exist_ok=True)
    np.ascontiguousarray(tris, dtype="<f4").tofile(os.path.join(outdir, "tris.f32"))
    np.ascontiguousarray(origins, dtype="<f4").tofile(os.path.join(outdir, "ray_origins.f32"))
    np.ascontiguousarray(dirs, dtype="<f4").tofile(os.path.join(outdir, "ray_dirs.f32"))
    with open(os.path.join(outdir, "meta.json"), "w") as fh:
        json.dump(meta, fh, indent=1)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--obj", required=True)
    ap.add_argument("--copies", type=int, default=1)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--size", type=int, default=1024, help="image width = height")
    ap.add_argument("--dump", help="directory to write raw float32 triangles and rays")
    ap.add_argument("--rays", default="camera", choices=["camera", "random"])
    a = ap.parse_args(argv)
    tris = make_scene(a.obj, a.copies, a.seed)
    bmin, bmax = bounds(tris)
    o, d = make_rays(a.rays, bmin, bmax, a.size)
    meta = {"obj": os.path.basename(a.obj), "copies": a.copies, "seed": a.seed,
            "width": a.size, "height": a.size, "triangles": int(len(tris)),
            "rays": int(len(d)), "bounds_min": bmin.tolist(), "bounds_max": bmax.tolist(),
            "eye": o[0].astype(float).tolist()}
    print(json.dumps(meta))
    if a.dump:
        dump(a.dump, tris, o, d, meta)


if __name__ == "__main__":
    sys.exit(main())

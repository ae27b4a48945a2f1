#!/usr/bin/env bash
# Regenerates the README's build table: `raypack bvh --compare --json` on every shared scene
# and on generated 1M and 10M-triangle scenes, into benches/results/build-<date>.jsonl, then
# prints a markdown table. Usage: benches/build_table.sh [path/to/raypack]
set -euo pipefail
cd "$(dirname "$0")/.."
R=${1:-target/release/raypack}
S=${RAYPACK_SHARED:-../shared}/scenes
out=benches/results/build-$(date +%F).jsonl
: > "$out"
for f in "$S"/*/*.obj "$S"/*/*.gltf "$S"/*/*.glb; do
    [ -f "$f" ] || continue
    "$R" bvh "$f" --compare --json --repeats 5 | tr -d '\n' >> "$out"; echo >> "$out"
done
for spec in "gen:copies:src=$S/stanford_bunny/stanford-bunny.obj,tris=1000000" \
            "gen:copies:src=$S/stanford_bunny/stanford-bunny.obj,tris=10000000"; do
    "$R" bvh "$spec" --compare --json --repeats 1 | tr -d '\n' >> "$out"; echo >> "$out"
done
python3 - "$out" <<'PY'
import json, sys
rows = [json.loads(l) for l in open(sys.argv[1]) if l.strip()]
print(f"Machine: {rows[0]['machine']}; {rows[0]['date']}; times are medians (min in the JSON), single thread unless marked.\n")
print("| scene | tris | exact SAH ms | 1D ms | 1D quality | 3D ms | 3D quality | **default** (3D + sweep) ms | **default quality** | default ms, all threads | obvhs fastest ms / quality | obvhs medium ms / quality |")
print("|---|---|---|---|---|---|---|---|---|---|---|---|")
for r in rows:
    b = {(x['name'], x['threads']): x for x in r['builders']}
    one = lambda n: b[(n, 1)]
    multi = [x for x in r['builders'] if x['name'] == 'binned-3d-sweep' and x['threads'] > 1]
    m = f"{multi[0]['build_ms']:.1f} ({multi[0]['threads']} thr)" if multi else "—"
    f, md, h = one('obvhs-ploc-fastest'), one('obvhs-ploc-medium'), one('binned-3d-sweep')
    print(f"| {r['scene']} | {r['triangles']:,} | {one('sweep-sah')['build_ms']:.1f} | {one('binned-1d')['build_ms']:.1f} | "
          f"{one('binned-1d')['quality_pct']:.1f} % | {one('binned-3d')['build_ms']:.1f} | {one('binned-3d')['quality_pct']:.1f} % | "
          f"{h['build_ms']:.1f} | {h['quality_pct']:.1f} % | {m} | "
          f"{f['build_ms']:.1f} / {f['quality_pct']:.1f} % | {md['build_ms']:.1f} / {md['quality_pct']:.1f} % |")
PY

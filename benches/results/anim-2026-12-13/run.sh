#!/usr/bin/env bash
# Regenerates the dynamic-scene plots and JSONs of this folder (README "Dynamic scenes",
# benches/RESULTS.md): refit vs rebuild vs auto (20 %) on the same frames, whole animations at
# 30 fps, BVH update and SAH only (--no-render), plus one rendered CPU run of brain_stem.
# Usage: benches/results/anim-2026-12-13/run.sh [path/to/raypack]
set -euo pipefail
cd "$(dirname "$0")/../../.."
R=${1:-target/release/raypack}
S=${RAYPACK_SHARED:-../shared}/scenes
D=benches/results/anim-2026-12-13
cmp() { # name scene [extra args...]
    local name=$1 scene=$2; shift 2
    "$R" animate "$scene" --compare-updates --update auto:0.2 --no-render \
        --json "$D/$name.json" --plot "$D/$name.png" "$@"
}
cmp cesium_man "$S/cesium_man/CesiumMan.gltf"
cmp brain_stem "$S/brain_stem/BrainStem.gltf"
cmp fox_survey "$S/fox/Fox.glb" --animation Survey
cmp fox_walk "$S/fox/Fox.glb" --animation Walk
cmp fox_run "$S/fox/Fox.glb" --animation Run
cmp cesium_milk_truck "$S/cesium_milk_truck/CesiumMilkTruck.gltf"
cmp animated_morph_sphere "$S/animated_morph_sphere/AnimatedMorphSphere.gltf"
# The large animated scene: 17 brain_stem copies at random phases (1.05M triangles), 30 frames.
cmp brain_stem_x17 "$S/brain_stem/BrainStem.gltf" --copies 17 --frames 30
# Rendered on the CPU (trace time with the refitted vs the rebuilt tree), 60 frames at 256².
"$R" animate "$S/brain_stem/BrainStem.gltf" --compare-updates --update auto:0.2 --backend cpu \
    --frames 60 --size 256x256 -o /tmp/raypack-anim-frames \
    --json "$D/brain_stem_render_cpu.json" --plot "$D/brain_stem_render_cpu.png"
python3 "$D/table.py" "$D"

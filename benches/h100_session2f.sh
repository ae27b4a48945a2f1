#!/usr/bin/env bash
# Session 2, call 6: the compact indexed layout against 48-byte triangles; animate after the refit/upload work.
set -u
for f in .gl/*.deb; do dpkg -x $f / >/dev/null 2>&1; done; ldconfig
export VK_DRIVER_FILES=/usr/local/nvidia/share/vulkan/icd.d/nvidia_icd.json
R=./.carry/raypack
LOG=$OUT/log.txt
nvidia-smi --query-gpu=name,driver_version --format=csv > $OUT/info.txt 2>&1
K=plain,single,single+unchecked
for sc in .carry/bunny.obj "gen:copies:src=.carry/bunny.obj,tris=12700000"; do
  n=$(echo "$sc" | tr -c 'a-zA-Z0-9\n' '_' | tail -c 30)
  timeout 90 $R bench "$sc" --fill --kernel $K --rays primary,shadow,diffuse --no-baseline --json > $OUT/layout48_$n.json 2>>$LOG; echo "exit $?" >> $LOG
  timeout 90 $R bench "$sc" --fill --indexed --kernel $K --rays primary,shadow,diffuse --no-baseline --json > $OUT/indexed_$n.json 2>>$LOG; echo "exit $?" >> $LOG
done
S=.carry/scenes/brain_stem/BrainStem.gltf
A="--copies 17 --frames 120 --size 1024 --shading lambert --backend gpu --no-write"
timeout 60 $R animate $S $A --update refit --json $OUT/anim17_refit_nowrite.json > $OUT/anim17_refit_nowrite.txt 2>>$LOG; echo "exit $?" >> $LOG
timeout 60 $R animate $S $A --update auto --async-rebuild --json $OUT/anim17_auto_async_nowrite.json > $OUT/anim17_auto_async_nowrite.txt 2>>$LOG; echo "exit $?" >> $LOG
cd $OUT && tar czf results.tgz *.json *.txt && find . -maxdepth 1 -type f ! -name results.tgz -delete

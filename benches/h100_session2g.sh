#!/usr/bin/env bash
# Session 2, call 7: animate, auto with in-frame rebuilds, and with PNGs written.
set -u
for f in .gl/*.deb; do dpkg -x $f / >/dev/null 2>&1; done; ldconfig
export VK_DRIVER_FILES=/usr/local/nvidia/share/vulkan/icd.d/nvidia_icd.json
R=./.carry/raypack; LOG=$OUT/log.txt; S=.carry/scenes/brain_stem/BrainStem.gltf
A="--copies 17 --frames 120 --size 1024 --shading lambert --backend gpu"
timeout 60 $R animate $S $A --update auto --no-write --json $OUT/anim17_auto_nowrite.json > $OUT/anim17_auto_nowrite.txt 2>>$LOG; echo "exit $?" >> $LOG
timeout 60 $R animate $S $A --update auto --async-rebuild -o /tmp/f17 --json $OUT/anim17_auto_async_png.json > $OUT/anim17_auto_async_png.txt 2>>$LOG; echo "exit $?" >> $LOG
timeout 60 $R animate $S $A --update auto:0.5 --async-rebuild --no-write --json $OUT/anim17_auto05_async_nowrite.json > $OUT/anim17_auto05_async_nowrite.txt 2>>$LOG; echo "exit $?" >> $LOG
cd $OUT && tar czf results.tgz *.json *.txt && find . -maxdepth 1 -type f ! -name results.tgz -delete

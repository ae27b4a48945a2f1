#!/usr/bin/env bash
# Session 3, call 1: the private stack left uninitialised (+noinit, own SPIR-V through
# PASSTHROUGH_SHADERS) vs WGSL's zero-filled stack; +spv is the own-SPIR-V control.
set -u
for f in .gl/*.deb; do dpkg -x $f / >/dev/null 2>&1; done; ldconfig
export VK_DRIVER_FILES=/usr/local/nvidia/share/vulkan/icd.d/nvidia_icd.json
R=./.carry/raypack; LOG=$OUT/log.txt; D=/tmp/peers; mkdir -p $D
nvidia-smi --query-gpu=name,driver_version,clocks.sm,clocks.max.sm --format=csv > $OUT/info.txt 2>&1
gen() { python3 .carry/scene.py --obj .carry/bunny.obj --copies $1 --size 1024 --rays $2 --dump $D/$2$1 >/dev/null 2>>$LOG; }
for c in 1 16 64; do gen $c camera & gen $c random & done; gen 256 camera & wait
K=plain,single+unchecked,single+spv+unchecked,single+noinit+unchecked,single,single+noinit,subgroup+unchecked,subgroup+noinit+unchecked
for s in camera1 camera16 camera64 camera256 random1 random16 random64; do
  echo "== $s $(date +%T)" >> $LOG
  timeout 100 $R bench raw:$D/$s --kernel $K --rays primary --no-baseline --json > $OUT/noinit_$s.json 2>>$LOG; echo "exit $?" >> $LOG
done
timeout 100 $R bench .carry/bunny.obj --fill --kernel $K,subgroup+split=0+unchecked,subgroup+split=0+noinit+unchecked --rays primary,shadow,diffuse --no-baseline --json > $OUT/noinit_fill_bunny.json 2>>$LOG
timeout 100 $R bench .carry/bunny.obj --fill --kernel single+unchecked,single+noinit+unchecked,subgroup+split=0+noinit+unchecked --rays primary --precision robust --no-baseline --json > $OUT/noinit_robust_fill.json 2>>$LOG
cd $OUT && tar czf results.tgz *.json *.txt && find . -maxdepth 1 -type f ! -name results.tgz -delete

#!/usr/bin/env bash
# One H100 session: adapter info, PEERS inputs made here, raypack bench on each, all JSON to $OUT.
set -u
for f in .gl/*.deb; do dpkg -x $f / >/dev/null 2>&1; done; ldconfig
export VK_DRIVER_FILES=/usr/local/nvidia/share/vulkan/icd.d/nvidia_icd.json
R=./.carry/raypack
LOG=$OUT/log.txt
nvidia-smi --query-gpu=name,driver_version,clocks.sm,clocks.max.sm --format=csv > $OUT/info.txt 2>&1
nproc >> $OUT/info.txt; $R info .carry/bunny.obj >> $OUT/info.txt 2>&1
D=/tmp/peers; mkdir -p $D
gen() { python3 .carry/scene.py --obj .carry/bunny.obj --copies $1 --size 1024 --rays $2 --dump $D/$2$1 >/dev/null 2>>$LOG; }
for c in 1 16 64; do gen $c camera; gen $c random; done
for s in camera1 random1 camera16 random16 camera64 random64; do
  echo "== $s $(date +%T)" >> $LOG
  case $s in camera1) rays=primary,shadow,ao,diffuse;; *) rays=primary;; esac
  timeout 70 $R bench raw:$D/$s --kernel single,packet,packet-wg --rays $rays --json > $OUT/bench_$s.json 2>>$LOG
  echo "exit $?" >> $LOG
done
echo "== verify $(date +%T)" >> $LOG
timeout 60 $R verify raw:$D/camera1 >> $OUT/info.txt 2>&1; echo "verify exit $?" >> $OUT/info.txt
echo "== done $(date +%T)" >> $LOG

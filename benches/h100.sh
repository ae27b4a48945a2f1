#!/usr/bin/env bash
# One H100 session (run from the repo root on the device machine, with .gl/ holding the Debian
# debs libvulkan1 libegl1 libglvnd0 libopengl0 libgl1 libglx0 libgles2 and .carry/ holding the
# release binary, shared/peers/scene.py and the bunny OBJ as bunny.obj): adapter info, PEERS inputs made here, raypack bench on each, all JSON to $OUT.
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

# Second call of 2026-12-13 (robust precision, framed bunny with packet sizes 64 and 32, 12.7M copies):
# R=./.carry/raypack; D=/tmp/peers
# for s in camera1 camera64; do $R bench raw:$D/$s --kernel single,packet --rays primary --precision robust --no-baseline --json > $OUT/robust_$s.json; done
# $R bench .carry/bunny.obj --fill --kernel single,packet,packet-wg --rays primary,shadow,ao --no-baseline --json > $OUT/fill_bunny64.json
# $R bench .carry/bunny.obj --fill --packet-size 32 --kernel single,packet,packet-wg --rays primary,shadow --no-baseline --json > $OUT/fill_bunny32.json
# $R bench "gen:copies:src=.carry/bunny.obj,tris=12700000" --fill --kernel single,packet --rays primary,shadow --json > $OUT/copies12m.json

#!/usr/bin/env bash
# Session 2, call 8: subgroup packets splitting at 75 / 100 % active lanes vs single rays.
set -u
for f in .gl/*.deb; do dpkg -x $f / >/dev/null 2>&1; done; ldconfig
export VK_DRIVER_FILES=/usr/local/nvidia/share/vulkan/icd.d/nvidia_icd.json
R=./.carry/raypack; LOG=$OUT/log.txt; D=/tmp/peers; mkdir -p $D
gen() { python3 .carry/scene.py --obj .carry/bunny.obj --copies $1 --size 1024 --rays $2 --dump $D/$2$1 >/dev/null 2>>$LOG; }
gen 1 camera & gen 16 camera & gen 64 camera & gen 1 random & gen 64 random & wait
K=single+unchecked,subgroup+unchecked,subgroup+split=75+unchecked,subgroup+split=100+unchecked
for s in camera1 camera16 camera64 random1 random64; do
  timeout 60 $R bench raw:$D/$s --kernel $K --rays primary --no-baseline --json > $OUT/split_$s.json 2>>$LOG
done
timeout 60 $R bench .carry/bunny.obj --fill --kernel $K --rays primary,shadow,diffuse --no-baseline --json > $OUT/split_fill_bunny.json 2>>$LOG
cd $OUT && tar czf results.tgz *.json *.txt && find . -maxdepth 1 -type f ! -name results.tgz -delete

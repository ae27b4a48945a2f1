#!/usr/bin/env bash
# Session 3, call 3 (slimmed to fit the last 290 s of device time): the PEERS table on the H100 (uninitialised stack default, subgroup
# packets with the octant split, the 4-wide kernel).
set -u
for f in .gl/*.deb; do dpkg -x $f / >/dev/null 2>&1; done; ldconfig
export VK_DRIVER_FILES=/usr/local/nvidia/share/vulkan/icd.d/nvidia_icd.json
R=./.carry/raypack; LOG=$OUT/log.txt; D=/tmp/peers; mkdir -p $D
nvidia-smi --query-gpu=name,driver_version,clocks.sm,clocks.max.sm --format=csv > $OUT/info.txt 2>&1
pack() { (cd $OUT && tar czf results.tgz.part *.json *.txt && mv results.tgz.part results.tgz); }
gen() { python3 .carry/scene.py --obj .carry/bunny.obj --copies $1 --size 1024 --rays $2 --dump $D/$2$1 >/dev/null 2>>$LOG; }
for c in 1 16 64; do gen $c camera & gen $c random & done; wait
K=plain,single,single+unchecked,subgroup+unchecked,wide+unchecked
for s in camera1 random1 camera16 random16 camera64 random64; do
  echo "== $s $(date +%T)" >> $LOG
  timeout 100 $R bench raw:$D/$s --kernel $K --rays primary --no-baseline --json > $OUT/bench_$s.json 2>>$LOG; echo "exit $?" >> $LOG
  pack
done
timeout 100 $R bench .carry/bunny.obj --fill --kernel $K,subgroup+split=0+unchecked --rays primary --no-baseline --json > $OUT/fill_bunny.json 2>>$LOG
echo "== done $(date +%T)" >> $LOG
pack && cd $OUT && find . -maxdepth 1 -type f ! -name results.tgz -delete

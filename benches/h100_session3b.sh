#!/usr/bin/env bash
# Session 3, call 2: the 4-wide BVH kernel (wide) against single (uninitialised stack now
# default); the PEERS inputs, the paper's results table and the large models with the new kernels.
set -u
for f in .gl/*.deb; do dpkg -x $f / >/dev/null 2>&1; done; ldconfig
export VK_DRIVER_FILES=/usr/local/nvidia/share/vulkan/icd.d/nvidia_icd.json
R=./.carry/raypack; LOG=$OUT/log.txt; D=/tmp/peers; mkdir -p $D
nvidia-smi --query-gpu=name,driver_version,clocks.sm,clocks.max.sm --format=csv > $OUT/info.txt 2>&1
# Packed after every part, so that a run cut short still brings back what it measured.
pack() { (cd $OUT && tar czf results.tgz.part *.json *.txt && mv results.tgz.part results.tgz); }
gen() { python3 .carry/scene.py --obj .carry/bunny.obj --copies $1 --size 1024 --rays $2 --dump $D/$2$1 >/dev/null 2>>$LOG; }
for c in 1 16 64; do gen $c camera & gen $c random & done; gen 256 camera & wait
K=plain,single+unchecked,wide+unchecked,single,wide,subgroup+unchecked,single+zerofill+unchecked,wide+nodist+unchecked,single+wg=32+unchecked,single+wg=128+unchecked,wide+wg=32+unchecked,wide+wg=128+unchecked
for s in camera1 camera16 camera64 camera256 random1 random16 random64; do
  echo "== $s $(date +%T)" >> $LOG
  RUST_LOG=info timeout 100 $R bench raw:$D/$s --kernel $K --rays primary --no-baseline --json > $OUT/wide_$s.json 2>>$LOG; echo "exit $?" >> $LOG
done
pack
RUST_LOG=info timeout 100 $R bench .carry/bunny.obj --fill --kernel $K --rays primary,shadow,diffuse --no-baseline --json > $OUT/wide_fill_bunny.json 2>>$LOG
pack
PK=plain,single,single+unchecked,wide,wide+unchecked,subgroup+unchecked,packet
for sc in .carry/bunny.obj .carry/scenes/flight_helmet/FlightHelmet.gltf .carry/scenes/2cylinder_engine/2CylinderEngine.glb "gen:copies:src=.carry/bunny.obj,tris=282000" "gen:copies:src=.carry/bunny.obj,tris=2100000" "gen:copies:src=.carry/bunny.obj,tris=12700000"; do
  n=$(echo "$sc" | tr -c 'a-zA-Z0-9\n' '_' | tail -c 40)
  echo "== paper $sc $(date +%T)" >> $LOG
  timeout 150 $R bench "$sc" --fill --frames --kernel $PK --rays primary,shadow --no-baseline --json > $OUT/paper_$n.json 2>>$LOG; echo "exit $?" >> $LOG
done
pack
for t in 25000000 50000000 100000000; do
  echo "== large $t $(date +%T)" >> $LOG
  /usr/bin/time -v timeout 200 $R bench "gen:copies:src=.carry/bunny.obj,tris=$t" --fill --kernel plain,single,single+unchecked,wide+unchecked --rays primary,shadow --no-baseline --json > $OUT/large_$t.json 2>>$LOG; echo "exit $?" >> $LOG
done
echo "== done $(date +%T)" >> $LOG
pack && cd $OUT && find . -maxdepth 1 -type f ! -name results.tgz -delete

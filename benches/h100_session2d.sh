#!/usr/bin/env bash
# Session 2, call 4: exact stack sizes, 200 ms warm-up, final PEERS table, paper table, large models, tradeoff.
set -u
for f in .gl/*.deb; do dpkg -x $f / >/dev/null 2>&1; done; ldconfig
export VK_DRIVER_FILES=/usr/local/nvidia/share/vulkan/icd.d/nvidia_icd.json
R=./.carry/raypack
LOG=$OUT/log.txt
nvidia-smi --query-gpu=name,driver_version,clocks.sm,clocks.max.sm --format=csv > $OUT/info.txt 2>&1
D=/tmp/peers; mkdir -p $D
gen() { python3 .carry/scene.py --obj .carry/bunny.obj --copies $1 --size 1024 --rays $2 --dump $D/$2$1 >/dev/null 2>>$LOG; }
part_a() {
for c in 1 16 64; do gen $c camera & gen $c random & done; gen 256 camera & wait
K=plain,single+stack=32,single,single+unchecked,single+nodist,single+nodist+unchecked,subgroup,subgroup+unchecked,subgroup+nodist+unchecked,subgroup+split=50+unchecked,auto
for s in camera1 random1 camera16 random16 camera64 random64 camera256; do
  echo "== $s $(date +%T)" >> $LOG
  timeout 100 $R bench raw:$D/$s --kernel $K --rays primary --json > $OUT/bench_$s.json 2>>$LOG; echo "exit $?" >> $LOG
done
timeout 100 $R bench .carry/bunny.obj --fill --kernel $K,packet --rays primary,shadow,ao,diffuse,invalid --no-baseline --json > $OUT/fill_bunny.json 2>>$LOG
timeout 100 $R bench .carry/bunny.obj --fill --packet-size 32 --kernel subgroup+split=0,packet --rays primary --no-baseline --json > $OUT/fill_bunny32.json 2>>$LOG
for s in camera1 random64; do
timeout 100 $R bench raw:$D/$s --kernel plain,single,single+unchecked --rays primary --precision robust --no-baseline --json > $OUT/robust_$s.json 2>>$LOG
timeout 100 $R bench raw:$D/$s --kernel plain,single,single+unchecked --rays primary --precision watertight --no-baseline --json > $OUT/watertight_$s.json 2>>$LOG
done
}
part_b() {
PK=plain,single,single+unchecked,subgroup+unchecked,packet
for sc in .carry/bunny.obj .carry/scenes/flight_helmet/FlightHelmet.gltf .carry/scenes/2cylinder_engine/2CylinderEngine.glb "gen:copies:src=.carry/bunny.obj,tris=282000" "gen:copies:src=.carry/bunny.obj,tris=2100000" "gen:copies:src=.carry/bunny.obj,tris=12700000"; do
  n=$(echo "$sc" | tr -c 'a-zA-Z0-9\n' '_' | tail -c 40)
  echo "== paper $sc $(date +%T)" >> $LOG
  timeout 150 $R bench "$sc" --fill --frames --kernel $PK --rays primary,shadow --no-baseline --json > $OUT/paper_$n.json 2>>$LOG; echo "exit $?" >> $LOG
done
}
part_c() {
for t in 25000000 50000000 100000000; do
  echo "== large $t $(date +%T)" >> $LOG
  /usr/bin/time -v timeout 200 $R bench "gen:copies:src=.carry/bunny.obj,tris=$t" --fill --kernel plain,single,single+unchecked,single+nodist+unchecked --rays primary,shadow --no-baseline --json > $OUT/large_$t.json 2>>$LOG; echo "exit $?" >> $LOG
done
}
part_d() {
echo "== tradeoff $(date +%T)" >> $LOG
timeout 200 $R tradeoff .carry/bunny.obj -o $OUT/tradeoff --size 1024 --rays 1048576 > $OUT/tradeoff.txt 2>>$LOG; echo "exit $?" >> $LOG
}
for part in "$@"; do part_$part; done
echo "== done $(date +%T)" >> $LOG
cd $OUT && tar czf results.tgz *.json *.txt $(ls -d tradeoff 2>/dev/null) && find . -maxdepth 1 -type f ! -name results.tgz -delete; rm -rf tradeoff

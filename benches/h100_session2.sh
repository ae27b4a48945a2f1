#!/usr/bin/env bash
# Session 2, call 1: kernel variants on the PEERS inputs (all in one run, same card).
set -u
for f in .gl/*.deb; do dpkg -x $f / >/dev/null 2>&1; done; ldconfig
export VK_DRIVER_FILES=/usr/local/nvidia/share/vulkan/icd.d/nvidia_icd.json
R=./.carry/raypack
LOG=$OUT/log.txt
nvidia-smi --query-gpu=name,driver_version,clocks.sm,clocks.max.sm --format=csv > $OUT/info.txt 2>&1
part_a() {
D=/tmp/peers; mkdir -p $D
gen() { python3 .carry/scene.py --obj .carry/bunny.obj --copies $1 --size 1024 --rays $2 --dump $D/$2$1 >/dev/null 2>>$LOG; }
for c in 1 16 64; do gen $c camera & gen $c random & done; wait
K=plain,plain+stack=64,plain+stack=128,single,single+stack=128,single+fastbox,single+fastbox+unchecked,subgroup+split=0,subgroup+split=0+wg=32,subgroup+fastbox+unchecked,packet+wg=32
for s in camera1 random1 camera16 camera64 random64; do
  echo "== $s $(date +%T)" >> $LOG
  timeout 120 $R bench raw:$D/$s --kernel $K --rays primary --no-baseline --json > $OUT/bench_$s.json 2>>$LOG
  echo "exit $?" >> $LOG
done
echo "== fill $(date +%T)" >> $LOG
timeout 120 $R bench .carry/bunny.obj --fill --kernel $K,packet --rays primary,shadow,diffuse --no-baseline --json > $OUT/fill_bunny.json 2>>$LOG
echo "== robust $(date +%T)" >> $LOG
timeout 100 $R bench raw:$D/camera1 --kernel plain,single,single+unchecked,subgroup --rays primary --precision robust --no-baseline --json > $OUT/robust_camera1.json 2>>$LOG
timeout 100 $R bench raw:$D/random64 --kernel plain,single,single+unchecked,subgroup --rays primary --precision robust --no-baseline --json > $OUT/robust_random64.json 2>>$LOG
}
part_b() {
echo "== paper $(date +%T)" >> $LOG
PK=plain,single+fastbox+unchecked,subgroup+fastbox+unchecked,packet
for sc in .carry/bunny.obj .carry/scenes/flight_helmet/FlightHelmet.gltf .carry/scenes/2cylinder_engine/2CylinderEngine.glb "gen:copies:src=.carry/bunny.obj,tris=282000" "gen:copies:src=.carry/bunny.obj,tris=2100000" "gen:copies:src=.carry/bunny.obj,tris=12700000"; do
  n=$(echo "$sc" | tr -c 'a-zA-Z0-9\n' '_' | tail -c 40)
  echo "== paper $sc $(date +%T)" >> $LOG
  timeout 150 $R bench "$sc" --fill --frames --kernel $PK --rays primary,shadow --no-baseline --json > $OUT/paper_$n.json 2>>$LOG
  echo "exit $?" >> $LOG
done
echo "== animate $(date +%T)" >> $LOG
for u in auto refit rebuild; do
timeout 120 $R animate .carry/scenes/brain_stem/BrainStem.gltf --copies 17 --frames 20 --size 1024 --shading lambert --backend gpu --update $u -o /tmp/frames_$u --json $OUT/anim17_$u.json > $OUT/anim17_$u.txt 2>>$LOG
echo "exit $?" >> $LOG
done
}
for part in "$@"; do part_$part; done
echo "== done $(date +%T)" >> $LOG
python3 - <<'PY' > $OUT/summary.txt
import json,glob,os
for f in sorted(glob.glob(os.environ['OUT']+'/*.json')):
    try: d=json.load(open(f))
    except Exception as e: print(f, 'bad', e); continue
    print('##', os.path.basename(f), d['scene'], d['triangles'], d['device'])
    for r in d['results']:
        print(f"{r['kernel']:<28} {r['ray_type']:<8} {r['mrays_per_s']:9.1f} hits {r['hits']:8d} sumt {r['sum_t']:14.3f} bad {r['mismatches_vs_cpu']}")
    for r in d.get('frames',[]):
        print(f"frame {r['kernel']:<22} {r['shading']:<8} {r['fps_gpu'] or 0:9.1f} FPS gpu {r['gpu_ms'] or 0:.3f} ms wall {r['wall_ms']:.3f} hit {r['hit_fraction']:.2f}")
PY
cd $OUT && tar czf results.tgz *.json *.txt && find . -maxdepth 1 -type f ! -name results.tgz ! -name summary.txt -delete

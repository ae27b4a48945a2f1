#!/usr/bin/env bash
# The benchmark entry point: makes a suite's inputs, runs it with the given raypack binary,
# writes one JSON record per command (the exact command, its exit code, its output) into
# DIR/<date>-<card>/ (DIR: --out), and regenerates the suite's tables in README.md and benches/RESULTS.md
# with benches/summarize.py. Everything it needs comes from its arguments.
set -euo pipefail

usage() {
    cat <<'EOF'
usage: benches/run.sh --suite peers|paper|scale|build|anim|instances|path --bin PATH --out DIR --scenes DIR
                      [--quick] [--warp] [--kernels LIST] [--inputs DIR [--inputs-only]] [--card NAME]
                      [--sizes N,N,...] [--copies N,N,...] [--docs FILE,FILE | --no-docs]
                      [-- EXTRA BENCH ARGS...]

  --suite    peers: raypack (and Warp with --warp) on the peers' exact triangles and rays
             paper: the paper's results table, frames per second at 1024²
             scale: framed bunny copies from 12.7M to 100M triangles (GPU memory, throughput)
             build: `raypack bvh --compare` on every scene and on 1M / 10M generated triangles
             anim:  refit vs rebuild vs auto over the animated scenes (`raypack animate`)
             instances: flattened vs instanced, the same rays (`raypack bench --instanced`) on
                    2CylinderEngine, CesiumMilkTruck and 1,000 bunnies (69M placed triangles),
                    and the top level's per-frame update of the moving instances
             path:  path-traced frames (`raypack bench --path`), samples/s and Mrays/s over all
                    bounces at 1024², 64 spp, on gen:cornell and gen:cornell:bunny=BUNNY
  --bin      the raypack binary (e.g. target/release/raypack)
  --out      results folder; records go to DIR/<date>-<card>[-quick]/
  --scenes   the scene folder (stanford_bunny/, flight_helmet/, ...: see the README)
  --quick    small sizes (checks the pipeline; the numbers are no measurement)
  --warp     peers: also time NVIDIA Warp (pip install warp-lang) on the same inputs;
             also on with RAYPACK_BENCH_WARP=1
  --kernels  raypack kernels, comma-separated (default: per suite)
  --inputs   where generated inputs are made and reused (default: a temporary folder)
  --inputs-only  make the inputs in --inputs and stop (e.g. in the background while other
             things are set up; the peers' largest input takes a minute)
  --sizes    scale: the triangle counts, comma-separated (default 12.7M, 25M, 35M, 50M, 100M)
  --copies   peers: camera inputs of these bunny copies only, no random ones (default camera
             1, 16, 64, 256 and random 1, 16, 64); e.g. 360,720,1440 for 25M, 50M and 100M
  --card     name of the card for the folder and tables (default: from `raypack info`)
  --docs     documents whose tables are regenerated (default: README.md and
             benches/RESULTS.md, except with --quick); --no-docs: none
  -- ARGS    passed to every `raypack bench` (scale: a variant, e.g. -- --max-chunk-bytes N)
EOF
}

die() { echo "run.sh: $*" >&2; exit 2; }
abspath() { (cd "$(dirname "$1")" && printf '%s/%s\n' "$(pwd -P)" "$(basename "$1")"); }

INPUTS_ONLY=0 SUITE= BIN= RESULTS_DIR= SCENES= QUICK=0 WARP=${RAYPACK_BENCH_WARP:-0} KERNELS= INPUTS= CARD= DOCS=default SIZES_ARG= COPIES_ARG=
EXTRA=()
while [ $# -gt 0 ]; do
    case $1 in
        --suite) SUITE=${2:?--suite needs a value}; shift 2 ;;
        --bin) BIN=${2:?--bin needs a path}; shift 2 ;;
        --out) RESULTS_DIR=${2:?--out needs a folder}; shift 2 ;;
        --scenes) SCENES=${2:?--scenes needs a folder}; shift 2 ;;
        --quick) QUICK=1; shift ;;
        --warp) WARP=1; shift ;;
        --kernels) KERNELS=${2:?--kernels needs a list}; shift 2 ;;
        --inputs) INPUTS=${2:?--inputs needs a folder}; shift 2 ;;
        --inputs-only) INPUTS_ONLY=1; shift ;;
        --card) CARD=${2:?--card needs a name}; shift 2 ;;
        --sizes) SIZES_ARG=${2:?--sizes needs a list}; shift 2 ;;
        --copies) COPIES_ARG=${2:?--copies needs a list}; shift 2 ;;
        --docs) DOCS=${2:?--docs needs files}; shift 2 ;;
        --no-docs) DOCS=; shift ;;
        -h|--help) usage; exit 0 ;;
        --) shift; EXTRA=("$@"); break ;;
        *) usage >&2; die "unknown argument '$1'" ;;
    esac
done
case $SUITE in peers|paper|scale|build|anim|instances|path) ;; "") usage >&2; die "--suite is required" ;;
    *) die "unknown suite '$SUITE': use peers, paper, scale, build, anim, instances or path" ;; esac
[ -n "$BIN" ] || die "--bin is required (the raypack binary)"
[ -x "$BIN" ] || die "--bin $BIN is not an executable file"
[ -n "$RESULTS_DIR" ] || [ "$INPUTS_ONLY" = 1 ] || die "--out is required (the results folder)"
[ "$INPUTS_ONLY" = 0 ] || [ -n "$INPUTS" ] || die "--inputs-only needs --inputs DIR"
[ -n "$SCENES" ] || die "--scenes is required (the scene folder; the README says where to get it)"
[ -d "$SCENES" ] || die "--scenes $SCENES is not a folder"
command -v python3 >/dev/null || die "python3 is needed (benches/summarize.py)"

HERE=$(cd "$(dirname "$0")" && pwd -P)
ROOT=$(dirname "$HERE")
SUMMARIZE=$HERE/summarize.py
BIN=$(abspath "$BIN")
SCENES=$(cd "$SCENES" && pwd -P)
SCRATCH=$(mktemp -d)
trap 'rm -rf "$SCRATCH"' EXIT
if [ "$INPUTS_ONLY" = 1 ]; then
    [ "$SUITE" = peers ] || { echo "run.sh: the $SUITE suite makes its inputs as it runs" >&2; exit 0; }
    RESULTS_DIR=$SCRATCH/results CARD=${CARD:-none}
fi
mkdir -p "$RESULTS_DIR"
RESULTS_DIR=$(cd "$RESULTS_DIR" && pwd -P)
if [ -z "$INPUTS" ]; then INPUTS=$SCRATCH/inputs; fi
mkdir -p "$INPUTS"
INPUTS=$(cd "$INPUTS" && pwd -P)
BUNNY=$SCENES/stanford_bunny/stanford-bunny.obj
[ -f "$BUNNY" ] || die "$BUNNY is missing: --scenes must hold stanford_bunny/stanford-bunny.obj"

slug() { tr 'A-Z' 'a-z' <<<"$1" | sed -e 's/([^)]*)//g; s/[^a-z0-9]\{1,\}/-/g; s/^-//; s/-$//'; }
if [ -z "$CARD" ]; then
    case $SUITE in
        build|anim)
            cpu=$(sed -n 's/^model name[[:space:]]*: *//p' /proc/cpuinfo 2>/dev/null | head -n1)
            CARD="${cpu:-$(uname -m)}, $(getconf _NPROCESSORS_ONLN) cores" ;;
        *)
            CARD=$("$BIN" info 2>/dev/null | sed -n 's/^adapter: *//p' | head -n1)
            [ -n "$CARD" ] || die "no GPU adapter: \`$BIN info\` names none (the $SUITE suite traces on the GPU)" ;;
    esac
fi
FOLDER=$(date +%F)-$(slug "$CARD")
[ "$QUICK" = 1 ] && FOLDER+=-quick
RUNDIR=$RESULTS_DIR/$FOLDER
mkdir -p "$RUNDIR"

# A variant (extra bench arguments) is recorded beside the default run, not over it.
VARIANT=
if [ ${#EXTRA[@]} -gt 0 ]; then VARIANT=$(slug "${EXTRA[*]}"); fi

INVOCATION="benches/run.sh --suite $SUITE --bin raypack --out \$RESULTS --scenes \$SCENES"
[ "$QUICK" = 1 ] && INVOCATION+=" --quick"
[ "$WARP" = 1 ] && [ "$SUITE" = peers ] && INVOCATION+=" --warp"
[ -n "$KERNELS" ] && INVOCATION+=" --kernels $KERNELS"
[ -n "$SIZES_ARG" ] && INVOCATION+=" --sizes $SIZES_ARG"
[ -n "$COPIES_ARG" ] && INVOCATION+=" --copies $COPIES_ARG"
[ ${#EXTRA[@]} -gt 0 ] && INVOCATION+=" -- ${EXTRA[*]}"

FAILED=()
# record NAME [--param K=V]... [--file F] -- COMMAND...: runs COMMAND, whose JSON is its standard
# output (or the file F), and writes RUNDIR/NAME.json.
record() {
    local name=$1; shift
    local params=() file=
    while [ "$1" != -- ]; do
        case $1 in
            --param) params+=(--param "$2"); shift 2 ;;
            --file) file=$2; shift 2 ;;
            *) die "record: unknown option $1" ;;
        esac
    done
    shift
    [ -n "$VARIANT" ] && { name+="-$VARIANT"; params+=(--param "variant=$VARIANT" --param "extra=${EXTRA[*]}"); }
    echo "[$SUITE] $name: $*" | sed -e "s#$INPUTS#\$INPUTS#g; s#$SCRATCH#\$SCRATCH#g" \
        -e "s#$SCENES#\$SCENES#g; s#$RESULTS_DIR#\$RESULTS#g; s#$BIN#raypack#g" >&2
    local rc=0 t0 t1
    t0=$(date +%s%N)
    "$@" >"$SCRATCH/stdout" 2>"$SCRATCH/stderr" || rc=$?
    t1=$(date +%s%N)
    if [ "$rc" != 0 ]; then
        FAILED+=("$name (exit $rc)")
        tail -n 5 "$SCRATCH/stderr" >&2
    fi
    local source=(--stdout "$SCRATCH/stdout")
    [ -n "$file" ] && source=(--file "$file")
    python3 "$SUMMARIZE" record --out "$RUNDIR/$name.json" --suite "$SUITE" "${params[@]}" \
        --rc "$rc" --wall-ms "$(( (t1 - t0) / 1000000 ))" --stderr "$SCRATCH/stderr" \
        "${source[@]}" --card "$CARD" \
        --invocation "$INVOCATION" --subst "$BIN=raypack" --subst "$SCENES=\$SCENES" \
        --subst "$INPUTS=\$INPUTS" --subst "$SCRATCH=\$SCRATCH" --subst "$RESULTS_DIR=\$RESULTS" \
        --subst "$HERE=benches" -- "$@"
}

python3 "$SUMMARIZE" clean "$RUNDIR" --suite "$SUITE" --variant "$VARIANT"
START=$(date +%s)

case $SUITE in
peers)
    command -v python3 >/dev/null && python3 -c 'import numpy' 2>/dev/null \
        || die "the peers inputs need numpy (pip install numpy)"
    if [ "$QUICK" = 1 ]; then SIZE=128; CAMERA="1 16"; RANDOM_COPIES="1"; T=(--warmup 1 --repeats 3)
    else SIZE=1024; CAMERA="1 16 64 256"; RANDOM_COPIES="1 16 64"; T=(); fi
    [ -n "$COPIES_ARG" ] && { CAMERA=${COPIES_ARG//,/ }; RANDOM_COPIES=; }
    K=${KERNELS:-plain,single,single+unchecked,subgroup,subgroup+unchecked,packet,packet-wg,wide,wide+unchecked}
    if [ "$WARP" = 1 ] && ! python3 -c 'import warp' 2>/dev/null; then
        echo "run.sh: --warp: python3 cannot import warp (pip install warp-lang); running raypack only" >&2
        WARP=0
    fi
    # The peers' inputs, made by benches/peers/scene.py, in parallel; a finished dump is reused.
    dumps=()
    for c in $CAMERA; do dumps+=("camera $c"); done
    for c in $RANDOM_COPIES; do dumps+=("random $c"); done
    for d in "${dumps[@]}"; do
        set -- $d
        dir=$INPUTS/peers-$SIZE/$1$2
        if [ ! -f "$dir/done" ]; then
            ( python3 "$HERE/peers/scene.py" --obj "$BUNNY" --copies "$2" --size "$SIZE" --rays "$1" \
                --dump "$dir" >/dev/null && touch "$dir/done" ) &
        fi
    done
    wait
    if [ "$INPUTS_ONLY" = 1 ]; then echo "[peers] inputs in $INPUTS/peers-$SIZE" >&2; exit 0; fi
    order=0
    for d in "${dumps[@]}"; do
        set -- $d
        dir=$INPUTS/peers-$SIZE/$1$2
        [ -f "$dir/done" ] || die "making the input $dir failed"
        order=$((order + 1))
        p=(--param "kind=$1" --param "copies=$2" --param "size=$SIZE" --param "order=$order")
        record "peers-$1$2" "${p[@]}" --param tool=raypack -- \
            "$BIN" bench "raw:$dir" --rays primary --kernel "$K" --no-baseline --json "${T[@]}" "${EXTRA[@]}"
        if [ "$WARP" = 1 ]; then
            record "peers-warp-$1$2" "${p[@]}" --param tool=warp -- python3 "$HERE/peers/warp.py" "$dir"
        fi
    done
    ;;
paper)
    K=${KERNELS:-plain,single,single+unchecked,subgroup+unchecked,wide+unchecked,packet}
    if [ "$QUICK" = 1 ]; then
        # Packets cost ~1 s a frame on a CPU driver: the quick run keeps to three kernels.
        K=${KERNELS:-plain,single,subgroup+unchecked}
        SIZE=96; T=(--warmup 1 --repeats 3)
        scenes=("bunny|$BUNNY|" "bunny copies, 100K|gen:copies:src=$BUNNY,tris=100000|")
    else
        SIZE=1024; T=()
        scenes=("bunny|$BUNNY|"
                "FlightHelmet|$SCENES/flight_helmet/FlightHelmet.gltf|"
                "2CylinderEngine|$SCENES/2cylinder_engine/2CylinderEngine.glb|"
                "bunny copies, 282K|gen:copies:src=$BUNNY,tris=282000|conference"
                "bunny copies, 2.1M|gen:copies:src=$BUNNY,tris=2100000|soda"
                "bunny copies, 12.7M|gen:copies:src=$BUNNY,tris=12700000|powerplant")
    fi
    order=0
    for s in "${scenes[@]}"; do
        IFS='|' read -r label spec paper <<<"$s"
        order=$((order + 1))
        record "paper-$(slug "$label")" --param "label=$label" --param "paper=$paper" \
            --param "size=$SIZE" --param "order=$order" -- \
            "$BIN" bench "$spec" --fill --frames --size "$SIZE" --kernel "$K" --rays primary,shadow \
            --no-baseline --json "${T[@]}" "${EXTRA[@]}"
    done
    ;;
scale)
    K=${KERNELS:-single,single+unchecked}
    if [ "$QUICK" = 1 ]; then SIZES="100000 300000"; REPEATS=2; T=(--size 128 --warmup 1 --repeats 3)
    else SIZES="12700000 25000000 35000000 50000000 100000000"; REPEATS=5; T=(); fi
    [ -n "$SIZES_ARG" ] && SIZES=${SIZES_ARG//,/ }
    # Interleaved repeats: the kernel list REPEATS times over, in one process (one build).
    KR=$K; for _ in $(seq 2 "$REPEATS"); do KR+=",$K"; done
    order=0
    for t in $SIZES; do
        order=$((order + 1))
        record "scale-$t" --param "tris=$t" --param "size=${T[1]:-1024}" --param "order=$order" -- \
            "$BIN" bench "gen:copies:src=$BUNNY,tris=$t" --fill --kernel "$KR" --rays primary,shadow \
            --no-baseline --json "${T[@]}" "${EXTRA[@]}"
    done
    ;;
build)
    if [ "$QUICK" = 1 ]; then R=1; GEN="1000000"; else R=5; GEN="1000000 10000000"; fi
    order=0
    for f in "$SCENES"/*/*.obj "$SCENES"/*/*.gltf "$SCENES"/*/*.glb; do
        [ -f "$f" ] || continue
        order=$((order + 1))
        name=$(basename "${f%.*}")
        record "build-$(slug "$name")" --param "label=$name" --param "order=$order" -- \
            "$BIN" bvh "$f" --compare --json --repeats "$R"
    done
    for t in $GEN; do
        order=$((order + 1))
        label="\`gen:copies\` bunny, $((t / 1000000))M"
        record "build-copies-$t" --param "label=$label" --param "order=$order" -- \
            "$BIN" bvh "gen:copies:src=$BUNNY,tris=$t" --compare --json --repeats 1
    done
    ;;
anim)
    if [ "$QUICK" = 1 ]; then F=(--frames 8); FX=(--copies 3 --frames 4); RF=(--frames 4 --size 64x64); else
        F=(); FX=(--copies 17 --frames 30); RF=(--frames 60 --size 256x256); fi
    anims=("cesium_man|CesiumMan|cesium_man/CesiumMan.gltf|"
           "brain_stem|BrainStem|brain_stem/BrainStem.gltf|"
           "fox_survey|Fox (Survey)|fox/Fox.glb|--animation Survey"
           "fox_walk|Fox (Walk)|fox/Fox.glb|--animation Walk"
           "fox_run|Fox (Run)|fox/Fox.glb|--animation Run"
           "cesium_milk_truck|CesiumMilkTruck|cesium_milk_truck/CesiumMilkTruck.gltf|"
           "animated_morph_sphere|AnimatedMorphSphere|animated_morph_sphere/AnimatedMorphSphere.gltf|")
    order=0
    for a in "${anims[@]}"; do
        IFS='|' read -r name label file extra <<<"$a"
        order=$((order + 1))
        # shellcheck disable=SC2086 # $extra is a flag and its value
        record "anim-$name" --param "label=$label" --param "order=$order" --param "plot=anim-$name.png" \
            --file "$SCRATCH/$name.json" -- \
            "$BIN" animate "$SCENES/$file" --compare-updates --update auto:0.2 --no-render \
            --json "$SCRATCH/$name.json" --plot "$RUNDIR/anim-$name.png" -o "$SCRATCH/frames" $extra "${F[@]}"
    done
    order=$((order + 1))
    record anim-brain_stem_copies --param "label=BrainStem × ${FX[1]} copies" --param "order=$order" \
        --param plot=anim-brain_stem_copies.png --file "$SCRATCH/copies.json" -- \
        "$BIN" animate "$SCENES/brain_stem/BrainStem.gltf" --compare-updates --update auto:0.2 \
        --no-render --json "$SCRATCH/copies.json" --plot "$RUNDIR/anim-brain_stem_copies.png" \
        -o "$SCRATCH/frames" "${FX[@]}"
    # Rendered on the CPU: the trace time of the refitted against the rebuilt tree.
    order=$((order + 1))
    record anim-brain_stem_render_cpu --param view=render --param "order=$order" \
        --file "$SCRATCH/render.json" -- \
        "$BIN" animate "$SCENES/brain_stem/BrainStem.gltf" --compare-updates --update auto:0.2 \
        --backend cpu -o "$SCRATCH/frames" --json "$SCRATCH/render.json" "${RF[@]}"
    ;;
instances)
    # One process per scene: both layouts built, uploaded and traced with the same rays.
    if [ "$QUICK" = 1 ]; then SIZE=64; UF=5; T=(--warmup 1 --repeats 3); N=8
    else SIZE=1024; UF=30; T=(); N=1000; fi
    scenes=("2CylinderEngine|$SCENES/2cylinder_engine/2CylinderEngine.glb"
            "CesiumMilkTruck|$SCENES/cesium_milk_truck/CesiumMilkTruck.gltf"
            "bunny × $N|gen:instances:src=$BUNNY,n=$N")
    order=0
    for s in "${scenes[@]}"; do
        IFS='|' read -r label spec <<<"$s"
        order=$((order + 1))
        record "instances-$(slug "$label")" --param "label=$label" --param "size=$SIZE" \
            --param "order=$order" -- \
            "$BIN" bench "$spec" --instanced --fill --size "$SIZE" --rays primary,shadow,diffuse \
            --update-frames "$UF" --json "${T[@]}" "${EXTRA[@]}"
    done
    ;;
path)
    K=${KERNELS:-single,subgroup}
    # Quick: a few seconds on a CPU driver (lavapipe).
    if [ "$QUICK" = 1 ]; then SIZE=32; SPP=2; B=3; T=(--warmup 1 --repeats 2)
    else SIZE=1024; SPP=64; B=16; T=(); fi
    scenes=("Cornell box|gen:cornell" "Cornell box + bunny|gen:cornell:bunny=$BUNNY")
    order=0
    for s in "${scenes[@]}"; do
        IFS='|' read -r label spec <<<"$s"
        order=$((order + 1))
        record "path-$(slug "$label")" --param "label=$label" --param "size=$SIZE" \
            --param "order=$order" -- \
            "$BIN" bench "$spec" --path --size "$SIZE" --spp "$SPP" --max-bounces "$B" \
            --kernel "$K" --json "${T[@]}" "${EXTRA[@]}"
    done
    ;;
esac

echo "[$SUITE] $(( $(date +%s) - START )) s; records in $RUNDIR" >&2
if [ "$DOCS" = default ]; then
    if [ "$QUICK" = 1 ]; then DOCS=; else DOCS=$ROOT/README.md,$HERE/RESULTS.md; fi
fi
if [ -n "$DOCS" ]; then
    IFS=, read -r -a docs <<<"$DOCS"
    python3 "$SUMMARIZE" tables "$RUNDIR" --suite "$SUITE" --docs "${docs[@]}"
else
    for v in summary memory full; do
        python3 "$SUMMARIZE" print "$RUNDIR" --suite "$SUITE" --view "$v" 2>/dev/null || true
    done
fi
if [ ${#FAILED[@]} -gt 0 ]; then
    echo "run.sh: commands that failed (their records keep the exit code): ${FAILED[*]}" >&2
    exit 1
fi

# Fortieth GPU run (one H200, forty-first session): this session's tree against the one before it
# (ab_session_pkg: `git archive 5d2223d usdcloth plugins`, carried), on one GPU machine after the
# wheels' calls (../shared/device/README.md); from the repository root:
# bash benchmarks/results/2026-12-25-h200-session-ab/commands.sh
# Smoke run on the CPU: DEVICE=cpu SIZES=32 SPHERE_SIZES=32 SAMPLES_LIST="cape curtain" with a python3 on PATH.
export WARP_CACHE_PATH=${WARP_CACHE_PATH:-/tmp/warpcache} PYTHONUNBUFFERED=1
R=$PWD; S=$R/benchmarks/mesh_edges_ab; N=$OUT/caches; mkdir -p $N; DEVICE=${DEVICE:-cuda}
SIZES=${SIZES:-64,1024}; SPHERE_SIZES=${SPHERE_SIZES:-64,256}
SAMPLES_LIST=${SAMPLES_LIST:-"hanging_grid cape tablecloth curtain stones flag banner"}
nvidia-smi --query-gpu=name,driver_version --format=csv > $OUT/gpu.txt 2>&1
# The hanging grid and the sphere drape at 10 x 1 (graph), old / new alternating, twice: the
# analytic collision kernel now has two more shapes in its switch.
for D in $R/ab_session_pkg $R $R/ab_session_pkg $R; do
  (cd $D && PYTHONPATH=/tmp/site:$D python3 -m usdcloth bench --scene hanging --sizes $SIZES --substeps 10 --frames 48 \
      --device $DEVICE 2>&1 | grep "^hanging" | sed "s|^|$(basename $D) |") >> $OUT/bench.txt
  (cd $D && PYTHONPATH=/tmp/site:$D python3 -m usdcloth bench --scene sphere --sizes $SPHERE_SIZES --substeps 10 \
      --frames 48 --device $DEVICE 2>&1 | grep "^sphere" | sed "s|^|$(basename $D) |") >> $OUT/bench.txt
done
# The same points on the GPU, old and new (the banner starts with its float's velocity now: not the same).
for t in old new; do D=$R; [ $t = old ] && D=$R/ab_session_pkg
  for s in $SAMPLES_LIST; do
    (cd $D && PYTHONPATH=/tmp/site:$D python3 -m usdcloth simulate $R/samples/$s.usda -o $N/${t}_$s.usdc \
      --device $DEVICE 2>&1 | tail -1 | sed "s/^/$t $s: /" >> $OUT/samples.txt)
  done
done
PYTHONPATH=/tmp/site python3 $S/points_compare.py $N $SAMPLES_LIST > $OUT/points_compared.txt 2>&1
rm -rf $N
# The new sample on the device: colliders of two radii.
PYTHONPATH=/tmp/site:$R python3 -m usdcloth simulate $R/samples/cones.usda -o /tmp/cones.usdc --device $DEVICE \
    --metrics $OUT/cones_metrics.json 2>&1 | tail -1 > $OUT/cones.txt
cat $OUT/bench.txt $OUT/samples.txt $OUT/points_compared.txt $OUT/cones.txt

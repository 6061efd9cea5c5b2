# Thirty-eighth GPU run (one H100, fortieth session): this session's tree against the one before it
# (ab_session_pkg: `git archive a820b07 usdcloth plugins`, carried), on one GPU machine after the
# wheels' calls (../shared/device/README.md); from the repository root:
# bash benchmarks/results/2026-12-25-h100-session-ab/commands.sh
# Smoke run on the CPU: DEVICE=cpu SIZES=32 SAMPLES_LIST="cape wave" with a python3 on PATH.
export WARP_CACHE_PATH=${WARP_CACHE_PATH:-/tmp/warpcache} PYTHONUNBUFFERED=1
R=$PWD; S=$R/benchmarks/mesh_edges_ab; N=$OUT/caches; mkdir -p $N; DEVICE=${DEVICE:-cuda}; SIZES=${SIZES:-64,1024}
SAMPLES_LIST=${SAMPLES_LIST:-"hanging_grid cape tablecloth rock wave props roof"}
nvidia-smi --query-gpu=name,driver_version --format=csv > $OUT/gpu.txt 2>&1
# The hanging grid at 10 x 1 (graph), old / new alternating, twice: nothing of this session acts on it.
for D in $R/ab_session_pkg $R $R/ab_session_pkg $R; do
  (cd $D && PYTHONPATH=/tmp/site:$D python3 -m usdcloth bench --scene hanging --sizes $SIZES --substeps 10 --frames 48 \
      --device $DEVICE 2>&1 | grep "^hanging" | sed "s|^|$(basename $D) |") >> $OUT/bench_hanging.txt
done
# The same points on the GPU, old and new: samples with and without colliders.
for t in old new; do D=$R; [ $t = old ] && D=$R/ab_session_pkg
  for s in $SAMPLES_LIST; do
    (cd $D && PYTHONPATH=/tmp/site:$D python3 -m usdcloth simulate $R/samples/$s.usda -o $N/${t}_$s.usdc \
      --device $DEVICE 2>&1 | tail -1 | sed "s/^/$t $s: /" >> $OUT/samples.txt)
  done
done
PYTHONPATH=/tmp/site python3 $S/points_compare.py $N $SAMPLES_LIST > $OUT/points_compared.txt 2>&1
rm -rf $N
# This session's new paths on the device: pins that follow an animation, a UsdSkel-skinned collider.
PYTHONPATH=/tmp/site:$R python3 benchmarks/animated_pins.py --device $DEVICE --out /tmp/animated_pins > $OUT/animated_pins.md 2>&1
PYTHONPATH=/tmp/site:$R python3 benchmarks/skinned_collider.py --device $DEVICE > $OUT/skinned_collider.txt 2>&1
cat $OUT/bench_hanging.txt $OUT/points_compared.txt $OUT/animated_pins.md $OUT/skinned_collider.txt

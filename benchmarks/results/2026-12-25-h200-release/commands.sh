# Forty-third GPU run (forty-second session): pinned points letting go partway (cloth:releaseTime)
# and the velocity update that keeps a kinematic point's motion, against the tree before them
# (ab_session_pkg: `git archive d753a49 usdcloth plugins`, carried), on one GPU machine after the
# wheels' calls (../shared/device/README.md); from the repository root:
# bash benchmarks/results/2026-12-25-h200-release/commands.sh
# Smoke run on the CPU: DEVICE=cpu SIZES=32 SPHERE_SIZES=32 SAMPLES_LIST="cape curtain" DROP_SIZES=24 with a python3 on PATH.
export WARP_CACHE_PATH=${WARP_CACHE_PATH:-/tmp/warpcache} PYTHONUNBUFFERED=1
R=$PWD; S=$R/benchmarks/mesh_edges_ab; N=$OUT/caches; mkdir -p $N; DEVICE=${DEVICE:-cuda}
SIZES=${SIZES:-64,1024}; SPHERE_SIZES=${SPHERE_SIZES:-64,256}; DROP_SIZES=${DROP_SIZES:-24,192}
SAMPLES_LIST=${SAMPLES_LIST:-"hanging_grid cape tablecloth curtain stones flag banner arm"}
nvidia-smi --query-gpu=name,driver_version --format=csv > $OUT/gpu.txt 2>&1
# The hanging grid and the sphere drape at 10 x 1 (graph), old / new alternating, twice: the
# velocity update reads each point's inverse mass now (the last substep's launch; one block's).
for D in $R/ab_session_pkg $R $R/ab_session_pkg $R; do
  (cd $D && PYTHONPATH=/tmp/site:$D python3 -m usdcloth bench --scene hanging --sizes $SIZES --substeps 10 --frames 48 \
      --device $DEVICE 2>&1 | grep "^hanging" | sed "s|^|$(basename $D) |") >> $OUT/bench.txt
  (cd $D && PYTHONPATH=/tmp/site:$D python3 -m usdcloth bench --scene sphere --sizes $SPHERE_SIZES --substeps 10 \
      --frames 48 --device $DEVICE 2>&1 | grep "^sphere" | sed "s|^|$(basename $D) |") >> $OUT/bench.txt
done
# The same points on the GPU, old and new.
for t in old new; do D=$R; [ $t = old ] && D=$R/ab_session_pkg
  for s in $SAMPLES_LIST; do
    (cd $D && PYTHONPATH=/tmp/site:$D python3 -m usdcloth simulate $R/samples/$s.usda -o $N/${t}_$s.usdc \
      --device $DEVICE 2>&1 | tail -1 | sed "s/^/$t $s: /" >> $OUT/samples.txt)
  done
done
PYTHONPATH=/tmp/site python3 $S/points_compare.py $N $SAMPLES_LIST > $OUT/points_compared.txt 2>&1
rm -rf $N
# The new sample on the device, and finer drops: letting go against holding on, device pass against host pass.
PYTHONPATH=/tmp/site:$R python3 -m usdcloth simulate $R/samples/drop.usda -o /tmp/drop.usdc --device $DEVICE \
    --metrics $OUT/drop_metrics.json 2>&1 | tail -1 > $OUT/drop.txt
PYTHONPATH=/tmp/site:$R python3 $R/benchmarks/release_drop.py --sizes $DROP_SIZES --device $DEVICE --out /tmp/drops \
    > $OUT/release_drop.txt 2>&1
cat $OUT/bench.txt $OUT/samples.txt $OUT/points_compared.txt $OUT/drop.txt $OUT/release_drop.txt

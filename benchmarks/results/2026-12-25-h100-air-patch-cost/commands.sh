# Fifty-first GPU run (forty-fourth session): the air as it landed at 5dd8c58 (the drag's tilt over
# 5 cm patches), measured on the GPU where the fiftieth run ran short: the samples without air
# against 9666c13 (ab_session_pkg, carried), the laundry sample, what the air costs a frame and a
# point, and the hanging grid in the wind at more substeps. On one GPU machine after the wheels'
# calls (../shared/device/README.md), from the repository root:
# bash benchmarks/results/2026-12-25-h100-air-patch-cost/commands.sh
# Smoke run on the CPU: DEVICE=cpu SAMPLES_LIST="cape" SIZES=32 HOLD_SIZES=32 FRAMES=12 with a python3 on PATH.
export WARP_CACHE_PATH=${WARP_CACHE_PATH:-/tmp/warpcache} PYTHONUNBUFFERED=1
R=$PWD; S=$R/benchmarks/mesh_edges_ab; N=$OUT/caches; mkdir -p $N; DEVICE=${DEVICE:-cuda}
SAMPLES_LIST=${SAMPLES_LIST:-"hanging_grid cape flag curtain tablecloth panels drop"}
nvidia-smi --query-gpu=name,driver_version --format=csv > $OUT/gpu.txt 2>&1
for t in old new; do D=$R; [ $t = old ] && D=$R/ab_session_pkg
  for s in $SAMPLES_LIST; do
    (cd $D && PYTHONPATH=/tmp/site:$D python3 -m usdcloth simulate $R/samples/$s.usda -o $N/${t}_$s.usdc \
      --device $DEVICE 2>&1 | tail -1 | sed "s/^/$t $s: /" >> $OUT/samples.txt)
  done
done
PYTHONPATH=/tmp/site python3 $S/points_compare.py $N $SAMPLES_LIST > $OUT/points_compared.txt 2>&1
rm -rf $N
PYTHONPATH=/tmp/site:$R python3 -m usdcloth simulate $R/samples/laundry.usda -o /tmp/laundry.usdc --device $DEVICE \
    --metrics $OUT/laundry_metrics.json 2>&1 | tail -1 | sed "s/^/laundry: /" >> $OUT/new_samples.txt
cat $OUT/samples.txt $OUT/points_compared.txt $OUT/new_samples.txt
PYTHONPATH=/tmp/site:$R python3 $R/benchmarks/air_cost.py --sizes ${SIZES:-64,256,1024} --device $DEVICE \
    --out $OUT/air_cost.json 2>&1 | tee $OUT/air_cost.txt
cd $R/benchmarks && PYTHONPATH=/tmp/site:$R python3 air_hold.py --sizes ${HOLD_SIZES:-1024} --settings 20x1,40x1 \
    --frames ${FRAMES:-120} --device $DEVICE --out $OUT/air_hold.json 2>&1 | tee $OUT/air_hold.txt

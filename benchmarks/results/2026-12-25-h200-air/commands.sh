# Forty-fifth GPU run (forty-third session): the air (cloth:wind, cloth:normalDrag, cloth:tangentDrag)
# against 9666c13 (ab_session_pkg, carried), on one GPU machine after the wheels' calls
# (../shared/device/README.md); from the repository root:
# Ran at c7e4999, the air's first version (a push along each face's normal; its benchmarks/air_cost.py).
# bash benchmarks/results/2026-12-25-h200-air/commands.sh
# Smoke run on the CPU: DEVICE=cpu SAMPLES_LIST="cape" SIZES=32 with a python3 on PATH.
export WARP_CACHE_PATH=${WARP_CACHE_PATH:-/tmp/warpcache} PYTHONUNBUFFERED=1
R=$PWD; S=$R/benchmarks/mesh_edges_ab; N=$OUT/caches; mkdir -p $N; DEVICE=${DEVICE:-cuda}
SAMPLES_LIST=${SAMPLES_LIST:-"hanging_grid cape flag curtain tablecloth panels drop"}
nvidia-smi --query-gpu=name,driver_version --format=csv > $OUT/gpu.txt 2>&1
# The samples without air: the same points on the GPU, old and new (no air kernel, no change).
for t in old new; do D=$R; [ $t = old ] && D=$R/ab_session_pkg
  for s in $SAMPLES_LIST; do
    (cd $D && PYTHONPATH=/tmp/site:$D python3 -m usdcloth simulate $R/samples/$s.usda -o $N/${t}_$s.usdc \
      --device $DEVICE 2>&1 | tail -1 | sed "s/^/$t $s: /" >> $OUT/samples.txt)
  done
done
PYTHONPATH=/tmp/site python3 $S/points_compare.py $N $SAMPLES_LIST > $OUT/points_compared.txt 2>&1
rm -rf $N
# The new sample on the device: a bedsheet on a washing line in a gusting wind.
PYTHONPATH=/tmp/site:$R python3 -m usdcloth simulate $R/samples/laundry.usda -o /tmp/laundry.usdc --device $DEVICE \
    --metrics $OUT/laundry_metrics.json 2>&1 | tail -1 | sed "s/^/laundry: /" >> $OUT/new_samples.txt
# What the air costs a frame on the hanging grid, and a sheet falling flat against its terminal speed.
PYTHONPATH=/tmp/site:$R python3 $R/benchmarks/air_cost.py --sizes ${SIZES:-64,256,1024} --device $DEVICE \
    --out $OUT/air_cost.json > $OUT/air_cost.txt 2>&1
cat $OUT/samples.txt $OUT/points_compared.txt $OUT/new_samples.txt $OUT/air_cost.txt

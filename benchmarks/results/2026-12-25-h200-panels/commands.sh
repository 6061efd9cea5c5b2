# Forty-fourth GPU run (forty-second session): the session's final tree (seam stitches, collision
# groups, points that let go) against d753a49 (ab_session_pkg, carried), on one GPU machine after
# the wheels' calls (../shared/device/README.md); from the repository root:
# bash benchmarks/results/2026-12-25-h200-panels/commands.sh
# Smoke run on the CPU: DEVICE=cpu SAMPLES_LIST="cape" with a python3 on PATH.
export WARP_CACHE_PATH=${WARP_CACHE_PATH:-/tmp/warpcache} PYTHONUNBUFFERED=1
R=$PWD; S=$R/benchmarks/mesh_edges_ab; N=$OUT/caches; mkdir -p $N; DEVICE=${DEVICE:-cuda}
SAMPLES_LIST=${SAMPLES_LIST:-"hanging_grid cape flag curtain tablecloth proxy"}
nvidia-smi --query-gpu=name,driver_version --format=csv > $OUT/gpu.txt 2>&1
# The same points on the GPU, old and new (the model's long-range attachments now built by one helper).
for t in old new; do D=$R; [ $t = old ] && D=$R/ab_session_pkg
  for s in $SAMPLES_LIST; do
    (cd $D && PYTHONPATH=/tmp/site:$D python3 -m usdcloth simulate $R/samples/$s.usda -o $N/${t}_$s.usdc \
      --device $DEVICE 2>&1 | tail -1 | sed "s/^/$t $s: /" >> $OUT/samples.txt)
  done
done
PYTHONPATH=/tmp/site python3 $S/points_compare.py $N $SAMPLES_LIST > $OUT/points_compared.txt 2>&1
rm -rf $N
# The new samples on the device: stitched panels, a sheet let go.
for s in panels drop; do
  PYTHONPATH=/tmp/site:$R python3 -m usdcloth simulate $R/samples/$s.usda -o /tmp/$s.usdc --device $DEVICE \
      --metrics $OUT/${s}_metrics.json 2>&1 | tail -1 | sed "s/^/$s: /" >> $OUT/new_samples.txt
done
cat $OUT/samples.txt $OUT/points_compared.txt $OUT/new_samples.txt

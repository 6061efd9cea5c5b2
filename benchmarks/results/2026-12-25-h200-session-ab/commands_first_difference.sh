# Forty-first GPU run (one H200, forty-first session): where the fortieth run's GPU-only differences
# start, and whether they go with floating-point contraction in the collision module: cape,
# tablecloth and stones, old (ab_session_pkg, 5d2223d) and new, as built and with the collision
# module's fuse_fp off in both. bash benchmarks/results/2026-12-25-h200-session-ab/commands_first_difference.sh
export WARP_CACHE_PATH=${WARP_CACHE_PATH:-/tmp/warpcache} PYTHONUNBUFFERED=1
R=$PWD; H=$R/benchmarks/results/2026-12-25-h200-session-ab; DEVICE=${DEVICE:-cuda}
SAMPLES_LIST=${SAMPLES_LIST:-"cape tablecloth stones"}
nvidia-smi --query-gpu=name,driver_version --format=csv > $OUT/gpu_first_difference.txt 2>&1
for how in fused unfused; do N=/tmp/caches_$how; mkdir -p $N
  for t in old new; do D=$R; [ $t = old ] && D=$R/ab_session_pkg
    for s in $SAMPLES_LIST; do
      if [ $how = fused ]; then
        (cd $D && PYTHONPATH=/tmp/site:$D python3 -m usdcloth simulate $R/samples/$s.usda -o $N/${t}_$s.usdc \
          --device $DEVICE 2>&1 | tail -1 | sed "s/^/$how $t $s: /" >> $OUT/first_difference_runs.txt)
      else
        (cd $D && PYTHONPATH=/tmp/site python3 $H/run_unfused.py $D simulate $R/samples/$s.usda -o $N/${t}_$s.usdc \
          --device $DEVICE 2>&1 | tail -1 | sed "s/^/$how $t $s: /" >> $OUT/first_difference_runs.txt)
      fi
    done
  done
  echo "== $how" >> $OUT/first_difference.txt
  PYTHONPATH=/tmp/site python3 $H/first_difference.py $N $SAMPLES_LIST >> $OUT/first_difference.txt 2>&1
done
cat $OUT/first_difference_runs.txt $OUT/first_difference.txt

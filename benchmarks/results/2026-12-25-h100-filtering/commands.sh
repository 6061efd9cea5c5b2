# Forty-second GPU run (one H100, forty-first session): the filtered pairs' kernels against the tree
# before them (ab_session_pkg: `git archive 5d2223d usdcloth plugins`, carried) on drapes with no
# filter, old / new alternating, and the filtered pairs on the device.
# bash benchmarks/results/2026-12-25-h100-filtering/commands.sh  (smoke: DEVICE=cpu SIZES=32 TRIANGLES=800)
export WARP_CACHE_PATH=${WARP_CACHE_PATH:-/tmp/warpcache} PYTHONUNBUFFERED=1
R=$PWD; DEVICE=${DEVICE:-cuda}; SIZES=${SIZES:-256}; TRIANGLES=${TRIANGLES:-99224}
nvidia-smi --query-gpu=name,driver_version --format=csv > $OUT/gpu.txt 2>&1
for D in $R/ab_session_pkg $R $R/ab_session_pkg $R; do
  (cd $D && PYTHONPATH=/tmp/site:$D python3 -m usdcloth bench --scene sphere,mesh --sizes $SIZES \
      --collider-triangles $TRIANGLES --substeps 10 --frames 48 --device $DEVICE 2>&1 \
      | grep "^sphere\|^mesh" | sed "s|^|$(basename $D) |") >> $OUT/bench.txt
done
PYTHONPATH=/tmp/site:$R python3 benchmarks/results/2026-12-25-h100-filtering/filtered_pairs_gpu.py $DEVICE \
    > $OUT/filtered_pairs.txt 2>&1
cat $OUT/bench.txt $OUT/filtered_pairs.txt

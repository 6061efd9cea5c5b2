# Thirty-sixth GPU run (one H100, thirty-ninth session): each substep's velocity update fused with the next
# one's prediction (integrate.update_velocities_then_predict) against dce92ce (ab_base_pkg, carried;
# on the hanging grid, which has no collider, this session's other changes do nothing). After the four
# wheel parts' calls, the wheels installed (../shared/device/README.md), from the repository root:
# bash benchmarks/results/2026-12-25-h100-fused-predict/commands.sh
export WARP_CACHE_PATH=${WARP_CACHE_PATH:-/tmp/warpcache} PYTHONUNBUFFERED=1
R=$PWD; S=$R/benchmarks/mesh_edges_ab; N=$OUT/caches; mkdir -p $N; DEVICE=${DEVICE:-cuda}; SIZES=${SIZES:-64,256,1024}
nvidia-smi --query-gpu=name,driver_version --format=csv > $OUT/gpu.txt
# The hanging grid at 10 x 1 (graph), old / new alternating, twice.
for D in $R/ab_base_pkg $R $R/ab_base_pkg $R; do
  (cd $D && PYTHONPATH=/tmp/site:$D python3 -m usdcloth bench --scene hanging --sizes $SIZES --substeps 10 --frames 48 \
      --device $DEVICE 2>&1 | grep "^hanging" | sed "s|^|$(basename $D) |") >> $OUT/bench_hanging.txt
done
# The same points on the GPU: samples without and with colliders, old and new.
OLD_PKG=ab_base_pkg PARTS="samples" SAMPLES_LIST="hanging_grid cape tablecloth rock wave" DEVICE=$DEVICE bash $S/commands.sh
PYTHONPATH=/tmp/site python3 $S/points_compare.py $N hanging_grid cape tablecloth rock wave > $OUT/points_compared.txt

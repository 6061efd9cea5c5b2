# Thirty-fifth GPU run (one H100, thirty-ninth session): open mesh colliders that meet merged into one surface
# (model.joined_mesh_colliders), on the GPU: the roof sample (16 panel prims 0.5 mm apart) and the
# corrugated roof as a prim a panel (0 and 0.5 mm apart), this tree against dce92ce (ab_base_pkg,
# carried). After the four wheel parts' calls, the wheels installed (../shared/device/README.md), from
# the repository root: bash benchmarks/results/2026-12-24-h100-joined-prims/commands.sh
export WARP_CACHE_PATH=${WARP_CACHE_PATH:-/tmp/warpcache} PYTHONUNBUFFERED=1
R=$PWD; S=$R/benchmarks/mesh_edges_ab; N=$OUT/caches; mkdir -p $N; DEVICE=${DEVICE:-cuda}
nvidia-smi --query-gpu=name,driver_version --format=csv > $OUT/gpu.txt
for D in $R/ab_base_pkg $R; do
  (cd $D && PYTHONPATH=/tmp/site:$D python3 -m usdcloth simulate $R/samples/roof.usda -o $N/roof.usdc --device $DEVICE \
      --no-progress 2>&1 | tail -1 | sed "s|^|$D: |") >> $OUT/roof_sample.txt
  PYTHONPATH=/tmp/site python3 $S/roof_sample_lowest.py $N/roof.usdc >> $OUT/roof_sample.txt
  PYTHONPATH=/tmp/site:$D python3 $S/gapped_roof.py --device $DEVICE --prims 0 0.5 >> $OUT/gapped_roof_prims.txt 2>&1
done

#!/bin/bash
# Thirty-second session: the tangle search on a GPU (sphere drape with self-collision, this tree against 1c4ac41),
# then what the thirty-first left waiting (layers on CUDA via the smoke test, the sphere drape at 40 substeps).
export WARP_CACHE_PATH=/tmp/warpcache PYTHONUNBUFFERED=1
R=$OUT/r; mkdir -p $R
nvidia-smi --query-gpu=name --format=csv,noheader > $R/host.txt
for tree in head new; do
  if [ $tree = head ]; then P=/tmp/site:$PWD/ab_head_pkg; else P=/tmp/site:$PWD; fi
  PYTHONPATH=$P timeout 150 python3 benchmarks/self_collision_scaling.py --device cuda --sizes 64,256 --scenes sphere --frames 23 2>&1 | grep -v "^Warp\|^   \|Module" | sed "s/^/$tree /" | tee -a $R/untangle.txt
done
export PYTHONPATH=/tmp/site:$PWD
timeout 120 python3 benchmarks/self_collision_scaling.py --device cuda --sizes 64,256 --scenes sphere --substeps 40 2>&1 | grep -v "^Warp\|^   \|Module" | tee $R/scaling40.txt
timeout 200 python3 benchmarks/gpu_smoke.py --quick > $R/smoke.txt 2>&1; grep -i "layers" $R/smoke.txt

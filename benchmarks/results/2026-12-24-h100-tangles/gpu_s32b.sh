#!/bin/bash
# Thirty-second session, second call: the tangle search's cost where there is nothing to find (hanging grid)
# and the 512^2 sphere drape, this tree against 1c4ac41.
export WARP_CACHE_PATH=/tmp/warpcache PYTHONUNBUFFERED=1
R=$OUT/r; mkdir -p $R
nvidia-smi --query-gpu=name --format=csv,noheader > $R/host.txt
for tree in head new; do
  if [ $tree = head ]; then P=/tmp/site:$PWD/ab_head_pkg; else P=/tmp/site:$PWD; fi
  PYTHONPATH=$P timeout 100 python3 benchmarks/self_collision_scaling.py --device cuda --sizes 64,256 --scenes hanging --frames 23 2>&1 | grep -v "^Warp\|^   \|Module" | sed "s/^/$tree /" | tee -a $R/untangle_b.txt
  PYTHONPATH=$P timeout 150 python3 benchmarks/self_collision_scaling.py --device cuda --sizes 512 --scenes sphere --frames 23 2>&1 | grep -v "^Warp\|^   \|Module" | sed "s/^/$tree /" | tee -a $R/untangle_b.txt
done

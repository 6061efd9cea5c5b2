#!/bin/bash
# Thirty-second session, third call: the tangle search narrowed to the tangles' edges on a frame's
# later substeps, against 1c4ac41 (before any search), on the bench's sphere drape and hanging grid.
export WARP_CACHE_PATH=/tmp/warpcache PYTHONUNBUFFERED=1
R=$OUT/r; mkdir -p $R
nvidia-smi --query-gpu=name --format=csv,noheader > $R/host.txt
for tree in head new; do
  if [ $tree = head ]; then P=/tmp/site:$PWD/ab_head_pkg; else P=/tmp/site:$PWD; fi
  PYTHONPATH=$P timeout 150 python3 benchmarks/self_collision_scaling.py --device cuda --sizes 64,256,512 --scenes sphere,hanging --frames 23 2>&1 | grep -v "^Warp\|^   \|Module" | sed "s/^/$tree /" | tee -a $R/untangle_c.txt
  PYTHONPATH=$P timeout 100 python3 benchmarks/self_collision_scaling.py --device cuda --sizes 64,256 --scenes sphere --substeps 20 --frames 23 2>&1 | grep -v "^Warp\|^   \|Module" | sed "s/^/$tree /" | tee -a $R/untangle_c.txt
done

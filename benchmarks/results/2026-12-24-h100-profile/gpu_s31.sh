#!/bin/bash
# Prepared in the thirtieth session as gpu_s30_not_run.sh; run as it is in the thirty-first
# (2026-12-24, one H100), without ab_head_pkg in the wheels' call (too large to carry with a part).
# After the wheels (BENCHMARKS.md, "Reproduce"), in one call:
#   1. the copy bandwidth, then the hanging grid's frame launch by launch at 64^2 and 1024^2, each
#      colour's bytes by the count against it (the targets table's profile figures are the third run's);
#   2. the analytic colliders' early-out (7338aff) on the GPU: the stones sample's CPU-against-CUDA
#      agreement and its launches (gpu_smoke.py --quick runs every sample), and the instanced
#      scatter by count against the tree before it (ab_head_pkg = git archive c5ae3da, carried).
export PYTHONPATH=/tmp/site:$PWD WARP_CACHE_PATH=/tmp/warpcache PYTHONUNBUFFERED=1
R=$OUT/r; mkdir -p $R
BEFORE="env PYTHONPATH=$PWD/ab_head_pkg:/tmp/site"
{ nvidia-smi --query-gpu=name --format=csv,noheader; nproc; } > $R/host.txt 2>&1; cat $R/host.txt
timeout 30 python3 benchmarks/gpu_session.py --steps 1 --budget 25 2>&1 | grep "copy_gb" | tee $R/device.txt
timeout 200 python3 benchmarks/profile_frame.py --sizes 64,1024 --json $R/profile.json > $R/profile.txt 2>&1
tail -40 $R/profile.txt
timeout 150 python3 benchmarks/gpu_smoke.py --quick > $R/smoke.txt 2>&1; grep -i "stones" $R/smoke.txt
for tree in new before new before; do
  if [ $tree = new ]; then RUN="python3"; else RUN="$BEFORE python3"; fi
  echo "== $tree" >> $R/instanced.txt
  timeout 120 $RUN benchmarks/instanced_colliders_scaling.py --device cuda --counts 0,14,224 >> $R/instanced.txt 2>&1
done
cat $R/instanced.txt

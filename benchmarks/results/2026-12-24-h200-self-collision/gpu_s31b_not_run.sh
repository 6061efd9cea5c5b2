#!/bin/bash
# Not run (thirty-first session: after the twenty-first run, nine calls found no machine). Second GPU script: every sample CPU against CUDA (the layers sample's
# self-collision included), and the sphere drape with self-collision at 40 substeps.
export PYTHONPATH=/tmp/site:$PWD WARP_CACHE_PATH=/tmp/warpcache PYTHONUNBUFFERED=1
R=$OUT/r; mkdir -p $R
nvidia-smi --query-gpu=name --format=csv,noheader > $R/host.txt
timeout 200 python3 benchmarks/gpu_smoke.py --quick > $R/smoke.txt 2>&1; grep -i "layers" $R/smoke.txt
timeout 150 python3 benchmarks/self_collision_scaling.py --device cuda --sizes 64,256 --scenes sphere --substeps 40 2>&1 | grep -v "^Warp\|^   \|Module" | tee $R/scaling40.txt

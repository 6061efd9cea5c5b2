#!/bin/bash
set -x
mkdir -p /root/wh && cat /root/parts/small_* | tar x -C /root/wh && python3 -m pip install -q --no-index --no-deps --no-compile --target /tmp/site /root/wh/*.whl
export WARP_CACHE_PATH=/tmp/warpcache PYTHONPATH=/tmp/site:$PWD
nvidia-smi --query-gpu=name --format=csv
python3 benchmarks/substep_blocks.py --scenes hanging,sphere --sizes 32,64 --blocks 1,2,8,32 --plain-blocks 8 --frames 200 --json $OUT/substep_blocks_2.json 2>&1 | grep -v "^Module" | tee $OUT/substep_blocks_2.log

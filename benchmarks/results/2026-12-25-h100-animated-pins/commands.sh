#!/bin/bash
# The fortieth session's GPU run: pinned points that follow their prim's animation, on CUDA
# (benchmarks/animated_pins.py), after the wheels are installed into /tmp/site.
set -u
DEVICE=${DEVICE:-cuda}
export PYTHONPATH=/tmp/site:$PWD WARP_CACHE_PATH=${WARP_CACHE_PATH:-/tmp/warpcache}
nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv > "$OUT/device.txt" 2>&1
python3 benchmarks/animated_pins.py --device "$DEVICE" --out /tmp/animated_pins > "$OUT/animated_pins.md" 2> "$OUT/animated_pins.log"
echo "rc $?" >> "$OUT/animated_pins.log"
cat "$OUT/animated_pins.md"

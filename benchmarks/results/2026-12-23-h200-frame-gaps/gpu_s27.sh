#!/bin/bash
# Twenty-seventh session: where simulate's frame goes at 64^2 and 256^2 (CUDA events around the
# frame graph, the metrics and the copy back, and the device's idle time), HEAD against a
# two-frames-ahead pipeline (ab_deep_pkg); nothing new starts past $LIMIT s.
export PYTHONPATH=/tmp/site:$PWD WARP_CACHE_PATH=/tmp/warpcache PYTHONUNBUFFERED=1
R=$OUT/r; mkdir -p $R
DEEP="env PYTHONPATH=$PWD/ab_deep_pkg:/tmp/site"
LIMIT=${LIMIT:-420}
T0=$(date +%s)
left() { [ $(( $(date +%s) - T0 )) -lt $LIMIT ]; }
finish() { trap - EXIT; tar czf $OUT/results.tgz -C $OUT r; exit 0; }
trap finish EXIT
{ nvidia-smi --query-gpu=name --format=csv,noheader; nproc; free -g; python3 -c "import warp; print(warp.__version__)"; } > $R/host.txt 2>&1
cat $R/host.txt
python3 regs_scratch/gpu_gap.py 64 240 full > $R/warm.txt 2>&1; tail -3 $R/warm.txt; echo "t=$(( $(date +%s) - T0 ))"
for tree in new deep new deep; do
  if [ $tree = new ]; then RUN="python3"; MODES=full,no_write,no_metrics; else RUN="$DEEP python3"; MODES=full; fi
  echo "== $tree" >> $R/gap64.txt; $RUN regs_scratch/gpu_gap.py 64 240 $MODES >> $R/gap64.txt 2>&1
done
cat $R/gap64.txt; echo "t=$(( $(date +%s) - T0 ))"
left || exit 0
for tree in new deep new deep; do
  if [ $tree = new ]; then RUN="python3"; else RUN="$DEEP python3"; fi
  echo "== $tree" >> $R/gap256.txt; $RUN regs_scratch/gpu_gap.py 256 240 full,no_write >> $R/gap256.txt 2>&1
done
cat $R/gap256.txt; echo "t=$(( $(date +%s) - T0 ))"
left || exit 0
for size in 64 256; do
  for tree in new deep new deep; do
    if [ $tree = new ]; then RUN="python3"; else RUN="$DEEP python3"; fi
    echo "== $tree $size" >> $R/parts.txt; $RUN benchmarks/simulate_large.py --size $size --frames 240 --parts >> $R/parts.txt 2>&1
  done
done
cat $R/parts.txt; echo "t=$(( $(date +%s) - T0 ))"

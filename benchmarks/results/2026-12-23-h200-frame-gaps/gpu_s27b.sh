#!/bin/bash
# Twenty-seventh session, second call: the frames' device pass from 16k points under a
# transform (the working tree) against HEAD cde01c5 (ab_head_pkg, from 512k), simulate_large
# --parts; and the threshold's neighbourhood (MOVED_MIN forced).
export PYTHONPATH=/tmp/site:$PWD WARP_CACHE_PATH=/tmp/warpcache PYTHONUNBUFFERED=1
R=$OUT/r; mkdir -p $R
HEAD_TREE="env PYTHONPATH=$PWD/ab_head_pkg:/tmp/site"
LIMIT=${LIMIT:-450}
T0=$(date +%s)
left() { [ $(( $(date +%s) - T0 )) -lt $LIMIT ]; }
finish() { trap - EXIT; tar czf $OUT/results2.tgz -C $OUT r; exit 0; }
trap finish EXIT
{ nvidia-smi --query-gpu=name --format=csv,noheader; nproc; python3 -c "import warp; print(warp.__version__)"; } > $R/host2.txt 2>&1
cat $R/host2.txt
python3 benchmarks/simulate_large.py --size 128 --frames 24 > /dev/null 2>&1  # kernels into the cache
for tree in new head new head; do  # 64^2: the run's end (collect in columns)
  if [ $tree = new ]; then RUN="python3"; else RUN="$HEAD_TREE python3"; fi
  echo "== $tree" >> $R/gap64_end.txt; $RUN regs_scratch/gpu_gap.py 64 240 full >> $R/gap64_end.txt 2>&1
done
grep "^== \|usdcloth from\|gpu frame" $R/gap64_end.txt; echo "t=$(( $(date +%s) - T0 ))"
for size in 256 128; do
  for tree in new head new head; do
    if [ $tree = new ]; then RUN="python3"; else RUN="$HEAD_TREE python3"; fi
    echo "== $tree $size" >> $R/moved.txt; $RUN benchmarks/simulate_large.py --size $size --frames 240 --parts >> $R/moved.txt 2>&1
  done
  echo "t=$(( $(date +%s) - T0 ))"
done
grep -A2 "^== " $R/moved.txt
left || exit 0
for size in 64 96; do
  for least in 0 1000000000 0 1000000000; do
    echo "== min $least $size" >> $R/threshold.txt
    MOVED_MIN=$least python3 regs_scratch/sim_forced.py --size $size --frames 240 --parts >> $R/threshold.txt 2>&1
  done
done
grep -A2 "^== " $R/threshold.txt; echo "t=$(( $(date +%s) - T0 ))"
left || exit 0
for tree in new head; do
  if [ $tree = new ]; then RUN="python3"; else RUN="$HEAD_TREE python3"; fi
  echo "== $tree 512" >> $R/moved512.txt; $RUN benchmarks/simulate_large.py --size 512 --frames 96 --parts >> $R/moved512.txt 2>&1
done
cat $R/moved512.txt; echo "t=$(( $(date +%s) - T0 ))"

#!/bin/bash
# Ran in the thirtieth session (2026-12-24, one H200, commit b34bc84; results beside it). It was prepared in the
# twenty-eighth session as gpu_s28_not_run.sh, and no device machine could be had then nor in the twenty-ninth.
# The twenty-seventh session's unrun comparison, HEAD against cde01c5 (ab_head_pkg): simulate
# end to end under a transform at 64^2 and 256^2 (one writer) and building the 1M grid's model on
# this host, both trees; then usdcloth report on the cape sample on the GPU (the float32 reference).
export PYTHONPATH=/tmp/site:$PWD WARP_CACHE_PATH=/tmp/warpcache PYTHONUNBUFFERED=1
R=$OUT/r; mkdir -p $R
HEAD_TREE="env PYTHONPATH=$PWD/ab_head_pkg:/tmp/site"
finish() { trap - EXIT; tar czf $OUT/results.tgz -C $OUT r; exit 0; }
trap finish EXIT
{ nvidia-smi --query-gpu=name --format=csv,noheader; nproc; git log --oneline | head -1; } > $R/host.txt 2>&1; cat $R/host.txt
python3 benchmarks/simulate_large.py --size 64 --frames 24 > /dev/null 2>&1  # kernels into the cache
$HEAD_TREE python3 benchmarks/simulate_large.py --size 64 --frames 24 > /dev/null 2>&1
for size in 64 256; do
  for tree in new head new head; do
    if [ $tree = new ]; then RUN="python3"; else RUN="$HEAD_TREE python3"; fi
    echo "== $tree $size" >> $R/end_to_end.txt; timeout 120 $RUN benchmarks/simulate_large.py --size $size --frames 240 >> $R/end_to_end.txt 2>&1
  done
done
cat $R/end_to_end.txt
( time timeout 120 python3 -m usdcloth report samples/cape.usda --substeps 10,20 --iterations 1 --device cuda -o $R/cape_report ) > $R/cape_report.txt 2>&1
tail -15 $R/cape_report.txt
for tree in new head; do
  if [ $tree = new ]; then RUN="python3"; else RUN="$HEAD_TREE python3"; fi
  echo "== $tree" >> $R/build1024.txt; timeout 120 $RUN regs_scratch/build_time.py 1024 >> $R/build1024.txt 2>&1
done
cat $R/build1024.txt

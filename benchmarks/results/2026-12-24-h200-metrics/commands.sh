# The twenty-sixth GPU run's measuring calls (one H200, thirty-fourth session), after the
# wheels' three calls (BENCHMARKS.md, "Reproduce"). ab_head_pkg: `git archive a8c65e9 usdcloth
# plugins` (one atomic a block for the metrics' sums); the working tree: the block partials.
export WARP_CACHE_PATH=/tmp/warpcache PYTHONUNBUFFERED=1
R=$PWD; S=$R/benchmarks/results/2026-12-24-h200-metrics; ln -sfn $R/samples ab_head_pkg/samples
# call 1: a8c65e9
(cd ab_head_pkg && PYTHONPATH=/tmp/site:$PWD timeout 540 python3 $S/gpu_metrics_det.py head > $OUT/metrics_head.txt)
# call 2: the new tree, then the 16^2 measurement's cost in both trees, alternating
PYTHONPATH=/tmp/site:$R timeout 540 python3 $S/gpu_metrics_det.py new > $OUT/metrics_new.txt
for t in head new head new; do if [ $t = head ]; then D=$R/ab_head_pkg; else D=$R; fi
  (cd $D && PYTHONPATH=/tmp/site:$D SMOKE=1 python3 $S/gpu_metrics_det.py $t 2>/dev/null | grep cost >> $OUT/cost_smoke.txt); done

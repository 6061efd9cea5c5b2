# The twenty-fourth GPU run's measuring calls (one H200, thirty-third session), after the
# wheels' three calls (BENCHMARKS.md, "Reproduce"). ab_head_pkg: `git archive b9ee21d usdcloth
# plugins`; ab_deep_pkg: the working tree with the search in one launch a substep (the form
# committed, its fixed-point scales then one power of two coarser: ceil for floor in
# scale_for) while the tree measured as "new" in calls 2 and 3 searched twice in a later substep (the second
# launch for edges the first one marked; dropped: the same positions and cost).
export WARP_CACHE_PATH=/tmp/warpcache PYTHONUNBUFFERED=1
# call 1: b9ee21d
# (gpu_cmp_det.py then read the samples beside itself; it reads them from the working folder now)
cp gpu_cmp_det.py ab_head_pkg/ && ln -sfn $PWD/samples ab_head_pkg/samples && cd ab_head_pkg && \
  PYTHONPATH=/tmp/site:$PWD python3 gpu_cmp_det.py head > $OUT/det_head.txt; cd ..
# call 2: the new tree
PYTHONPATH=/tmp/site:$PWD python3 gpu_cmp_det.py new > $OUT/det_new.txt
# call 3: the bench cases only, two-launch and one-launch searches alternating
R=$PWD; for t in new A new A; do if [ $t = A ]; then D=$R/ab_deep_pkg; else D=$R; fi
  PYTHONPATH=/tmp/site:$D python3 $R/gpu_bench_only.py $t $D/gpu_cmp_det.py >> $OUT/det_A.txt; done
# A second machine (H200), the committed form (d05c432) against b9ee21d, in one call:
R=$PWD; S=$R/benchmarks/results/2026-12-24-h200-repeatable; ln -sfn $R/samples ab_head_pkg/samples
(cd ab_head_pkg && PYTHONPATH=/tmp/site:$PWD python3 $S/gpu_cmp_det.py head > $OUT/final_head.txt)
PYTHONPATH=/tmp/site:$R python3 $S/gpu_cmp_det.py new > $OUT/final_new.txt
for t in head new; do if [ $t = head ]; then D=$R/ab_head_pkg; else D=$R; fi
  (cd $D && PYTHONPATH=/tmp/site:$D python3 $S/gpu_bench_only.py $t $S/gpu_cmp_det.py >> $OUT/final_bench_again.txt); done

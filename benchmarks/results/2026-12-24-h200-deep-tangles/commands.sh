# The twenty-eighth GPU run's measuring calls (one H200 machine for each group, thirty-fourth
# session), after the wheels' calls (BENCHMARKS.md, "Reproduce"; here in five parts of 45 MB,
# `cat part_* | split -b 45000000 -d - small_`, as three of 62 MB and the tree passed 64 MiB).
# ab_head_pkg: `git archive 3b1e7b4 usdcloth plugins`; the working tree: the form named.
export WARP_CACHE_PATH=/tmp/warpcache PYTHONUNBUFFERED=1
R=$PWD; S=$R/benchmarks/results/2026-12-24-h200-deep-tangles; ln -sfn $R/samples ab_head_pkg/samples
# machine 1: the reach inside collide_self (in_collide_self_*.txt), new then head
PYTHONPATH=/tmp/site:$R python3 $S/gpu_deep.py new > $OUT/in_collide_self_new.txt
(cd ab_head_pkg && PYTHONPATH=/tmp/site:$PWD python3 $S/gpu_deep.py head > $OUT/in_collide_self_head.txt)
# machine 2: a separate launch for the pairs beyond collide_self's reach only (beyond_reach_only_*.txt)
PYTHONPATH=/tmp/site:$R python3 $S/gpu_deep.py new > $OUT/beyond_reach_only_new.txt
(cd ab_head_pkg && PYTHONPATH=/tmp/site:$PWD python3 $S/gpu_deep.py head > $OUT/beyond_reach_only_head.txt)
PYTHONPATH=/tmp/site:$R python3 $S/gpu_deep.py new | grep bench > $OUT/beyond_reach_only_bench_again.txt
# machine 3: the bench scenes, head / each edge queried alone / beyond reach only (ab_deep_pkg) / each edge
export BENCH_ONLY=1
for t in head edges grown edges; do case $t in head) D=$R/ab_head_pkg;; grown) D=$R/ab_deep_pkg;; *) D=$R;; esac
  (cd $D && PYTHONPATH=/tmp/site:$D python3 $S/gpu_deep.py $t >> $OUT/cost_three_forms.txt); done
# machine 4: the committed form (collide_deep_tangles) against head, one run each, twice
export RUNS=1
for t in head new head new; do case $t in head) D=$R/ab_head_pkg;; *) D=$R;; esac
  (cd $D && PYTHONPATH=/tmp/site:$D python3 $S/gpu_deep.py $t >> $OUT/cost_final.txt); done

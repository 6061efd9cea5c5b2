# The twenty-fifth GPU run (one H200, thirty-third session), after the wheels' three calls
# (BENCHMARKS.md, "Reproduce"). ab_deep_pkg: `git archive d05c432 usdcloth plugins`; the
# working tree: d05c432 with the tangled pair beside a triangle measured on g's side (af942f7).
export WARP_CACHE_PATH=/tmp/warpcache PYTHONUNBUFFERED=1
R=$PWD; S=$R/benchmarks/results/2026-12-24-h200-repeatable; E=$R/benchmarks/results/2026-12-24-h200-edge-side
ln -sfn $R/samples ab_deep_pkg/samples
# call 1
(cd ab_deep_pkg && PYTHONPATH=/tmp/site:$PWD python3 $S/gpu_cmp_det.py d05c432 > $OUT/edge_base.txt)
PYTHONPATH=/tmp/site:$R python3 $S/gpu_cmp_det.py edge > $OUT/edge_new.txt
for t in base edge; do if [ $t = base ]; then D=$R/ab_deep_pkg; else D=$R; fi
  (cd $D && PYTHONPATH=/tmp/site:$D python3 $S/gpu_bench_only.py $t $S/gpu_cmp_det.py >> $OUT/edge_bench_again.txt); done
# call 2
(cd ab_deep_pkg && PYTHONPATH=/tmp/site:$PWD python3 $E/gpu_layers_frames.py d05c432 > $OUT/layers_base.txt)
PYTHONPATH=/tmp/site:$R python3 $E/gpu_layers_frames.py edge > $OUT/layers_edge.txt

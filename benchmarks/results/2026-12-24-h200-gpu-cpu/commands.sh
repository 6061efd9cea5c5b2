# The twenty-seventh GPU run (one H200, thirty-fourth session): every sample on the GPU and on
# the CPU machine, and on the CPU again from inputs 1e-6 m apart, at commit 3b1e7b4.
# On the GPU machine, after the wheels' calls (BENCHMARKS.md, "Reproduce"):
export WARP_CACHE_PATH=/tmp/warpcache PYTHONUNBUFFERED=1
PYTHONPATH=/tmp/site:$PWD python3 benchmarks/results/2026-12-24-h200-gpu-cpu/run_samples.py cuda $OUT > $OUT/run_cuda.txt
# (run twice, in two calls: the second call's caches were the same bytes as the first's)
# On the CPU machine:
S=benchmarks/results/2026-12-24-h200-gpu-cpu
python $S/run_samples.py cpu /tmp/cpu > $S/run_cpu.txt
# the inputs nudged: every cloth point moved by up to 1e-6 m (uniform, seed 1), in a copy of samples/
mkdir -p /tmp/nroot && cp -r samples /tmp/nroot/ && for s in cape curtain flag hanging_grid layers props rock stones tablecloth wave; do
  python $S/nudge.py samples/$s.usda /tmp/nroot/samples/$s.usda 1e-6; done
(cd /tmp/nroot && PYTHONPATH=$OLDPWD python $OLDPWD/$S/run_samples.py cpu /tmp/cpun) > $S/run_cpu_nudged.txt
for f in /tmp/cpun/cpu_*.usdc; do cp $f /tmp/cpun/nud_${f#/tmp/cpun/cpu_}; done
L="cape curtain flag hanging_grid layers props rock stones tablecloth wave layers_20"
python $S/compare.py /tmp/gpu /tmp/cpu cuda cpu $L > $S/gpu_vs_cpu.txt
python $S/compare.py /tmp/cpun /tmp/cpu nud cpu $L > $S/cpu_nudged_vs_cpu.txt

#!/bin/bash
# Twenty-sixth session: the metrics' block reductions against 7c85bcf (ab_head_pkg), then the
# device pass's points at 1M against a943522 (ab_old_pkg); nothing new starts past $LIMIT s.
export PYTHONPATH=/tmp/site:$PWD WARP_CACHE_PATH=/tmp/warpcache PYTHONUNBUFFERED=1
R=$OUT/r; mkdir -p $R
HEAD_TREE="env PYTHONPATH=$PWD/ab_head_pkg:/tmp/site"
LIMIT=${LIMIT:-280}
T0=$(date +%s)
left() { [ $(( $(date +%s) - T0 )) -lt $LIMIT ]; }
finish() { tar czf $OUT/results.tgz -C $OUT r; exit 0; }
{ nvidia-smi --query-gpu=name --format=csv,noheader; nproc; free -g; python3 -c "import warp; print(warp.__version__)"; } > $R/host.txt 2>&1
cat $R/host.txt
python3 gpu_metrics_check.py > $R/metrics_check.txt 2>&1; cat $R/metrics_check.txt; echo "t=$(( $(date +%s) - T0 ))"
for tree in new head new head; do
  if [ $tree = new ]; then RUN="python3"; else RUN="$HEAD_TREE python3"; fi
  echo "== $tree" >> $R/points_time.txt; $RUN gpu_m_points_time.py >> $R/points_time.txt 2>&1
done
cat $R/points_time.txt; echo "t=$(( $(date +%s) - T0 ))"
for size in 64 256 1024; do
  if [ $size = 1024 ]; then TREES="new head"; else TREES="new head new head"; fi
  for tree in $TREES; do
    if [ $tree = new ]; then RUN="python3"; else RUN="$HEAD_TREE python3"; fi
    echo "== $tree $size" >> $R/metrics_cost.txt
    $RUN benchmarks/metrics_cost.py --size $size --frames 20 --repeats 3 --kernels >> $R/metrics_cost.txt 2>&1
  done
  echo "t=$(( $(date +%s) - T0 ))"
done
cat $R/metrics_cost.txt
left || finish
python3 - > $R/points.txt 2>&1 <<'PY'
import shutil, subprocess, sys, os
from pathlib import Path
sys.path.insert(0, "benchmarks")
from simulate_large import write_stage
folder = Path("/tmp/dp"); folder.mkdir(exist_ok=True)
write_stage(folder / "in.usdc", 1024, 8)
env_old = dict(os.environ, PYTHONPATH=os.getcwd() + "/ab_old_pkg:/tmp/site")
code = "import sys; from usdcloth.simulate import simulate; r = simulate(sys.argv[1], sys.argv[2], writers=int(sys.argv[3])); print(r.summary())"
for name, env, writers in (("new", os.environ, 1), ("clips", os.environ, 4), ("old", env_old, 1)):
    if __name__ == "__main__":
        script = folder / "run.py"
        script.write_text("if __name__ == '__main__':\n    " + code.replace("; ", "\n    ") + "\n")
        out = subprocess.run([sys.executable, str(script), str(folder / "in.usdc"), str(folder / f"{name}.usdc"), str(writers)],
                             env=env, capture_output=True, text=True, cwd="/tmp")
        print(name, out.stdout.strip()[-300:], out.stderr.strip()[-500:])
import numpy as np
import usdcloth
from pxr import Usd
stages = {n: Usd.Stage.Open(str(folder / f"{n}.usdc")) for n in ("new", "clips", "old")}
worst = {"clips": 0.0, "old": 0.0}; ulps = 0.0; extent_worst = 0.0
for t in [1 + k / 4 for k in range(33)]:
    attr = lambda n, a: np.array(stages[n].GetPrimAtPath("/World/Cloth").GetAttribute(a).Get(t))
    new = attr("new", "points")
    for other in worst:
        worst[other] = max(worst[other], float(np.abs(new - attr(other, "points")).max()))
    extent_worst = max(extent_worst, float(np.abs(attr("new", "extent") - attr("old", "extent")).max()))
    ulps = max(ulps, float((np.abs(new - attr("old", "points")) / np.spacing(np.abs(attr("old", "points")).max())).max()))
print("max |new - clips|", worst["clips"], "max |new - old|", worst["old"], "in ulps of the largest coordinate", ulps,
      "extents max |new - old|", extent_worst)
PY
cat $R/points.txt; echo "t=$(( $(date +%s) - T0 ))"
left || finish
for size in 64 256; do
  left || finish
  for tree in new head new head; do
    if [ $tree = new ]; then RUN="python3"; else RUN="$HEAD_TREE python3"; fi
    echo "== $tree $size" >> $R/simulate_small.txt
    $RUN benchmarks/simulate_large.py --size $size --frames 240 --folder /tmp --parts >> $R/simulate_small.txt 2>&1
  done
done
grep -v "^ *$" $R/simulate_small.txt | tail -60; echo "t=$(( $(date +%s) - T0 ))"
finish

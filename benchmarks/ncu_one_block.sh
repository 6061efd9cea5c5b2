#!/bin/bash
# Nsight Compute's warp-state (stall reasons), scheduler and speed-of-light sections for the
# two one-block kernels: a fused group of small runs (sphere drape 64^2) and a whole substep
# (hanging grid 45^2), one launch each after warm-up. Output: $OUT/ncu_one_block_stalls.csv.
set -e
OUT=${OUT:-/tmp}
cat > /tmp/one_block_frames.py <<'PY'
import sys
from usdcloth.bench import build_scene
from usdcloth.model import build_model
from usdcloth.solver import Solver
scene, size, whole = sys.argv[1], int(sys.argv[2]), sys.argv[3] == "whole"
solver = Solver(build_model(build_scene(scene, size, 0, 10, 1)), frame_dt=1 / 24, device="cuda", use_graph=False,
                one_block=whole, fuse_small_runs=not whole)
for _ in range(3):
    solver.step_frame()
solver.wp.synchronize_device(solver.device)
PY
for spec in "solve_small_runs_in_one_block sphere 64 fused" "solve_substep_in_one_block hanging 45 whole"; do
  set -- $spec
  ncu --clock-control none -k regex:$1 --launch-skip 12 --launch-count 1 --section SpeedOfLight \
      --section WarpStateStats --section SchedulerStats --section LaunchStats --csv --page details \
      python3 /tmp/one_block_frames.py $2 $3 $4 >> $OUT/ncu_one_block_stalls.csv
done

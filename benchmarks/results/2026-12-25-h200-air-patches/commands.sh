# Fiftieth GPU run (forty-third session): the air's drag sized by its patches' orientation
# (air.PATCH_SIZE cubes): does the solver hold the hanging grid in a 3 m/s wind (drag 1, no lift)
# as it holds the fixed load of the same size? The session's device time ran short, so this is all
# that ran: on one GPU machine after the wheels' calls (../shared/device/README.md), from the
# repository root: bash benchmarks/results/2026-12-25-h200-air-patches/commands.sh
# Smoke run on the CPU: DEVICE=cpu SIZES=32 FRAMES=24 with a python3 on PATH.
export WARP_CACHE_PATH=${WARP_CACHE_PATH:-/tmp/warpcache} PYTHONUNBUFFERED=1
R=$PWD; DEVICE=${DEVICE:-cuda}
nvidia-smi --query-gpu=name,driver_version --format=csv > $OUT/gpu.txt 2>&1
cd $R/benchmarks && PYTHONPATH=/tmp/site:$R python3 air_hold.py --sizes ${SIZES:-1024,512} --settings 10x1 \
    --frames ${FRAMES:-120} --device $DEVICE --out $OUT/air_hold.json 2>&1 | tee $OUT/air_hold.txt

# Forty-seventh GPU run (forty-third session): does the solver hold the hanging grid in a wind
# (drag along the flow, cloth:drag 1) as it holds a fixed load of the same size, and at which
# settings? On one GPU machine after the wheels' calls (../shared/device/README.md); from the
# repository root: bash benchmarks/results/2026-12-25-h200-air-hold/commands.sh
# Smoke run on the CPU: DEVICE=cpu SIZES=32 SETTINGS=10x1 FRAMES=24 with a python3 on PATH.
export WARP_CACHE_PATH=${WARP_CACHE_PATH:-/tmp/warpcache} PYTHONUNBUFFERED=1
R=$PWD; DEVICE=${DEVICE:-cuda}
nvidia-smi --query-gpu=name,driver_version --format=csv > $OUT/gpu.txt 2>&1
cd $R/benchmarks && PYTHONPATH=/tmp/site:$R python3 air_hold.py --sizes ${SIZES:-256,1024} \
    --settings ${SETTINGS:-10x1,40x1,10x4} --frames ${FRAMES:-120} --device $DEVICE --out $OUT/air_hold.json \
    2>&1 | tee $OUT/air_hold.txt

# Forty-ninth GPU run (forty-third session): which part of the drag the passes fail to hold on
# fine cloth in a wind (benchmarks/air_variants.py). On one GPU machine after the wheels' calls
# (../shared/device/README.md); from the repository root:
# bash benchmarks/results/2026-12-25-h200-air-variants-2/commands.sh
# Smoke run on the CPU: DEVICE=cpu SIZES=32 FRAMES=24 with a python3 on PATH.
export WARP_CACHE_PATH=${WARP_CACHE_PATH:-/tmp/warpcache} PYTHONUNBUFFERED=1
R=$PWD; DEVICE=${DEVICE:-cuda}
nvidia-smi --query-gpu=name,driver_version --format=csv > $OUT/gpu.txt 2>&1
cd $R/benchmarks && PYTHONPATH=/tmp/site:$R python3 air_variants.py --sizes ${SIZES:-512,1024} --variants ${VARIANTS:-projected,mean-normal,area} \
    --frames ${FRAMES:-120} --device $DEVICE --out $OUT/air_variants.json 2>&1 | tee $OUT/air_variants.txt

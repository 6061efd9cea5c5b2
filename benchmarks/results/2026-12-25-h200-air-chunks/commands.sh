# Fifty-second GPU run (forty-fourth session): the patches' normals summed in two stages (chunks of
# about the square root of the largest patch, then the patches; air.patch_chunks), after the
# fifty-first run found the 1024^2 grid's frame 4.1x as long in the air as in still air with one
# thread a patch; and the wind's eddies (cloth:windTurbulence, the same session). What the air costs
# a frame and a point, with and without eddies, each of its kernels, the laundry and bunting
# samples, and the grid in the wind at 10 x 1 against the fiftieth run's. On one GPU machine after the
# wheels' calls (../shared/device/README.md), from the repository root:
# bash benchmarks/results/2026-12-25-h200-air-chunks/commands.sh
# Smoke run on the CPU: DEVICE=cpu SIZES=32 HOLD_SIZES=32 FRAMES=12 with a python3 on PATH.
export WARP_CACHE_PATH=${WARP_CACHE_PATH:-/tmp/warpcache} PYTHONUNBUFFERED=1
R=$PWD; DEVICE=${DEVICE:-cuda}
nvidia-smi --query-gpu=name,driver_version --format=csv > $OUT/gpu.txt 2>&1
PYTHONPATH=/tmp/site:$R python3 -m usdcloth simulate $R/samples/laundry.usda -o /tmp/laundry.usdc --device $DEVICE \
    --metrics $OUT/laundry_metrics.json 2>&1 | tail -1 | sed "s/^/laundry: /" | tee $OUT/new_samples.txt
PYTHONPATH=/tmp/site:$R python3 -m usdcloth simulate $R/samples/bunting.usda -o /tmp/bunting.usdc --device $DEVICE \
    --metrics $OUT/bunting_metrics.json 2>&1 | tail -1 | sed "s/^/bunting: /" | tee -a $OUT/new_samples.txt
PYTHONPATH=/tmp/site:$R python3 $R/benchmarks/air_cost.py --sizes ${SIZES:-64,256,1024} --device $DEVICE \
    --out $OUT/air_cost.json 2>&1 | tee $OUT/air_cost.txt
cd $R/benchmarks && PYTHONPATH=/tmp/site:$R python3 air_hold.py --sizes ${HOLD_SIZES:-1024,512} --settings 10x1 \
    --frames ${FRAMES:-120} --device $DEVICE --out $OUT/air_hold.json 2>&1 | tee $OUT/air_hold.txt

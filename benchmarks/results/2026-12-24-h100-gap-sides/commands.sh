# Thirty-fourth GPU run (one H100, thirty-ninth session): this session's tree (the first frame's count of
# points started inside a closed mesh, the gap sides of the from-behind rule) against dce92ce
# (ab_base_pkg = `git archive dce92ce usdcloth plugins`, carried). After the four wheel parts'
# calls, in the last (carry small_03, ab_base_pkg), the wheels installed (../shared/device/README.md),
# from the repository root: bash benchmarks/results/2026-12-24-h100-gap-sides/commands.sh
export WARP_CACHE_PATH=${WARP_CACHE_PATH:-/tmp/warpcache} PYTHONUNBUFFERED=1
R=$PWD; S=$R/benchmarks/mesh_edges_ab; N=$OUT/caches; DEVICE=${DEVICE:-cuda}  # DEVICE=cpu SIZES=32 ROOF_SIZES=16: a smoke run
nvidia-smi --query-gpu=name,driver_version --format=csv > $OUT/gpu.txt
# Roofs' device time (64^2-1024^2 cloth landed on an open 100k-triangle roof), the closed 100k-triangle
# mesh drape (bench, 256^2 and 1024^2), and the samples with a mesh collider, old / new alternating.
OLD_PKG=ab_base_pkg PARTS="device bench samples" SAMPLES_LIST="props rock wave stones crate" ROOF_SIZES=${ROOF_SIZES:-"64 256 1024"} \
    DEVICE=$DEVICE bash $S/commands.sh
PYTHONPATH=/tmp/site python3 $S/points_compare.py $N props rock wave stones crate > $OUT/points_compared.txt
# The mesh pass's registers and stack in each tree's module (Warp's cached sm90 cubins).
for cubin in $WARP_CACHE_PATH/*/wp_usdcloth.kernels.mesh_collide_*/*.cubin; do
  echo "$cubin: $(cuobjdump --dump-resource-usage $cubin | grep -A1 'Function collide_meshes' | tail -1)"
done > $OUT/resource_usage.txt 2>&1
grep -l through_a_gap $WARP_CACHE_PATH/*/wp_usdcloth.kernels.mesh_collide_*/*.cu >> $OUT/resource_usage.txt 2>&1
# The U-fold's throw on the GPU, each tree; the gapped roofs (needs pytest, for tests/conftest.py).
for D in $R/ab_base_pkg $R; do PYTHONPATH=/tmp/site:$D python3 $S/fold_throw.py --device $DEVICE >> $OUT/fold_throw.txt 2>&1; done
for D in $R/ab_base_pkg $R; do PYTHONPATH=/tmp/site:$D python3 $S/gapped_roof.py --device $DEVICE 0.5 2 4 >> $OUT/gapped_roof.txt 2>&1; done
# The crate read as a solid, 3 frames on the GPU: simulate's warning of the points that started inside.
PYTHONPATH=/tmp/site:$R python3 -c "
from pxr import Usd
import usdcloth
crate = Usd.Stage.Open('$R/samples/crate.usda'); crate.SetEditTarget(crate.GetSessionLayer())
crate.GetPrimAtPath('/World/Crate').GetAttribute('cloth:collider:meshVolume').Set('auto')
crate.Export('$N/crate_solid.usda')"
(cd $R && PYTHONPATH=/tmp/site:$R python3 -m usdcloth simulate $N/crate_solid.usda -o $N/crate_solid.usdc --frames 1:3 \
    --device $DEVICE --no-progress > $OUT/crate_solid.txt 2>&1)

# A GPU A/B of a mesh's edges (closed meshes fc3a0ed, open ones dadc6a9/b4b0c84) against the tree
# before them (ab_old_pkg: `git archive 5111c67 usdcloth plugins`, carried to the device), on one GPU machine, after the wheels' calls (five
# parts of 45 MB, as in ../results/2026-12-24-h200-deep-tangles/commands.sh). Written in the
# thirty-fifth session, when no device machine could be had (smoke run on the CPU: DEVICE=cpu
# SIZES=32 SAMPLES_LIST="props props_n4" ROOF_SIZES=16); samples, bench and roofs run on an H100
# in the thirty-sixth (BENCHMARKS.md, twenty-ninth run). Results go under $OUT.
# Run from the repository root: bash benchmarks/mesh_edges_ab/commands.sh
export WARP_CACHE_PATH=${WARP_CACHE_PATH:-/tmp/warpcache} PYTHONUNBUFFERED=1
DEVICE=${DEVICE:-cuda}; SIZES=${SIZES:-256,1024}; SAMPLES_LIST=${SAMPLES_LIST:-"props rock wave props_n1 props_n2 props_n3 props_n4"}
PARTS=${PARTS:-"samples bench roofs device"}  # which of the four to run
R=$PWD; S=$R/benchmarks/mesh_edges_ab; N=$OUT/caches; mkdir -p $N
for seed in 1 2 3 4; do PYTHONPATH=/tmp/site python3 $S/nudge.py $R/samples/props.usda $R/samples/props_n$seed.usda 1e-6 $seed; done
# OLD_PKG names the old tree (default ab_old_pkg); e.g. OLD_PKG=ab_prev_pkg for `git archive 0287d32`.
tree() { case $1 in old) echo $R/${OLD_PKG:-ab_old_pkg};; *) echo $R;; esac; }
# Each run from inside its tree: python -m puts the working folder's usdcloth first.
for t in old new; do D=$(tree $t); [[ $PARTS == *samples* ]] || break
  for s in $SAMPLES_LIST; do
    (cd $D && PYTHONPATH=/tmp/site:$D python3 -m usdcloth simulate $R/samples/$s.usda -o $N/${t}_$s.usdc \
      --device $DEVICE 2>&1 | tail -1 | sed "s/^/$t $s: /" >> $OUT/samples.txt)
  done
done
rm -f $R/samples/props_n*.usda
# The mesh drape over 100k triangles (10 x 1, contact strain limit on), old / new twice.
for t in old new old new; do D=$(tree $t); [[ $PARTS == *bench* ]] || break
  (cd $D && PYTHONPATH=/tmp/site:$D python3 -m usdcloth bench --scene mesh --sizes $SIZES --collider-triangles 100000 \
    --frames 48 --device $DEVICE 2>&1 | grep "^mesh" | sed "s/^/$t /" >> $OUT/bench.txt)
done
# An open, corrugated roof of 100k triangles (open_roofs.py): the cloth lands across its ridges,
# old / new twice, and how far below the roof each run's cloth went (roof_gap.py).
ROOF_SIZES=${ROOF_SIZES:-"64 256"}
for n in $ROOF_SIZES; do PYTHONPATH=/tmp/site:$R python3 $S/open_roofs.py $N/roofs_$n.usda $n; done
# The device time of a frame once the cloth has landed on each roof (device_time.py, no
# writing), old / new twice; run from benchmarks/mesh_edges_ab so that each imports its own tree.
for t in old new old new; do D=$(tree $t); [[ $PARTS == *device* ]] || break
  for n in $ROOF_SIZES; do
    PYTHONPATH=/tmp/site:$D python3 $S/device_time.py $N/roofs_$n.usda "$t roofs $n" 2>&1 | tail -1 >> $OUT/device_time.txt
  done
done
for t in old new old new; do D=$(tree $t); [[ $PARTS == *roofs* ]] || break
  for n in $ROOF_SIZES; do
    (cd $D && PYTHONPATH=/tmp/site:$D python3 -m usdcloth simulate $N/roofs_$n.usda -o $N/${t}_roofs_$n.usdc \
      --device $DEVICE 2>&1 | tail -1 | sed "s/^/$t roofs $n: /" >> $OUT/roofs.txt)
    PYTHONPATH=/tmp/site:$R python3 $S/roof_gap.py $N/${t}_roofs_$n.usdc | sed "s/^/$t roofs $n: /" >> $OUT/roofs.txt
  done
done

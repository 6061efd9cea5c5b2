# Thirty-third GPU run (one H100, thirty-eighth session): the mesh drape's bytes a point, 0ce4449
# (the welded pieces' array only where a gap joined pieces) against afcd46b (ab_head_pkg, carried),
# 24 frames, one run each, after the four wheel parts' calls, the wheels installed in the fourth:
for t in old new; do D=$PWD; [ $t = old ] && D=$PWD/ab_head_pkg
  (cd $D && PYTHONPATH=/tmp/site:$D python3 -m usdcloth bench --scene mesh --sizes 256,1024 \
      --collider-triangles 100000 --frames 24 --device cuda --json $OUT/bench_$t.json | grep "^mesh" | sed "s/^/$t /" >> $OUT/bench.txt)
done
# bytes.txt: each row's points, device_bytes_per_point (unrounded) and graph ms/frame from the JSON.

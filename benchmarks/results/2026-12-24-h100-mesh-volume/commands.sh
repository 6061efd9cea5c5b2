# Thirty-second GPU run (one H100, thirty-eighth session): c724b3d (gap joins, the welded pieces'
# array, closed meshes read across seams, repeats, cloth:collider:meshVolume) against afcd46b
# (ab_head_pkg = `git archive afcd46b usdcloth plugins`, carried). After the four wheel parts'
# calls, in the fourth (carry small_03, ab_head_pkg), the wheels installed (../shared/device/README.md
# from the repository root), one call:
OLD_PKG=ab_head_pkg PARTS="device bench samples" SAMPLES_LIST="props rock wave stones" ROOF_SIZES="64 256 1024" \
    bash benchmarks/mesh_edges_ab/commands.sh
# then every time sample's points of each sample compared old to new (points_compared.txt), and
# cuobjdump --dump-resource-usage on /tmp/warpcache/1.19.0/wp_usdcloth.kernels.mesh_collide_*/*.cubin.

# Thirty-first GPU run (one H100, thirty-eighth session): 57d368f (pieces joined across gaps, an
# open mesh's face met from behind no crossing) against afcd46b (ab_head_pkg = `git archive afcd46b
# usdcloth plugins`, carried). After the four wheel parts' calls, in the fourth (carry small_03,
# ab_head_pkg), the wheels installed (../shared/device/README.md from the repository root):
OLD_PKG=ab_head_pkg PARTS="device bench" ROOF_SIZES="64 256 1024" bash benchmarks/mesh_edges_ab/commands.sh
# then cuobjdump --dump-resource-usage on /tmp/warpcache/1.19.0/wp_usdcloth.kernels.mesh_collide_*/*.cubin.
# The next call (carry ab_head_pkg): the samples, and every time sample's points compared old to new
OLD_PKG=ab_head_pkg PARTS=samples SAMPLES_LIST="props rock wave stones tablecloth" bash benchmarks/mesh_edges_ab/commands.sh
# (points_compared.txt: the largest difference of any point over every time sample of each cache).
# `git log -1` on the device printed afcd46b; the mesh pass module it built
# from the working tree holds 57d368f's side_of_code.

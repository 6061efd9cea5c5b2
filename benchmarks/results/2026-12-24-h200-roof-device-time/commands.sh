# Thirtieth GPU run (one H200, thirty-eighth session, commit afcd46b): the device time of a frame
# on open_roofs.py's roofs once the cloth has landed, this tree against two before it. After the
# four wheel parts' calls (.device-wheels/small_00..03, carried one a call), with ab_old_pkg =
# `git archive 5111c67 usdcloth plugins` and ab_prev_pkg = `git archive 0287d32 usdcloth plugins`:
# call 1 (carry small_03, ab_old_pkg): install the wheels (../shared/device/README.md from the repository root), then
PARTS=device ROOF_SIZES="64 256 1024" bash benchmarks/mesh_edges_ab/commands.sh   # -> device_time_vs_5111c67.txt
# call 2 (carry ab_prev_pkg):
OLD_PKG=ab_prev_pkg PARTS=device ROOF_SIZES="64 256 1024" bash benchmarks/mesh_edges_ab/commands.sh   # -> device_time_vs_0287d32.txt
# call 3: cuobjdump --dump-resource-usage on /tmp/warpcache/1.19.0/wp_usdcloth.kernels.mesh_collide_*/*.cubin

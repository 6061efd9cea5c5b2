"""usdcloth's CLI with the collision module compiled without floating-point contraction (Warp's
fuse_fp off: no multiply-add fused): run_unfused.py TREE simulate ARGS... from TREE's package."""
import sys

sys.path.insert(0, sys.argv[1])
import warp as wp  # noqa: E402

import usdcloth.kernels.collide as collide  # noqa: E402
from usdcloth.cli import main  # noqa: E402

wp.get_module(collide.__name__).options["fuse_fp"] = False
sys.exit(main(sys.argv[2:]))

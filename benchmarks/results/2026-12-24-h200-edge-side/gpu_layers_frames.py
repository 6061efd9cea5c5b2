"""The layers sample on the GPU at several substep counts: crossed edges per frame and max strain."""
import json, os, sys, tempfile
from usdcloth.reader import ReadOptions
from usdcloth.simulate import simulate

tree = sys.argv[1]
for substeps in (20, 25, 30, 40):
    out = os.path.join(tempfile.mkdtemp(), "layers.usdc")
    r = simulate(os.path.join(os.getcwd(), "samples", "layers.usda"), out,
                 options=ReadOptions(substeps=substeps, max_strain=0.0), device=os.environ.get("DEVICE", "cuda"))
    print(json.dumps({"tree": tree, "substeps": substeps, "ms_per_frame": round(r.ms_per_frame, 3),
                      "max_strain": round(r.max_strain, 5), "crossings": [m.self_crossings for m in r.metrics]}),
          flush=True)

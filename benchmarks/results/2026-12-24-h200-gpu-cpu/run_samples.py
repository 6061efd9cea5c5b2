"""Every sample simulated at its own settings on one device (and the layers sample at 20
substeps), each cache written to OUT_DIR as <device>_<sample>.usdc with its metrics sidecar,
to be compared point by point with another device's (compare.py)."""
import os, sys, time
from usdcloth.reader import ReadOptions
from usdcloth.simulate import simulate

device, out_dir = sys.argv[1], sys.argv[2]
samples = os.path.join(os.getcwd(), "samples")
cases = [(name, ReadOptions()) for name in ("cape", "curtain", "flag", "hanging_grid", "layers", "props", "rock",
                                             "stones", "tablecloth", "wave")]
cases.append(("layers_20", ReadOptions(substeps=20, max_strain=0.0)))
for label, options in cases:
    name = "layers" if label == "layers_20" else label
    started = time.perf_counter()
    result = simulate(os.path.join(samples, name + ".usda"), os.path.join(out_dir, f"{device}_{label}.usdc"),
                      options=options, device=device)
    print(label, device, f"{result.ms_per_frame:.2f} ms/frame", f"{time.perf_counter() - started:.1f} s",
          "max strain", max(m.strain_max for m in result.metrics),
          "crossings last", result.metrics[-1].self_crossings, flush=True)

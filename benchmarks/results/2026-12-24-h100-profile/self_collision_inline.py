# Run inline on the H100 (thirty-first session, working tree before the self-collision commit,
# Warp 1.19.0): the tablecloth and hanging grid samples with cloth:selfCollision forced on, CPU
# against CUDA, and CUDA without it. Its output is self_collision.txt.
import time, dataclasses, numpy as np
from usdcloth.reader import read_stage
from usdcloth.model import build_model
from usdcloth.solver import Solver
for name in ("tablecloth", "hanging_grid"):
    scene = read_stage(f"samples/{name}.usda")
    out = {}
    for flag in (False, True):
        sc = dataclasses.replace(scene, cloths=[dataclasses.replace(c, self_collision=flag) for c in scene.cloths])
        model = build_model(sc)
        for dev in ("cpu", "cuda"):
            if dev == "cpu" and not flag: continue
            s = Solver(model, frame_dt=scene.frame_dt, substeps=scene.settings.substeps, device=dev,
                       contact_strain_limit=scene.settings.contact_strain_limit)
            s.step_frame(); s.positions()
            t = time.perf_counter()
            for f in range(23): s.step_frame()
            x = s.positions(); ms = (time.perf_counter() - t) / 23 * 1e3
            out[(flag, dev)] = x
            print(name, "self" if flag else "plain", dev, "graph", s._graph is not None, "%.3f ms/frame" % ms, flush=True)
    print(name, "cpu vs cuda with self-collision, max |dx| %.5f m" % np.abs(out[(True, "cpu")] - out[(True, "cuda")]).max())

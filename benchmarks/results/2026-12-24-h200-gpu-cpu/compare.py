"""Point-by-point difference of two devices' caches of each sample (run_samples.py's files):
for each sample the largest |x_gpu - x_cpu| over every frame and point, at the last frame,
the RMS at the last frame, each also as % of the cloth's size (its points' bounding-box
diagonal at the first frame), and the first frame where the largest passes 1 mm; in metres."""
import json, sys
import numpy as np
from pxr import Sdf

folder_a, folder_b, device_a, device_b = sys.argv[1:5]
labels = sys.argv[5:]


def cache_points(path):
    """{time: (points, 3) float64 [m]} of every prim's time-sampled ``points`` in the cache
    layer itself (read with Sdf: its sublayer, the input stage, need not resolve here)."""
    layer = Sdf.Layer.FindOrOpen(path)
    meters = layer.pseudoRoot.GetInfo("metersPerUnit") if layer.pseudoRoot.HasInfo("metersPerUnit") else 0.01
    paths = []
    layer.Traverse(Sdf.Path.absoluteRootPath,
                   lambda p: paths.append(p) if p.IsPropertyPath() and p.name == "points" else None)
    frames = {}
    for attr in sorted(paths):
        for t in layer.ListTimeSamplesForPath(attr):
            frames.setdefault(t, []).append(np.asarray(layer.QueryTimeSample(attr, t), dtype=np.float64) * meters)
    return {t: np.concatenate(v) for t, v in sorted(frames.items())}


for label in labels:
    a = cache_points(f"{folder_a}/{device_a}_{label}.usdc")
    b = cache_points(f"{folder_b}/{device_b}_{label}.usdc")
    times = sorted(set(a) & set(b))
    first = a[times[0]]
    size = float(np.linalg.norm(first.max(axis=0) - first.min(axis=0)))
    largest = [float(np.abs(a[t] - b[t]).max()) for t in times]
    last = a[times[-1]] - b[times[-1]]
    past_1mm = next((t for t, d in zip(times, largest) if d > 1e-3), None)
    print(json.dumps({"sample": label, "frames": len(times), "size": round(size, 4),
                      "identical_frames": int(sum(d == 0.0 for d in largest)),
                      "max_diff": max(largest), "max_diff_pct": 100 * max(largest) / size,
                      "last_max_diff": largest[-1], "last_rms": float(np.sqrt((last ** 2).sum(axis=1).mean())),
                      "last_rms_pct": 100 * float(np.sqrt((last ** 2).sum(axis=1).mean())) / size,
                      "first_frame_past_1mm": past_1mm}))

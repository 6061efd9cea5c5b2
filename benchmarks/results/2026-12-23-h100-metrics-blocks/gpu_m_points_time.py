"""The frames' device pass at 1M points on the GPU: its kernel alone (50 launches between
two waits) and begin + finish a frame (kernel, the bounds' reset, the copies back)."""
import functools
import itertools
import sys
import time
import types

import numpy as np

from usdcloth import device_points
from usdcloth.warp_runtime import init_warp

wp = init_warp()
device = wp.get_device(sys.argv[1] if len(sys.argv) > 1 else "cuda")
n = 1024 * 1024
rng = np.random.default_rng(1)
world = wp.array(rng.normal(0.0, 1.0, (n, 3)).astype(np.float32), dtype=wp.vec3, device=device)
solver = types.SimpleNamespace(wp=wp, device=device, scratch_between_frames=wp.empty(n, dtype=wp.vec3, device=device))
matrix = np.eye(4)
matrix[:3, :3] = [[1, 0, 0], [0, 0, 1], [0, -1, 0]]
matrix[3, :3] = [0.0, 1.5, 0.0]
targets = [wp.empty(n, dtype=wp.vec3, device="cpu", pinned=device.is_cuda) for _ in range(2)]
on_device = device_points.DevicePoints(solver, [types.SimpleNamespace(start=0, count=n)], [[matrix]], [[False]], 1.0,
                                       functools.partial(next, itertools.cycle(enumerate(targets))), 2)
done = on_device.finish(on_device.begin(0, world))
points = world.numpy() @ matrix[:3, :3].astype(np.float32) + matrix[3, :3].astype(np.float32)
print("extent equal to numpy's:", np.allclose(done.extents[0], [points.min(0), points.max(0)], atol=1e-6),
      "points max difference", float(np.abs(done.points - points).max()))
for repeat in range(3):
    wp.synchronize_device(device)
    started = time.perf_counter()
    for _ in range(50):
        on_device._launch.launch()
    wp.synchronize_device(device)
    kernel = (time.perf_counter() - started) / 50 * 1e3
    started = time.perf_counter()
    for frame in range(50):
        on_device.finish(on_device.begin(frame, world))
    frame_ms = (time.perf_counter() - started) / 50 * 1e3
    print(f"kernel alone {kernel:.4f} ms, begin + finish {frame_ms:.4f} ms a frame")

"""Where simulate's frames go on the GPU: CUDA events around each frame's stream work
(the frame graph, the metrics, the copy back) and the device's idle time between frames,
for simulate as is, with the writer's frames dropped, and with the metrics dropped too."""
import sys, time, tempfile, statistics
from pathlib import Path
sys.path.insert(0, "benchmarks")
import warp as wp
import usdcloth  # noqa: F401
from usdcloth import solver as solver_mod, metrics as metrics_mod, writer as writer_mod
from usdcloth.simulate import simulate
from simulate_large import write_stage

wp.init()
print("usdcloth from", solver_mod.__file__)
DEVICE = "cuda" if wp.is_cuda_available() else "cpu"
if DEVICE == "cpu":  # a dry run of the script's logic: host clocks for events
    class _Stamp:
        t = 0.0
    wp.Event = lambda *a, **k: _Stamp()
    def _record(event):
        event.t = time.perf_counter()
    wp.record_event = _record
    wp.get_event_elapsed_time = lambda a, b, synchronize=True: 1000.0 * (b.t - a.t)
POOL = [wp.Event("cuda:0", enable_timing=True) for _ in range(4000)]
MARKS = []  # (label, frame, event, host seconds)
FRAME = [0]


def mark(label):
    event = POOL[len(MARKS)]
    wp.record_event(event)
    MARKS.append((label, FRAME[0], event, time.perf_counter()))


original_step = solver_mod.Solver.step_frame
original_begin = solver_mod.Solver.begin_readback
original_record = metrics_mod.MetricsProbe.record
original_write = writer_mod.CacheWriter.write_frame
state = {"on": False}


def step_frame(self):
    if not state["on"] or self.awaits_capture:
        return original_step(self)
    FRAME[0] += 1
    mark("step0")
    original_step(self)
    mark("step1")


def begin_readback(self, velocities=False):
    slot = original_begin(self, velocities)
    if state["on"] and MARKS:
        mark("copy1")
    return slot


def record(self, row, frame):
    if state.get("no_metrics"):
        return
    original_record(self, row, frame)
    if state["on"] and MARKS:
        mark("metrics1")


def write_frame(self, *args, **kwargs):
    if state.get("no_write"):
        return
    return original_write(self, *args, **kwargs)


solver_mod.Solver.step_frame = step_frame
solver_mod.Solver.begin_readback = begin_readback
metrics_mod.MetricsProbe.record = record
writer_mod.CacheWriter.write_frame = write_frame


def analyse(name, wall_ms):
    wp.synchronize()
    by_frame = {}
    for label, frame, event, host in MARKS:
        by_frame.setdefault(frame, {})[label] = (event, host)
    frames = sorted(by_frame)[5:-1]
    rows = {k: [] for k in ("graph", "metrics", "copy", "idle", "gpu frame", "host frame")}
    for f in frames:
        here, after = by_frame[f], by_frame[f + 1]
        def t(label, marks=here):  # ms from the frame's first mark to ``label``
            return wp.get_event_elapsed_time(marks["step0"][0], marks[label][0])
        rows["graph"].append(t("step1"))
        if "metrics1" in here:
            rows["metrics"].append(t("metrics1") - t("step1"))
            rows["copy"].append(t("copy1") - t("metrics1"))
        else:
            rows["copy"].append(t("copy1") - t("step1"))
        rows["idle"].append(wp.get_event_elapsed_time(here["copy1"][0], after["step0"][0]))
        rows["gpu frame"].append(wp.get_event_elapsed_time(here["step0"][0], after["step0"][0]))
        rows["host frame"].append(1000.0 * (after["step0"][1] - here["step0"][1]))
    print(f"== {name}: wall {wall_ms:.3f} ms/frame over {len(frames)} frames")
    for key, values in rows.items():
        if values:
            print(f"   {key:>10}: median {statistics.median(values):.4f}  mean {statistics.fmean(values):.4f}  "
                  f"min {min(values):.4f}  max {max(values):.4f} ms")
    idle = rows["idle"]
    print(f"   frames with idle > 5 us: {sum(v > 0.005 for v in idle)} of {len(idle)}")


size = int(sys.argv[1]) if len(sys.argv) > 1 else 64
frames = int(sys.argv[2]) if len(sys.argv) > 2 else 240
modes = sys.argv[3].split(",") if len(sys.argv) > 3 else ["full", "no_write", "no_metrics"]
with tempfile.TemporaryDirectory() as folder:
    stage = Path(folder) / "in.usdc"
    write_stage(stage, size, frames)
    for mode in modes:
        MARKS.clear(); FRAME[0] = 0
        state.clear(); state["on"] = True
        if mode in ("no_write", "no_metrics"):
            state["no_write"] = True
        if mode == "no_metrics":
            state["no_metrics"] = True
        started = time.perf_counter()
        try:
            result = simulate(str(stage), str(Path(folder) / f"out_{mode}.usdc"), device=DEVICE)
        except Exception as error:  # the summary of a run without metrics
            print(mode, "raised", repr(error)[:200])
            continue
        analyse(f"{size}^2 {mode}", result.ms_per_frame)

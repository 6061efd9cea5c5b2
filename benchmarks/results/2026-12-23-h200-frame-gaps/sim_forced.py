"""simulate_large.py with the device pass's threshold under a transform set from MOVED_MIN."""
import os, sys
sys.path.insert(0, "benchmarks")
from usdcloth.writer import CacheWriter
CacheWriter.device_points_min_points_moved = int(os.environ["MOVED_MIN"])
import simulate_large
simulate_large.main()

"""Warp kernels, one Python module (so one Warp module, compiled on demand) per
solver feature: a scene compiles only the modules its features use."""

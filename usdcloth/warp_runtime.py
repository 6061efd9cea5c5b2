"""Warp at the edge of the package: a quiet import and initialisation, and the
choice of device. Every stage that runs Warp code (the model's compiled
colouring, the solver, the previewer) starts here, so none depends on another
stage for it.
"""

from __future__ import annotations

import os
import sys
import tempfile

from .errors import UsdClothError

_warp_ready = False


def init_warp():
    """Import and initialise Warp quietly; returns the module.

    Warp's native library prints a driver warning on machines without a GPU;
    on the CPU path that is expected, so it is filtered out of stderr.
    """
    import warp as wp

    global _warp_ready
    if not _warp_ready:
        wp.config.log_level = wp.LOG_ERROR  # no banner or per-module compile lines in CLI output
        wp.config.enable_backward = False  # forward simulation only: no adjoints, faster compiles
        with tempfile.TemporaryFile(mode="w+") as captured:
            sys.stderr.flush()
            saved = os.dup(2)
            os.dup2(captured.fileno(), 2)
            try:
                wp.init()
            finally:
                os.dup2(saved, 2)
                os.close(saved)
            captured.seek(0)
            for line in captured:
                if "CUDA driver" not in line:
                    sys.stderr.write(line)
        _warp_ready = True
    return wp


def resolve_device(name: str | None) -> str:
    """'cpu', 'cuda', 'cuda:N', or None for CUDA when present, else the CPU."""
    wp = init_warp()
    if name is None:
        return "cuda" if wp.is_cuda_available() else "cpu"
    if name != "cpu" and not name.startswith("cuda"):
        raise UsdClothError(f"--device must be cpu, cuda or cuda:N, got {name!r}")
    if name.startswith("cuda"):
        if not wp.is_cuda_available():
            raise UsdClothError(f"--device {name}: no CUDA device is available here; use --device cpu")
        try:
            wp.get_device(name)
        except (RuntimeError, ValueError):
            raise UsdClothError(f"--device {name}: no such device") from None
    return name

"""The Blender extension, headless in real Blender (the bpy package in its own virtual
environment: it needs numpy < 2 and bundles a USD that clashes with usd-core).

Runs when USDCLOTH_BPY_PYTHON names that environment's Python (.ci/run sets it up);
skipped otherwise. Blender's user folders go to a temporary directory, so no real
Blender configuration is touched.
"""

import json
import os
import shutil
import subprocess
import sys

import numpy as np
import pytest
from conftest import REPO_ROOT

BPY_PYTHON = os.environ.get("USDCLOTH_BPY_PYTHON")
pytestmark = pytest.mark.skipif(not BPY_PYTHON, reason="USDCLOTH_BPY_PYTHON (a Python with bpy) is not set")


def usdcloth_executable() -> str:
    found = shutil.which("usdcloth", path=os.path.dirname(sys.executable)) or shutil.which("usdcloth")
    assert found, "the usdcloth console script is not installed"
    return found


def test_the_extension_simulates_a_pinned_plane_over_a_sphere(tmp_path):
    sys.path.insert(0, str(REPO_ROOT / "plugins" / "blender"))
    from build_extension import build

    archive = build(tmp_path / "usdcloth_blender.zip")
    report = tmp_path / "report.json"
    environment = dict(os.environ, BLENDER_USER_RESOURCES=str(tmp_path / "blender_user"))
    result = subprocess.run([BPY_PYTHON, str(REPO_ROOT / "tests" / "blender" / "run_addon.py"), str(archive),
                             usdcloth_executable(), str(report)], cwd=tmp_path, env=environment,
                            capture_output=True, text=True, timeout=600)
    assert result.returncode == 0, result.stdout[-2000:] + result.stderr[-2000:]
    data = json.loads(report.read_text())
    assert data["result"] == ["FINISHED"] and data["object_path"] == "/root/Grid/Grid"
    assert data["again"] == ["FINISHED"]  # simulating again replaces the cache
    assert data["input_max_strain"] == pytest.approx(0.2)  # the panel's max strain reached the stage
    assert data["input_prolongation"] is False  # and its coarse-levels switch
    assert data["input_strain_limit"] is False  # and its contact strain limit
    assert data["modifiers_after_second_run"] == ["usdcloth"] and data["cache_files_after_second_run"] == 1
    for frame in ("1", "12", "24"):  # the timeline plays exactly the cached samples
        np.testing.assert_allclose(np.array(data["evaluated"][frame]), np.array(data["cached"][frame]), atol=1e-6)
    start, end = np.array(data["world"]["1"]), np.array(data["world"]["24"])
    pinned = data["pinned"]
    np.testing.assert_allclose(end[pinned], start[pinned], atol=1e-5)
    assert end[:, 2].min() < start[:, 2].min() - 0.2  # it draped down
    distance = np.linalg.norm(end - np.array(data["sphere_centre"]), axis=1)
    # Blender's UV sphere is faceted: its faces lie up to r (1 - cos(pi / 16)) = 5 mm inside the radius.
    assert distance.min() > data["sphere_radius"] - 0.006  # nothing inside the sphere
    assert distance.min() < data["sphere_radius"] + 0.02  # but lying on it
    assert data["cleared"] == ["FINISHED"] and data["modifiers_after_clear"] == []
    # The second run's files replaced the first's; Clear Cache removed them too.
    assert data["files_before_clear"] == ["Scene_0002_cloth.usdc", "Scene_0002_input.usdc"]
    assert data["files_after_clear"] == []

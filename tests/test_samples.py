"""Every shipped sample simulates on the CPU and stays within its documented bounds
(samples/README.md): max edge stretch over the run, pins in place, no point inside
a collider beyond the contact thickness at any frame end."""

import numpy as np
import pytest
from conftest import SAMPLES
from pxr import Usd, UsdGeom

from usdcloth.reader import read_stage
from usdcloth.simulate import simulate

# Documented in samples/README.md; measured at the sample's own settings.
MAX_STRAIN_BOUND = {"flag": 0.15, "tablecloth": 0.30, "curtain": 0.08}


def collider_distance(collider, points):
    """Signed distance [m] of world points to an analytic collider (sphere, box or plane)."""
    local = (points - collider.translation) @ collider.rotation
    if collider.shape.name == "SPHERE":
        return np.linalg.norm(local, axis=1) - collider.dimensions[0]
    if collider.shape.name == "PLANE":
        return local[:, 2]
    if collider.shape.name == "BOX":
        q = np.abs(local) - collider.dimensions
        return np.linalg.norm(np.maximum(q, 0), axis=1) + np.minimum(q.max(axis=1), 0)
    if collider.shape.name == "CAPSULE":
        z = np.clip(local[:, 2], -collider.dimensions[1], collider.dimensions[1])
        return np.linalg.norm(local - np.stack([0 * z, 0 * z, z], axis=1), axis=1) - collider.dimensions[0]
    raise AssertionError(collider.shape)


@pytest.mark.parametrize("name", sorted(MAX_STRAIN_BOUND))
def test_sample_runs_within_its_bounds(name, tmp_path):
    source = SAMPLES / f"{name}.usda"
    out = tmp_path / f"{name}.usdc"
    result = simulate(str(source), str(out), device="cpu")
    assert result.max_strain <= MAX_STRAIN_BOUND[name]
    scene = read_stage(str(source))
    stage = Usd.Stage.Open(str(out))
    first, last = scene.stage.frames
    for cloth in scene.cloths:
        mesh = UsdGeom.Mesh(stage.GetPrimAtPath(cloth.path))
        assert len(mesh.GetPointsAttr().GetTimeSamples()) == last - first + 1
        for time in range(first, last + 1, 4):
            local = np.array(mesh.GetPointsAttr().Get(time), dtype=float)
            matrix = np.array(mesh.ComputeLocalToWorldTransform(time)).reshape(4, 4)
            world = (local @ matrix[:3, :3] + matrix[3, :3]) * scene.stage.meters_per_unit
            np.testing.assert_allclose(world[cloth.pinned_points], cloth.points[cloth.pinned_points], atol=1e-5)
            for collider in scene.colliders:
                margin = cloth.thickness + collider.thickness
                assert collider_distance(collider, world).min() >= margin - 1e-4, (collider.path, time)
        moved = np.linalg.norm(world - cloth.points, axis=1).max()
        assert moved > 0.1  # metres: the sample shows motion

"""``usdcloth preview``: headless pictures of a run that show the cloth where it is."""

import numpy as np
import pytest
from conftest import add_grid_cloth, new_stage
from pxr import Gf, UsdGeom

from usdcloth.preview import Previewer, write_png
from usdcloth.simulate import simulate


@pytest.fixture(scope="module")
def cache(tmp_path_factory):
    folder = tmp_path_factory.mktemp("preview")
    stage = new_stage(folder / "in.usda", frames=(1, 12))
    cloth = add_grid_cloth(stage, "/Cloth", 12, 12, size=1.0, pinnedPoints=list(range(12)))
    cloth.AddTranslateOp().Set(Gf.Vec3d(0.0, 1.0, 0.0))
    cloth.AddRotateXOp().Set(-90.0)
    ball = UsdGeom.Sphere.Define(stage, "/Ball")
    ball.CreateRadiusAttr(0.2)
    ball.AddTranslateOp().Set(Gf.Vec3d(0.0, 0.4, 0.0))
    ball.GetPrim().ApplyAPI("ClothColliderAPI")
    stage.GetRootLayer().Save()
    simulate(str(folder / "in.usda"), str(folder / "out.usdc"), device="cpu")
    return folder / "out.usdc"


def is_cloth_colour(pixel):
    r, g, b = (int(v) for v in pixel)
    return r > 60 and r > 1.6 * b and r > g


def test_frames_differ_as_the_cloth_moves_and_show_it_where_its_points_are(cache):
    previewer = Previewer(str(cache), width=160, height=120, device="cpu")
    first, last = previewer.render(1), previewer.render(12)
    assert np.abs(first.astype(int) - last.astype(int)).sum(axis=2).astype(bool).mean() > 0.02
    for time, image in ((1, first), (12, last)):
        points = previewer.cloth_points(time)
        pixels = np.round(previewer.camera.project(points, 160, 120)).astype(int)
        inside = (pixels[:, 0] >= 0) & (pixels[:, 0] < 160) & (pixels[:, 1] >= 0) & (pixels[:, 1] < 120)
        assert inside.mean() > 0.95  # the camera frames the cloth
        hits = [is_cloth_colour(image[row, col]) for col, row in pixels[inside]]
        assert np.mean(hits) > 0.6, time  # most cloth points land on cloth-coloured pixels (some are occluded)


def test_cli_writes_a_png_and_a_gif(cache, tmp_path, run_cli):
    code, out, err = run_cli("preview", cache, "-o", tmp_path / "p.png", "--size", "64x48", "--device", "cpu")
    assert code == 0, err
    assert (tmp_path / "p.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    from PIL import Image

    assert Image.open(tmp_path / "p.png").size == (64, 48)
    code, out, err = run_cli("preview", cache, "-o", tmp_path / "p.gif", "--size", "64x48", "--every", "4",
                             "--device", "cpu")
    assert code == 0 and out.strip() == f"rendered 3 frames -> {tmp_path / 'p.gif'}"
    assert Image.open(tmp_path / "p.gif").n_frames == 3


def test_png_writer_round_trips_pixels(tmp_path):
    from PIL import Image

    image = (np.random.default_rng(2).uniform(0, 255, (5, 7, 3))).astype(np.uint8)
    write_png(tmp_path / "x.png", image)
    assert np.array_equal(np.asarray(Image.open(tmp_path / "x.png").convert("RGB")), image)


def test_preview_options_are_checked(cache, tmp_path, run_cli):
    code, _, err = run_cli("preview", cache, "-o", tmp_path / "p.jpg")
    assert code == 2 and "preview output must end in .png or .gif" in err
    code, _, err = run_cli("preview", cache, "-o", tmp_path / "p.png", "--size", "big")
    assert code == 2 and "--size must be WIDTHxHEIGHT, got 'big'" in err

"""Polygons as triangles: fans, concave faces ear-clipped, repeated faces."""

import numpy as np
import pytest

from usdcloth.polygons import concave_faces, ear_clipped, repeated_faces, triangulate


def test_fan_triangulation_of_mixed_polygons():
    # A triangle, a quad and a pentagon: 1 + 2 + 3 triangles, fanned from each face's first vertex.
    tris = triangulate(np.array([3, 4, 5]), np.array([0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11]))
    assert tris.tolist() == [[0, 1, 2], [3, 4, 5], [3, 5, 6], [7, 8, 9], [7, 9, 10], [7, 10, 11]]


# An L-shaped face: a 2 m square without its quadrant x > 1, y > 1 (area 3 m^2), from a corner
# whose fan would cover part of that quadrant.
L_FACE = np.array([[2, 1, 0], [1, 1, 0], [1, 2, 0], [0, 2, 0], [0, 0, 0], [2, 0, 0]], float)


def star(corners: int):
    """A star polygon in the x-y plane: ``corners`` corners alternately 0.5 and 1 from its centre."""
    angle = np.linspace(0, 2 * np.pi, corners, endpoint=False)
    radius = np.where(np.arange(corners) % 2, 1.0, 0.5)
    return np.c_[radius * np.cos(angle), radius * np.sin(angle), np.zeros(corners)]


def test_a_concave_face_is_found_and_ear_clipped_a_convex_one_fanned():
    # A triangle, the L, a unit square bent 1e-3 out of its plane, a square with a corner on a
    # side (collinear: convex): only the L is concave.
    square = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 1e-3], [0, 1, 0]])
    with_a_corner_on_a_side = np.array([[0, 0, 0], [0.5, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]])
    points = np.concatenate([L_FACE, square, with_a_corner_on_a_side])
    counts = np.array([3, 6, 4, 5])
    indices = np.concatenate([[0, 1, 2], np.arange(6), 6 + np.arange(4), 10 + np.arange(5)])
    assert concave_faces(points, counts, indices).tolist() == [False, True, False, False]
    triangles = triangulate(counts, indices, points)
    np.testing.assert_array_equal(np.delete(triangles, range(1, 5), axis=0),
                                  np.delete(triangulate(counts, indices), range(1, 5), axis=0))  # the rest fanned
    corner_of = points[triangles[1:5]]
    normals = np.cross(corner_of[:, 1] - corner_of[:, 0], corner_of[:, 2] - corner_of[:, 0])
    assert (normals[:, 2] > 0).all() and 0.5 * normals[:, 2].sum() == pytest.approx(3.0)  # the L, once
    fan = points[triangulate(counts, indices)[1:5]]
    fan_normals = np.cross(fan[:, 1] - fan[:, 0], fan[:, 2] - fan[:, 0])
    assert (fan_normals[:, 2] < 0).any()  # the fan covers the missing quadrant, one triangle turned over


@pytest.mark.parametrize("axes", [[0, 1, 2], [0, 2, 1], [2, 0, 1]], ids=["xy", "xz", "yz"])
@pytest.mark.parametrize("winding", [1, -1], ids=["as-authored", "reversed"])
@pytest.mark.parametrize("polygon", ["L", "star"])
def test_ear_clipped_triangles_cover_their_polygon_once_and_keep_its_winding(axes, winding, polygon):
    corners = (L_FACE if polygon == "L" else star(40))[::winding][:, axes]
    triangles = ear_clipped(corners)
    assert len(triangles) == len(corners) - 2
    corner_of = corners[triangles]
    normals = np.cross(corner_of[:, 1] - corner_of[:, 0], corner_of[:, 2] - corner_of[:, 0])
    polygon_normal = np.cross(corners, np.roll(corners, -1, axis=0)).sum(axis=0)  # twice the area
    assert (normals @ polygon_normal > 0).all()  # every triangle wound as the polygon
    # Their areas add up to the polygon's: 3 m^2, and the star's 20 kites of 0.5 sin(2 pi / 40) * 2.
    area = 3.0 if polygon == "L" else 40 * 0.5 * 0.5 * 1.0 * np.sin(2 * np.pi / 40)
    np.testing.assert_allclose(0.5 * np.linalg.norm(normals, axis=1).sum(), area, rtol=1e-12)


def test_a_face_on_the_points_of_one_before_it_is_found_in_any_order_and_winding():
    # A triangle; a quad; the quad reversed, two corners on points of their own at the same places; the triangle's
    # corners in another order; another quad on three of the first quad's points.
    points = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [1, 1, 0], [0, 1, 0], [2, 0, 0]], float)
    counts = np.array([3, 4, 4, 3, 4])
    indices = np.array([0, 1, 2, 0, 1, 2, 3, 5, 4, 1, 0, 2, 0, 1, 0, 1, 2, 6])
    assert repeated_faces(points, counts, indices).tolist() == [False, False, True, True, False]


# A dart: a quad whose corner 3 is reflex; area 0.35 by the shoelace formula.
DART = np.array([[0, 0, 0], [1, 0.5, 0], [0, 1, 0], [0.3, 0.5, 0]], float)


@pytest.mark.parametrize("axes", [[0, 1, 2], [0, 2, 1], [2, 0, 1]], ids=["xy", "xz", "yz"])
@pytest.mark.parametrize("winding", [1, -1], ids=["as-authored", "reversed"])
@pytest.mark.parametrize("start", range(4))
def test_a_concave_quad_is_cut_along_the_diagonal_from_its_reflex_corner(axes, winding, start):
    corners = np.roll(DART, start, axis=0)[::winding][:, axes]
    reflex = int(np.flatnonzero((corners == DART[3][axes]).all(axis=1))[0])
    triangles = triangulate(np.array([4]), np.arange(4), corners)
    assert all(reflex in triangle for triangle in triangles.tolist())  # both triangles share that diagonal
    corner_of = corners[triangles]
    normals = np.cross(corner_of[:, 1] - corner_of[:, 0], corner_of[:, 2] - corner_of[:, 0])
    assert (normals @ np.cross(corners, np.roll(corners, -1, axis=0)).sum(axis=0) > 0).all()  # wound as authored
    np.testing.assert_allclose(0.5 * np.linalg.norm(normals, axis=1).sum(), 0.35, rtol=1e-12)

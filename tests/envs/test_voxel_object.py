"""Builder rules for custom connections (spec section 1), checked without EvoGym at test time.

Point counts marked "EvoGym 2.0.0" were measured with `sim.object_pos_at_time(0, "robot")`
(positions matched bit for bit) on the Walker-v0 world.
"""
import dataclasses
import hashlib

import numpy as np
import pytest

from taichi_vox.envs.voxel_object import BL, BR, LEFT, RIGHT, TL, TOP, TR, BOTTOM, build_voxel_object, full_connections
from paper_grids import bridge_grid as _bridge_grid, walker_grid as _walker_grid

EXAMPLE = np.array([[3, 3, 3, 3, 3], [3, 3, 3, 3, 3], [3, 3, 0, 3, 3], [3, 3, 0, 3, 3], [3, 3, 0, 3, 3]])
MIXED = np.array([[1, 2, 3, 4, 0], [4, 0, 2, 1, 3], [3, 3, 0, 0, 2], [0, 1, 4, 2, 2]])
SQUARE3 = np.full((3, 3), 3)


def _digest(obj) -> str:
    h = hashlib.sha256()
    for f in dataclasses.fields(obj):
        v = getattr(obj, f.name)
        if isinstance(v, np.ndarray):
            h.update(f.name.encode()); h.update(str(v.dtype).encode()); h.update(str(v.shape).encode()); h.update(v.tobytes())
        else:
            h.update(repr(v).encode())
    return h.hexdigest()


def _same(a, b) -> None:
    for f in dataclasses.fields(a):
        x, y = getattr(a, f.name), getattr(b, f.name)
        if isinstance(x, np.ndarray):
            assert x.dtype == y.dtype and x.shape == y.shape and x.tobytes() == y.tobytes(), f.name
        else:
            assert x == y, f.name


def _without(grid, *pairs):
    drop = {tuple(sorted(p)) for p in pairs}
    kept = [p for p in full_connections(grid).T.tolist() if tuple(p) not in drop]
    return np.array(kept, dtype=np.int64).reshape(-1, 2).T


# Digests of the builder's output before connections were added (full connectivity only).
@pytest.mark.parametrize("grid, origin, digest", [
    (EXAMPLE, (1, 1), "317c4981330531727aabb2563aa07b6a3d0a12f9e12afe53f77a2bd7776ce558"),
    (MIXED, (3, 2), "b6f9cf8e17216c7be62b2237967687cbefb9eae975113bad90728d0d4cd20ada"),
    (_walker_grid(), (0, 0), "bd7982bc0c51a309ef2ba60c707bc8ba4e56fc3ad6e2641471fb892c367f1511"),
    (_bridge_grid(), (0, 0), "391b880a6b70f9098a7e75a4d8bad92103cc7385e93bb14e0b24b16053c708e1"),
], ids=["example", "mixed", "walker", "bridge"])
def test_default_build_is_unchanged(grid, origin, digest):
    assert _digest(build_voxel_object(grid, origin)) == digest


@pytest.mark.parametrize("grid", [EXAMPLE, MIXED, _bridge_grid(), np.array([[2]]), np.array([[3], [4], [1]])])
def test_explicit_full_connections_equal_default(grid):
    _same(build_voxel_object(grid, (2, 3)), build_voxel_object(grid, (2, 3), full_connections(grid)))


def test_pair_order_and_duplicates_do_not_matter():
    conn = full_connections(MIXED)
    shuffled = np.concatenate([conn[::-1], conn[:, :3]], axis=1)[:, ::-1]
    _same(build_voxel_object(MIXED, (1, 1), conn), build_voxel_object(MIXED, (1, 1), shuffled))


def test_example_body_counts():
    obj = build_voxel_object(EXAMPLE, (1, 1))
    assert (obj.n_cells, obj.n_points, obj.n_edges, len(obj.surface_cells)) == (22, 36, 101, 20)


def test_missing_connection_splits_the_body():
    """2x2 body without the top pair (0, 1): a slit from the top edge down to the centre."""
    grid = np.full((2, 2), 3)
    full = build_voxel_object(grid, (1, 1))
    slit = build_voxel_object(grid, (1, 1), _without(grid, (0, 1)))
    assert full.n_points == 9 and slit.n_points == 11
    left, right = slit.cell_corners[0], slit.cell_corners[1]
    for a, b in ((TR, TL), (BR, BL)):  # coincident corners, separate points
        assert left[a] != right[b]
        assert np.array_equal(slit.positions[left[a]], slit.positions[right[b]])
    assert slit.cell_sides[0, RIGHT] != slit.cell_sides[1, LEFT]
    assert slit.side_surface[0, RIGHT] and slit.side_surface[1, LEFT]
    assert not full.side_surface[0, RIGHT] and not full.side_surface[1, LEFT]
    only_left, only_right = set(left) - set(right), set(right) - set(left)
    assert not any((a in only_left and b in only_right) or (a in only_right and b in only_left)
                   for a, b in slit.edges.tolist())
    # below the slit the cells still meet: the bottom cells share the centre through cell 2
    assert slit.cell_corners[3, TL] == slit.cell_corners[0, BR]
    assert slit.edges.shape[0] == full.edges.shape[0] + 1


def test_missing_connection_with_corner_paths_doubles_the_side():
    """3x3 without (1, 4): every corner is still reached through two sides, so the points stay
    shared, but cells 1 and 4 each get their own spring on the side between them."""
    full = build_voxel_object(SQUARE3, (1, 1))
    cut = build_voxel_object(SQUARE3, (1, 1), _without(SQUARE3, (1, 4)))
    assert cut.n_points == full.n_points == 16
    assert cut.n_edges == full.n_edges + 1
    assert cut.cell_sides[1, BOTTOM] != cut.cell_sides[4, TOP]
    a, b = cut.edges[cut.cell_sides[1, BOTTOM]], cut.edges[cut.cell_sides[4, TOP]]
    assert sorted(a.tolist()) == sorted(b.tolist())
    assert cut.side_surface[1, BOTTOM] and cut.side_surface[4, TOP]


# EvoGym 2.0.0 point counts of the all-actuator 3x3 body with one pair removed
@pytest.mark.parametrize("pair, n_points", [
    ((0, 1), 18), ((0, 3), 17), ((1, 2), 18), ((1, 4), 16), ((2, 5), 17), ((3, 4), 17),
    ((3, 6), 17), ((4, 5), 17), ((4, 7), 16), ((5, 8), 17), ((6, 7), 17), ((7, 8), 17),
])
def test_point_counts_match_evogym(pair, n_points):
    assert build_voxel_object(SQUARE3, (1, 1), _without(SQUARE3, pair)).n_points == n_points


@pytest.mark.parametrize("connections, message", [
    (np.zeros((3, 2), dtype=int), "shape"),
    (np.array([0, 1]), "shape"),
    (np.array([[0.5], [1.0]]), "integer"),
    (np.array([[0], [9]]), "outside the 3x3 grid"),
    (np.array([[-1], [0]]), "outside the 3x3 grid"),
    (np.array([[0], [4]]), "not side by side"),  # diagonal: EvoGym would ignore it
    (np.array([[2], [3]]), "not side by side"),  # across a row break: EvoGym would glue it
    (np.array([[4], [4]]), "not side by side"),
])
def test_bad_connections_are_refused(connections, message):
    with pytest.raises(ValueError, match=message):
        build_voxel_object(SQUARE3, (0, 0), connections)


def test_connection_to_an_empty_cell_is_refused():
    grid = np.array([[3, 0], [3, 3]])
    with pytest.raises(ValueError, match="cell 1 .* is empty"):
        build_voxel_object(grid, (0, 0), np.array([[0, 0, 2], [1, 2, 3]]))


def test_body_split_by_its_connections_is_refused():
    grid = np.array([[3, 3, 3]])
    with pytest.raises(ValueError, match="not connected through its connection list"):
        build_voxel_object(grid, (0, 0), np.array([[0], [1]]))
    with pytest.raises(ValueError, match="not 4-connected"):
        build_voxel_object(np.array([[3, 0, 3]]), (0, 0))


def test_single_cell_needs_no_connections():
    _same(build_voxel_object(np.array([[1]]), (4, 0)), build_voxel_object(np.array([[1]]), (4, 0), np.zeros((2, 0), int)))


@pytest.mark.parametrize("grid, message", [(np.zeros((0, 3)), "non-empty"), (np.array([1, 2]), "2-D"),
                                           (np.array([[6]]), "outside 0..5"), (np.zeros((2, 2)), "no non-empty")])
def test_bad_grids_are_refused(grid, message):
    with pytest.raises(ValueError, match=message):
        build_voxel_object(grid, (0, 0))

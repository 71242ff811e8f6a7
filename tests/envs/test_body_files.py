"""envs.body_files: many bodies from a JSON list, an (N, h, w) .npy or a directory; errors name the item."""
from __future__ import annotations

import json

import numpy as np
import pytest

from taichi_vox.envs.body_files import read_bodies, read_body
from taichi_vox.envs.body_utils import get_full_connectivity

A = np.array([[3, 3, 3], [3, 0, 3]])
B = np.array([[4, 3], [3, 0]])


def test_json_list_with_and_without_connections(tmp_path):
    path = tmp_path / "bodies.json"
    conn = get_full_connectivity(B)
    path.write_text(json.dumps([A.tolist(), {"structure": B.tolist(), "connections": conn.tolist()}]))
    bodies = read_bodies(path)
    assert [b.name for b in bodies] == [f"{path}[0]", f"{path}[1]"]
    np.testing.assert_array_equal(bodies[0].structure, A)
    assert bodies[0].connections is None
    np.testing.assert_array_equal(bodies[1].connections, conn)


def test_one_json_matrix_is_one_body(tmp_path):
    path = tmp_path / "a.json"
    path.write_text(json.dumps(A.tolist()))
    (body,) = read_bodies(path)
    np.testing.assert_array_equal(body.structure, A)


def test_stacked_npy_and_directory_in_name_order(tmp_path):
    stack = tmp_path / "stack.npy"
    np.save(stack, np.stack([A, A * 0 + 3]))
    assert len(read_bodies(stack)) == 2
    d = tmp_path / "structure"
    d.mkdir()
    np.savez(d / "1.npz", B, get_full_connectivity(B))  # EvoGym's np.savez(path, robot, connections)
    np.save(d / "0.npy", A)
    (d / "notes.txt").write_text("ignored")
    bodies = read_bodies(d)
    assert [b.name.rsplit("/", 1)[-1] for b in bodies] == ["0.npy", "1.npz"]
    np.testing.assert_array_equal(bodies[1].structure, B)
    assert bodies[1].connections.shape[0] == 2


@pytest.mark.parametrize("content,words", [
    ([[3, 3], [0, 0], [3, 3]], "[0]: the body is not 4-connected"),
    ([[[1, 1], [1, 1]]], "[0]: the body has no actuator"),
    ([], "non-empty JSON list"),
    ([{"connections": []}], "needs a 'structure' matrix"),
])
def test_bad_json_bodies_name_the_item(tmp_path, content, words):
    path = tmp_path / "bodies.json"
    path.write_text(json.dumps(content))
    with pytest.raises(ValueError, match=None) as err:
        read_bodies(path)
    assert words in str(err.value) and str(path) in str(err.value)


def test_bad_files(tmp_path):
    with pytest.raises(ValueError, match="no such bodies file"):
        read_bodies(tmp_path / "missing.json")
    empty = tmp_path / "empty"
    empty.mkdir()
    with pytest.raises(ValueError, match="no .npz, .npy, .json body files"):
        read_bodies(empty)
    flat = tmp_path / "flat.npy"
    np.save(flat, np.zeros(4))
    with pytest.raises(ValueError, match=r"expected an \(N, h, w\) array"):
        read_bodies(flat)
    bad = tmp_path / "bad.npz"
    bad.write_bytes(b"garbage")
    with pytest.raises(ValueError, match="bad.npz"):
        read_body(bad)

"""load_robot reads bodies as EvoGym's examples save them (np.savez(path, robot, connectivity)),
and .npz with named arrays, .npy and JSON matrices; bad files are refused in one line."""
import json

import numpy as np
import pytest

import taichi_vox
from taichi_vox.envs.body_utils import get_full_connectivity, load_robot, sample_robot

BODY = np.array([[3.0, 3, 3], [3, 0, 3]])


def test_evogyms_saved_structure_round_trips(tmp_path):
    robot, connections = sample_robot((5, 5), rng=np.random.default_rng(0))
    connections = connections[:, :-1]  # a saved list need not be the full one
    path = tmp_path / "0.npz"
    np.savez(path, robot, connections)  # what EvoGym's ga/run.py, bo/run.py and cppn_neat/run.py write
    got_robot, got_connections = load_robot(path)
    np.testing.assert_array_equal(got_robot, robot)
    np.testing.assert_array_equal(got_connections, connections)
    assert got_robot.dtype == np.float64 and got_connections.dtype == np.int64
    assert taichi_vox.load_robot is load_robot


def test_named_arrays_npy_and_json(tmp_path):
    np.savez(tmp_path / "named.npz", structure=BODY, connections=get_full_connectivity(BODY))
    np.save(tmp_path / "body.npy", BODY)
    (tmp_path / "body.json").write_text(json.dumps(BODY.astype(int).tolist()))
    (tmp_path / "both.json").write_text(json.dumps({"body": BODY.astype(int).tolist(),
                                                    "connections": [[0, 1], [1, 2]]}))
    for name in ("named.npz", "body.npy", "body.json"):
        robot, connections = load_robot(tmp_path / name)
        np.testing.assert_array_equal(robot, BODY)
        np.testing.assert_array_equal(connections, get_full_connectivity(BODY))
    np.testing.assert_array_equal(load_robot(tmp_path / "both.json")[1], [[0, 1], [1, 2]])


def test_bad_files_are_refused_naming_the_file(tmp_path):
    np.savez(tmp_path / "conn.npz", BODY, np.zeros((3, 2)))
    np.savez(tmp_path / "range.npz", BODY, np.array([[0], [6]]))
    np.savez(tmp_path / "none.npz", other=BODY)
    (tmp_path / "body.txt").write_text("3 3")
    (tmp_path / "broken.json").write_text("[[3, 3")
    cases = {"missing.npz": "no such body file", "conn.npz": r"\(2, k\)", "range.npz": "0..5",
             "none.npz": "no body array", "body.txt": "unknown body file type", "broken.json": "cannot read"}
    for name, message in cases.items():
        with pytest.raises(ValueError, match=message) as err:
            load_robot(tmp_path / name)
        assert name in str(err.value) and "\n" not in str(err.value)

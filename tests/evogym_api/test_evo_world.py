"""`taichi_vox.EvoWorld` / `WorldObject`: EvoGym's world-building API with EvoGym's behaviour
(grid growth, bounding-box overlap refusals and their messages, pretty_print's text)."""
import contextlib
import io
import json
import subprocess
from pathlib import Path

import numpy as np
import pytest

from taichi_vox import EvoWorld, WorldObject
from taichi_vox.envs.world_file import WorldFileError

ROOT = Path(__file__).resolve().parents[2]
WALKER_JSON = ROOT / "examples" / "evogym_tutorial" / "world_data" / "simple_walker_env.json"
BOX_JSON = ROOT / "examples" / "evogym_tutorial" / "world_data" / "simple_environment.json"
EVOGYM_PYTHON = Path("/work/evogym_venv/bin/python")
OVERLAP = "cannot add object robot to world since it overlaps with an existing object"


def test_from_json_add_from_array_and_the_grid_size():
    world = EvoWorld.from_json(str(WALKER_JSON))
    assert (world.grid_size.x, world.grid_size.y) == (30, 1)
    world.add_from_array("robot", np.array([[3, 1, 4], [0, 2, 3], [3, 3, 0]]), 1, 1)
    assert (world.grid_size.x, world.grid_size.y) == (30, 4)  # grown to hold the robot
    robot = world.objects["robot"]
    assert (robot.pos.x, robot.pos.y) == (1, 1) and robot.is_robot
    np.testing.assert_array_equal(world.grid[3, 1:4], [3, 1, 4])  # row 0 = bottom, as EvoGym stores it
    np.testing.assert_array_equal(robot.structure(), [[3, 1, 4], [0, 2, 3], [3, 3, 0]])


def test_a_bounding_box_over_another_objects_cell_is_refused_with_evogyms_message():
    world = EvoWorld.from_json(str(WALKER_JSON))
    with pytest.raises(ValueError, match=OVERLAP):
        world.add_from_array("robot", np.array([[3, 3]]), 2, 0)
    # the robot's own cell there is empty, but its bounding box holds the box's cell: EvoGym refuses
    world.add_from_array("box", np.array([[1]]), 4, 1)
    with pytest.raises(ValueError, match=OVERLAP):
        world.add_from_array("robot", np.array([[3, 3], [0, 3]]), 4, 1)
    assert "robot" not in world.objects
    world.add_from_array("robot", np.array([[3, 3], [0, 3]]), 6, 1)  # beside it: fine


def test_remove_move_and_translate():
    world = EvoWorld.from_json(str(BOX_JSON))
    box = world.remove_object("box")
    assert "box" not in world.objects and world.grid[7:9, 4:7].sum() == 0
    world.add_object(box)
    world.move_object("box", 10, 3)
    assert (world.objects["box"].pos.x, world.objects["box"].pos.y) == (10, 3)
    with pytest.raises(ValueError, match="cannot move object box to desired location"):
        world.move_object("box", 10, 0)
    assert (world.objects["box"].pos.x, world.objects["box"].pos.y) == (10, 3)  # left where it was
    world.translate_object("box", -2, 1)
    assert (world.objects["box"].pos.x, world.objects["box"].pos.y) == (8, 4)
    with pytest.raises(ValueError, match="world does not contain object named nope"):
        world.remove_object("nope")
    with pytest.raises(ValueError, match="duplicate name: box"):
        world.add_object(world.objects["box"].copy())


def test_world_object_from_array_keeps_connections():
    given = np.array([[0, 0, 1], [1, 2, 3]])  # the pair (2, 3) left out: still one piece
    obj = WorldObject.from_array("square", np.array([[1, 1], [1, 1]]), connections=given)
    np.testing.assert_array_equal(obj.connections(), given)
    assert len(obj.neighbors) == 4 and sum(map(len, obj.neighbors.values())) == 6
    full = WorldObject.from_array("two", np.array([[1, 1]]))
    np.testing.assert_array_equal(full.connections(), [[0], [1]])


def test_malformed_world_json_is_one_line_naming_the_file_and_field(tmp_path):
    bad = json.loads(WALKER_JSON.read_text())
    del bad["objects"]["ground"]["types"]
    path = tmp_path / "broken.json"
    path.write_text(json.dumps(bad))
    with pytest.raises(WorldFileError) as err:
        EvoWorld.from_json(str(path))
    assert "broken.json" in str(err.value) and "objects.ground.types: missing" in str(err.value)
    assert "\n" not in str(err.value)
    with pytest.raises(WorldFileError, match="cannot read the world file"):
        EvoWorld.from_json(str(tmp_path / "missing.json"))


def test_pretty_print_prints_what_evogym_prints():
    world = EvoWorld.from_json(str(BOX_JSON))
    world.add_from_array("robot", np.array([[3, 1], [4, 2]]), 3, 1)
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        world.pretty_print(voxels_per_line=12)
    if not EVOGYM_PYTHON.exists():
        pytest.skip("EvoGym's venv is not here")
    code = ("import numpy as np; from evogym import EvoWorld; "
            f"w = EvoWorld.from_json({str(BOX_JSON)!r}); "
            "w.add_from_array('robot', np.array([[3, 1], [4, 2]]), 3, 1); w.pretty_print(voxels_per_line=12)")
    theirs = subprocess.run([str(EVOGYM_PYTHON), "-c", code], capture_output=True, text=True, timeout=120)
    assert out.getvalue() == theirs.stdout

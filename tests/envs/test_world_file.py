"""World files and worlds as data (spec section 7): loading, errors that name file and field,
EvoGym's add_from_array rules."""
import json
from importlib import resources

import numpy as np
import pytest

from taichi_vox.envs.voxel_object import FIXED, SOFT
from taichi_vox.envs.world_file import (
    WORLD_FILE_NAMES, WorldFileError, WorldObjectSpec, WorldSpec, load_world_file, packaged_world,
)
from taichi_vox.envs.worlds import get_world
from paper_grids import bridge_grid as _bridge_grid, walker_grid as _walker_grid

BODY = np.array([[3, 3, 3], [3, 0, 3]])


def test_packaged_names_are_the_shipped_files():
    folder = resources.files("taichi_vox.envs").joinpath("world_files")
    shipped = sorted(p.name[:-5] for p in folder.iterdir() if p.name.endswith(".json"))
    assert sorted(WORLD_FILE_NAMES) == shipped and len(shipped) == 33


@pytest.mark.parametrize("name", WORLD_FILE_NAMES)
def test_every_packaged_world_loads_and_builds(name):
    world = packaged_world(name)
    assert world.name == name and world.objects
    for spec in world.objects:
        assert spec.connections is None  # every EvoGym file is fully 4-connected
        assert spec.build().n_points > 0


@pytest.mark.parametrize("file, grid, name", [("Walker-v0", _walker_grid(), "ground"),
                                              ("BridgeWalker-v0", _bridge_grid(), "new_object_2")])
def test_paper_worlds_match_the_hand_written_grids(file, grid, name):
    world = packaged_world(file)
    assert world.names == (name,)
    spec = world.object(name)
    assert spec.origin == (0, 0) and np.array_equal(spec.grid, grid) and spec.grid.dtype == grid.dtype
    built = spec.build()
    terrain = get_world("walker" if file == "Walker-v0" else "bridge").terrain
    assert built.positions.tobytes() == terrain.positions.tobytes()
    assert np.array_equal(built.fixed, terrain.fixed)


def test_object_placement_from_file():
    world = packaged_world("Carrier-v0")
    assert world.names == ("package", "ground") and world.grid_size == (100, 8)
    package = world.object("package")
    assert package.origin == (3, 6) and np.array_equal(package.grid, np.full((2, 3), SOFT))
    lifter = packaged_world("Lifter-v0").object("ground")
    # the file lists x = 3..7 at y = 0 (indices 3..7): the bottom world row is the last grid row
    assert lifter.grid[-1].tolist() == [0, 0, 0] + [FIXED] * 5 + [0, 0, 0]


def test_load_world_file_by_path(tmp_path):
    path = tmp_path / "Mine.json"
    path.write_text(resources.files("taichi_vox.envs").joinpath("world_files", "Pusher-v0.json").read_text())
    world = load_world_file(path)
    assert world.name == "Mine" and world.names == ("package", "ground")


def _carrier() -> dict:
    return json.loads(resources.files("taichi_vox.envs").joinpath("world_files", "Carrier-v0.json").read_text())


def _break(data, what):
    pkg = data["objects"]["package"]
    first = str(pkg["indices"][0])
    if what == "types length":
        pkg["types"].pop()
    elif what == "no grid_width":
        del data["grid_width"]
    elif what == "grid_height type":
        data["grid_height"] = "8"
    elif what == "indices type":
        pkg["indices"] = "603"
    elif what == "index type":
        pkg["indices"][1] = 1.5
    elif what == "material":
        pkg["types"][2] = 7
    elif what == "empty material":
        pkg["types"][2] = 0
    elif what == "outside":
        pkg["indices"][0] = 100 * 8 + 5
        pkg["neighbors"][str(100 * 8 + 5)] = pkg["neighbors"].pop(first)
    elif what == "neighbor not in object":
        pkg["neighbors"][first].append(0)
    elif what == "neighbor not adjacent":
        pkg["neighbors"][first].append(pkg["indices"][-1])
    elif what == "missing neighbors entry":
        del pkg["neighbors"][first]
    elif what == "no neighbors":
        del pkg["neighbors"]
    elif what == "duplicate index":
        pkg["indices"][1] = pkg["indices"][0]
    elif what == "not connected":
        for cell in pkg["indices"]:
            pkg["neighbors"][str(cell)] = []
    elif what == "overlap":
        data["objects"]["lid"] = {"indices": [pkg["indices"][0]], "types": [1], "neighbors": {first: []}}
    elif what == "objects type":
        data["objects"] = []
    return data


@pytest.mark.parametrize("what, field, message", [
    ("types length", "objects.package.types", "length 5 != indices length 6"),
    ("no grid_width", "grid_width", "missing"),
    ("grid_height type", "grid_height", "expected int"),
    ("indices type", "objects.package.indices", "expected list"),
    ("index type", "objects.package.indices[1]", "expected int"),
    ("material", "objects.package.types[2]", "material 7 outside 1..5"),
    ("empty material", "objects.package.types[2]", "material 0"),
    ("outside", "objects.package.indices[0]", "outside the 100x8 grid"),
    ("neighbor not in object", "objects.package.neighbors.", "not a cell of this object"),
    ("neighbor not adjacent", "objects.package.neighbors.", "not side by side"),
    ("missing neighbors entry", "objects.package.neighbors", "no entry for cell"),
    ("no neighbors", "objects.package.neighbors", "missing"),
    ("duplicate index", "objects.package.indices[1]", "listed twice"),
    ("not connected", "objects.package", "not connected"),
    ("overlap", "objects.lid", "overlaps object 'package'"),
    ("objects type", "objects", "expected dict"),
])
def test_malformed_file_names_file_and_field(tmp_path, what, field, message):
    path = tmp_path / "Carrier-v0.json"
    path.write_text(json.dumps(_break(_carrier(), what)))
    with pytest.raises(WorldFileError) as info:
        load_world_file(path)
    text = str(info.value)
    assert text.startswith(f"{path}: ") and field in text and message in text, text
    assert isinstance(info.value, ValueError)


def test_invalid_json_names_the_file(tmp_path):
    path = tmp_path / "Broken.json"
    path.write_text("{ not json")
    with pytest.raises(WorldFileError, match="Broken.json: not valid JSON"):
        load_world_file(path)


def test_one_sided_neighbor_lists_connect_both_cells(tmp_path):
    """EvoGym turns every listed (cell, neighbour) into a pair, so one direction is enough."""
    data = _carrier()
    pkg = data["objects"]["package"]
    for cell in pkg["indices"]:
        pkg["neighbors"][str(cell)] = [n for n in pkg["neighbors"][str(cell)] if n > cell]
    path = tmp_path / "OneSided.json"
    path.write_text(json.dumps(data))
    assert load_world_file(path).object("package").connections is None


def test_file_with_a_missing_pair_keeps_its_connections(tmp_path):
    data = _carrier()
    pkg = data["objects"]["package"]  # 3x2 at (3..5, 6..7); cut between (3, 7) and (4, 7)
    a, b = 7 * 100 + 3, 7 * 100 + 4
    pkg["neighbors"][str(a)].remove(b)
    pkg["neighbors"][str(b)].remove(a)
    path = tmp_path / "Cut.json"
    path.write_text(json.dumps(data))
    spec = load_world_file(path).object("package")
    assert spec.connections is not None and spec.connections.shape == (2, 6)
    assert (0, 1) not in set(map(tuple, spec.connections.T.tolist()))  # top-left pair of the local grid
    obj = spec.build()
    assert obj.n_points == 14 and obj.side_surface[0, 1] and obj.side_surface[1, 3]


def test_unknown_packaged_world():
    with pytest.raises(ValueError, match="unknown world file 'Nowhere'.*Walker-v0"):
        packaged_world("Nowhere")
    assert packaged_world("peg.json").names == ("peg",)


def test_add_from_array_refuses_duplicates_and_overlap():
    world = packaged_world("Walker-v0")
    world.add_from_array("robot", BODY, 1, 1)
    with pytest.raises(ValueError, match="already has an object named 'robot'"):
        world.add_from_array("robot", BODY, 10, 1)
    with pytest.raises(ValueError, match="'box' overlaps object 'ground' at cell \\(x=5, y=0\\)"):
        world.add_from_array("box", np.array([[1]]), 5, 0)
    with pytest.raises(ValueError, match="'box' overlaps object 'robot'"):
        world.add_from_array("box", np.array([[1]]), 3, 2)
    world.add_from_array("box", np.array([[1]]), 2, 1)  # the empty cell under the robot's arch
    assert world.names == ("ground", "robot", "box")
    assert world.object("robot").cells()[(1, 2)] == 3


def test_add_from_array_checks_the_object():
    world = WorldSpec("w")
    with pytest.raises(ValueError, match="object 'r'.*not connected through its connection list"):
        world.add_from_array("r", BODY, 0, 0, connections=np.array([[0, 1], [1, 2]]))
    with pytest.raises(ValueError, match="non-negative"):
        world.add_from_array("r", BODY, -1, 0)
    with pytest.raises(KeyError, match="no object 'r'"):
        world.object("r")
    assert world.names == ()


def test_object_spec_is_read_only_and_keeps_connections():
    conn = np.array([[0, 1, 0, 2], [1, 2, 3, 5]])
    spec = WorldObjectSpec("r", BODY, (4, 2), conn)
    conn[0, 0] = 9
    assert spec.connections[0, 0] == 0 and not spec.grid.flags.writeable
    assert spec.build().n_points == WorldObjectSpec("r", BODY, (4, 2)).build().n_points


def test_simulation_order_puts_robots_first_then_names():
    world = WorldSpec("w", (WorldObjectSpec("block_2", np.array([[1]]), (0, 0)),
                            WorldObjectSpec("block_10", np.array([[1]]), (2, 0)),
                            WorldObjectSpec("zbot", BODY, (5, 0))))
    assert [s.name for s in world.simulation_order()] == ["zbot", "block_10", "block_2"]
    assert world.extent == (8, 2)

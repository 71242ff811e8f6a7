"""Fuzzed input (hypothesis): world files, body matrices, connection lists and `evaluate`'s
arguments of random shapes, dtypes, NaNs, huge values, missing fields and bad JSON. Each is either
accepted or refused with a one-line ValueError naming the item -- never another exception, a
hang (hypothesis's deadline) or a kernel error: nothing here reaches Taichi (`evaluate` stops at
the simulation's constructor, which every accepted input reaches).

The number of cases tried per input kind is printed at the end of the module (run with -s).
"""
import json
import math
from collections import Counter

import numpy as np
import pytest
import torch
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import taichi_vox.evaluation as evaluation
import taichi_vox.kernels.simulation as simulation
from taichi_vox.envs.bodies import validate_bodies
from taichi_vox.envs.voxel_object import build_voxel_object
from taichi_vox.envs.world_file import load_world_file, packaged_world, parse_world

CASES = Counter()
OUTCOMES = Counter()
FUZZ = settings(max_examples=150, deadline=2000, database=None, suppress_health_check=[HealthCheck.too_slow])


@pytest.fixture(scope="module", autouse=True)
def report_counts():
    yield
    print("\nfuzzed cases per input kind:", dict(CASES), "outcomes:", dict(OUTCOMES))


def check(kind, call, *names):
    """Run `call`; it must return or raise a one-line ValueError whose message names the item
    (one of `names`). Anything else fails the test."""
    CASES[kind] += 1
    try:
        call()
    except ValueError as exc:
        msg = str(exc)
        assert msg and "\n" not in msg, f"{kind}: message is not one line: {msg!r}"
        assert any(n in msg for n in names), f"{kind}: message names none of {names}: {msg!r}"
        OUTCOMES[kind, "refused"] += 1
        return "refused"
    OUTCOMES[kind, "accepted"] += 1
    return "accepted"


# ---------------------------------------------------------------------------------- values

HUGE = [10 ** 30, -(10 ** 30), 2 ** 63, 2 ** 64 + 1, 1e300, -1e300, float("inf"), float("-inf"), float("nan")]
scalars = st.one_of(st.none(), st.booleans(), st.integers(-10, 10), st.sampled_from(HUGE),
                    st.floats(allow_nan=True, allow_infinity=True), st.text(max_size=4))
json_values = st.recursive(scalars, lambda inner: st.lists(inner, max_size=4) |
                           st.dictionaries(st.text(max_size=4), inner, max_size=4), max_leaves=12)
DTYPES = ["int8", "int16", "int32", "int64", "uint8", "uint64", "float16", "float32", "float64", "bool",
          "complex128", "U2", "object", "datetime64[s]"]


@st.composite
def matrices(draw, low=-2, high=7):
    """A material matrix of a random shape and dtype, perhaps with NaN, inf or a huge value."""
    ndim = draw(st.sampled_from([2, 2, 2, 2, 0, 1, 3]))
    shape = tuple(draw(st.integers(0 if ndim != 2 else 0, 12)) for _ in range(ndim))
    rng = np.random.default_rng(draw(st.integers(0, 2 ** 32 - 1)))
    values = rng.integers(low, high + 1, size=shape)
    arr = values.astype(draw(st.sampled_from(DTYPES)))
    if arr.size and draw(st.booleans()):
        spot = tuple(draw(st.integers(0, n - 1)) for n in arr.shape)
        bad = draw(st.sampled_from(HUGE + [None, "x", 0.5]))
        if arr.dtype.kind in "fcO":
            try:
                arr[spot] = bad
            except (TypeError, ValueError, OverflowError):
                pass
        else:
            try:
                arr = arr.astype(object)
                arr[spot] = bad
            except (TypeError, ValueError, OverflowError):
                pass
    return arr


wild = st.one_of(scalars, st.lists(st.lists(scalars, max_size=4), max_size=4),  # ragged lists
                 st.lists(st.integers(0, 4), max_size=5), st.dictionaries(st.text(max_size=3), scalars, max_size=3))
GOOD_BODIES = st.sampled_from([np.array([[3, 3], [1, 4]]), np.array([[0, 4, 0], [2, 3, 1]], dtype=np.uint8),
                                np.array([[3.0, 1.0]]), [[4, 4], [0, 2]]])
bodies = st.one_of(matrices(), matrices(), matrices(0, 4), wild, GOOD_BODIES)


# ---------------------------------------------------------------------------------- body matrices

@FUZZ
@given(st.lists(bodies, min_size=0, max_size=4) | wild)
def test_body_matrices(given_bodies):
    check("body matrix", lambda: validate_bodies(given_bodies), "body", "bodies")


def test_valid_bodies_pass():
    assert validate_bodies([np.array([[3, 3], [1, 4]], dtype=np.uint8)])[0].dtype == np.int64


# ---------------------------------------------------------------------------------- connection lists

@st.composite
def connection_lists(draw):
    grid = draw(st.sampled_from([np.array([[3, 3, 3]]), np.array([[1, 3], [4, 2]]), np.array([[3, 0], [3, 3]])]))
    H, W = grid.shape
    n = draw(st.integers(0, 6))
    pairs = draw(st.lists(st.tuples(st.integers(-2, H * W + 1), st.integers(-2, H * W + 1)), min_size=n, max_size=n))
    arr = np.array(pairs, dtype=np.int64).reshape(-1, 2).T
    form = draw(st.sampled_from(["T", "pairs", "dtype", "bad value", "wild", "flat", "3d"]))
    if form == "pairs":
        conn = arr.T
    elif form == "dtype":
        conn = arr.astype(draw(st.sampled_from(DTYPES[:-1])))
    elif form == "bad value":
        conn = arr.astype(object if draw(st.booleans()) else np.float64)
        if conn.size:
            bad = draw(st.sampled_from(HUGE + [None, "x", 0.5]))
            if conn.dtype.kind == "f" and not isinstance(bad, (int, float)):
                conn = conn.astype(object)  # a float array cannot hold None or text
            conn[0, 0] = bad
    elif form == "wild":
        conn = draw(wild)
    elif form == "flat":
        conn = arr.reshape(-1)
    elif form == "3d":
        conn = arr.reshape(2, -1, 1)
    else:
        conn = arr
    return grid, conn


@FUZZ
@given(connection_lists())
def test_connection_lists(case):
    grid, conn = case
    check("connection list", lambda: build_voxel_object(grid, (2, 1), connections=conn), "connection", "grid")


# ---------------------------------------------------------------------------------- world files

def _paths(obj, prefix=()):
    yield prefix
    if isinstance(obj, dict):
        for k, v in obj.items():
            yield from _paths(v, prefix + (k,))
    elif isinstance(obj, list):
        for k, v in enumerate(obj):
            yield from _paths(v, prefix + (k,))


def _mutated(doc, path, how, value):
    doc = json.loads(json.dumps(doc))
    if not path:
        return value if how != "delete" else {}
    parent = doc
    for k in path[:-1]:
        parent = parent[k]
    if how == "delete":
        del parent[path[-1]]
    else:
        parent[path[-1]] = value
    return doc


SMALL_WORLD = {"grid_width": 6, "grid_height": 3, "objects": {
    "ground": {"indices": [0, 1, 2, 3, 4, 5], "types": [5, 5, 5, 5, 5, 5],
               "neighbors": {"0": [1], "1": [0, 2], "2": [1, 3], "3": [2, 4], "4": [3, 5], "5": [4]}},
    "box": {"indices": [7, 8], "types": [1, 2], "neighbors": {"7": [8], "8": [7]}}}}
SEEDS = [SMALL_WORLD, json.loads(json.dumps(SMALL_WORLD).replace('"box"', '"robot"').replace("[1, 2]", "[3, 4]"))]


@st.composite
def world_texts(draw):
    doc = draw(st.sampled_from(SEEDS))
    for _ in range(draw(st.integers(1, 3))):
        path = draw(st.sampled_from(list(_paths(doc))))
        how = draw(st.sampled_from(["delete", "replace", "replace"]))
        value = draw(json_values | st.sampled_from([10 ** 12, 10 ** 6, -1, 0, [10 ** 9], {"0": []}]))
        doc = _mutated(doc, path, how, value)
    text = json.dumps(doc)  # NaN and Infinity are written as JSON's NaN / Infinity tokens
    damage = draw(st.sampled_from(["none", "none", "truncate", "garbage", "deep", "long int", "bytes"]))
    if damage == "truncate":
        text = text[:draw(st.integers(0, max(0, len(text) - 1)))]
    elif damage == "garbage":
        at = draw(st.integers(0, len(text)))
        text = text[:at] + draw(st.text(max_size=5)) + text[at:]
    elif damage == "deep":
        text = "[" * 100000 + "]" * 100000
    elif damage == "long int":
        text = text.replace('"grid_width": 6', '"grid_width": ' + "9" * 5000, 1)
    elif damage == "bytes":
        return text.encode()[:5] + b"\xff\xfe" + text.encode()[5:]
    return text


@FUZZ
@given(world_texts())
def test_world_files(tmp_path_factory, text):
    path = tmp_path_factory.mktemp("w") / "fuzz.json"
    path.write_bytes(text if isinstance(text, bytes) else text.encode("utf-8", "surrogatepass"))
    check("world file", lambda: load_world_file(path), "fuzz.json")


def test_packaged_worlds_still_load():
    assert packaged_world("Walker-v0").name == "Walker-v0"
    assert parse_world(json.dumps(SMALL_WORLD), "small.json", "small").names == ("ground", "box")


# ---------------------------------------------------------------------------------- evaluate's arguments

class _Accepted(Exception):
    """Raised where the real call would start building the simulation."""


@pytest.fixture(scope="module")
def no_simulation():
    def refuse(*a, **k):
        raise _Accepted

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(simulation.BatchSimulation, "__init__", refuse)
        yield


GOOD = np.array([[3, 3], [1, 4]])


@st.composite
def evaluate_calls(draw):
    n = draw(st.integers(1, 3))
    all_good = draw(st.integers(0, 3)) > 0  # mostly valid bodies, so the later checks are reached
    bs = [GOOD if all_good or draw(st.booleans()) else draw(bodies) for _ in range(n)]
    controller = draw(st.sampled_from(["fixed", "modular", "global", "cpg", "array", "wild"]))
    kw = {}
    if controller == "array":
        shape = (n, draw(st.integers(0, 30)), draw(st.integers(0, 4)))
        acts = np.full(shape, 1.0)
        if acts.size and draw(st.booleans()):
            acts.flat[0] = draw(st.sampled_from(HUGE))
        controller = acts if draw(st.booleans()) else acts.tolist()
    elif controller == "wild":
        controller = draw(wild)
    if draw(st.booleans()):
        form = draw(st.sampled_from(["shape", "nan", "object", "wild", "complex"]))
        w = np.zeros((n, draw(st.sampled_from([0, 1, 1220, 2401, 2401]))))  # 2x2 bodies: global 1220, modular 2401
        if form == "nan" and w.size:
            w[0, 0] = draw(st.sampled_from(HUGE))
        elif form == "object":
            w = w.astype(object)
            if w.size:
                w[0, 0] = draw(st.sampled_from([None, "x", 10 ** 30]))
        elif form == "complex":
            w = w.astype(complex)
        elif form == "wild":
            w = draw(wild)
        kw["weights"] = torch.as_tensor(w) if form in ("shape", "nan") and draw(st.booleans()) else w
    def mostly(good, bad):  # a valid value 4 times in 5, so the other arguments' checks are reached
        return draw(st.sampled_from(good) if draw(st.integers(0, 4)) else st.sampled_from(bad))

    kw["steps"] = mostly([None, 1, 20, np.int64(7)], [0, -3, 1.5, True, "20", 10 ** 20, float("nan")])
    kw["env"] = mostly(["walker", "bridge", "Climber-v0"], ["Moon-v0", None, 3, "Catcher-v0"])
    kw["precision"] = mostly(["f64", "f32"], ["f16", None])
    if draw(st.booleans()):
        kw["connections"] = draw(st.sampled_from([None, [None] * n, [None] * (n + 1), 5, "x"]) | st.lists(wild, max_size=3))
    return bs, controller, kw


@FUZZ
@given(evaluate_calls())
def test_evaluate_arguments(no_simulation, call):
    bs, controller, kw = call

    def run():
        try:
            evaluation.evaluate(bs, controller=controller, arch="cpu", **kw)
        except _Accepted:
            pass

    check("evaluate call", run, "body", "bodies", "controller", "weights", "steps", "env", "precision",
          "connection", "action array", "task", "grid")


def test_counts_reached():
    """Every kind above ran a useful number of cases (hypothesis may stop early on a small space)."""
    for kind in ("body matrix", "connection list", "world file", "evaluate call"):
        assert CASES[kind] >= 50, CASES

"""The controller-only landscape: enumeration against brute force, sampling, shards, lockstep."""
import itertools
from math import comb

import numpy as np
import pandas as pd
import pytest

from taichi_vox.evo.landscape import (LandscapePlan, bodies_of, body_features, body_ids, enumerate_bodies,
                                      parse_shard, run_landscape, sample_bodies, shard_chunks)
from taichi_vox.evo.storage import LandscapeDir


# ---------------------------------------------------------------- an independent brute force

def _connected_cells(cells: set) -> bool:
    """Breadth-first search over edge neighbours, written without numpy."""
    start = next(iter(cells))
    seen, frontier = {start}, [start]
    while frontier:
        r, c = frontier.pop()
        for nb in ((r + 1, c), (r - 1, c), (r, c + 1), (r, c - 1)):
            if nb in cells and nb not in seen:
                seen.add(nb)
                frontier.append(nb)
    return len(seen) == len(cells)


def _valid_by_hand(cells_row_major, side: int) -> bool:
    filled = {(i // side, i % side) for i, m in enumerate(cells_row_major) if m != 0}
    actuators = sum(1 for m in cells_row_major if m in (3, 4))
    return len(filled) >= 3 and actuators >= 3 and _connected_cells(filled)


def _id_by_hand(cells_row_major) -> int:
    return int("".join(str(m) for m in cells_row_major), 5)


def _count_by_masks(side: int) -> int:
    """Every filled-cell mask checked by BFS; its material choices counted: each filled cell is
    rigid, soft or one of two actuators, at least 3 of them actuators."""
    total = 0
    for mask in range(1, 1 << (side * side)):
        cells = {(i // side, i % side) for i in range(side * side) if mask >> i & 1}
        k = len(cells)
        if k >= 3 and _connected_cells(cells):
            total += sum(comb(k, a) * 2 ** a * 2 ** (k - a) for a in range(3, k + 1))
    return total


def test_2x2_enumeration_is_the_brute_force_set():
    brute = sorted(_id_by_hand(cells) for cells in itertools.product(range(5), repeat=4)
                   if _valid_by_hand(cells, 2))
    assert len(brute) == 112
    assert enumerate_bodies(2).tolist() == brute


def test_3x3_count_is_the_studys_and_the_brute_forces():
    ids = enumerate_bodies(3)
    assert len(ids) == _count_by_masks(3) == 1_305_840  # Mertan & Cheney 2025's design space
    assert np.all(np.diff(ids) > 0)
    listed = set(ids.tolist())
    rng = np.random.default_rng(7)  # membership of random matrices, checked cell by cell
    for cells in rng.integers(0, 5, size=(20_000, 9)).tolist():
        assert _valid_by_hand(cells, 3) == (_id_by_hand(cells) in listed)
    filled = bodies_of(ids, 3) > 0  # translated copies count apart; 1,292,672 touch bottom and left
    assert int((filled[:, -1].any(axis=1) & filled[:, :, 0].any(axis=1)).sum()) == 1_292_672


def test_body_ids_follow_the_studys_base_five_convention():
    body = np.array([[0, 0, 0], [0, 0, 0], [3, 3, 3]])
    assert body_ids(body) == int("000000333", 5) == 93
    ids = enumerate_bodies(3)[::50_000]
    assert body_ids(bodies_of(ids, 3)).tolist() == ids.tolist()
    f = body_features([93, int("120430040", 5)], 3)
    assert f["voxels"].tolist() == [3, 5] and f["actuators"].tolist() == [3, 3]
    assert f["width"].tolist() == [3, 2] and f["height"].tolist() == [1, 3]


def test_samples_are_reproducible_distinct_and_valid():
    a, b = sample_bodies(3, 50, seed=1), sample_bodies(3, 50, seed=1)
    assert a.tolist() == b.tolist() and len(set(a.tolist())) == 50
    assert np.isin(a, enumerate_bodies(3)).all()
    assert sample_bodies(3, 50, seed=2).tolist() != a.tolist()
    big = sample_bodies(4, 30, seed=3)
    assert big.tolist() == sample_bodies(4, 30, seed=3).tolist() and len(set(big.tolist())) == 30
    assert all(_valid_by_hand(b.reshape(-1).tolist(), 4) for b in bodies_of(big, 4))
    with pytest.raises(ValueError, match="more than the 1,305,840"):
        sample_bodies(3, 2_000_000, seed=0)


@pytest.mark.parametrize("text", ["0/3", "4/3", "x", "1/0", "2", "-1/3", "1/3/4", ""])
def test_bad_shards_are_refused(text):
    with pytest.raises(ValueError, match="--shard"):
        parse_shard(text)


def test_shards_partition_the_chunks():
    assert parse_shard(" 2/3 ") == (2, 3)
    parts = [shard_chunks(10, (k, 3)) for k in (1, 2, 3)]
    assert sorted(sum(parts, [])) == list(range(10)) and parts[0] == [0, 3, 6, 9]


def test_plans_refuse_what_cannot_run():
    with pytest.raises(ValueError, match="give --sample N"):
        LandscapePlan(size=4)
    with pytest.raises(ValueError, match="unknown env"):
        LandscapePlan(env="Nowhere-v0", sample=3)
    with pytest.raises(ValueError, match="evolves controllers"):
        LandscapePlan(controller="fixed", sample=3)
    assert LandscapePlan(size=4, sample=3).steps == 500
    with pytest.raises(ValueError, match="body id 12 is not a valid 3x3 landscape body"):
        LandscapePlan(bodies=(93, 12))  # 12 = 000000022: no actuator
    with pytest.raises(ValueError, match="either --sample or the bodies"):
        LandscapePlan(bodies=(93,), sample=3)
    plan = LandscapePlan(size=4, bodies=(int("3" * 16, 5), 93))  # explicit bodies: no --sample needed
    assert plan.body_ids().tolist() == [93, int("3" * 16, 5)] and plan.comparable()["bodies"] == [93, int("3" * 16, 5)]
    assert "bodies" not in LandscapePlan(sample=3).comparable()  # plans without them are stored as before


# ---------------------------------------------------------------- runs (tiny budgets)

TINY = dict(generations=2, population=4, steps=20, sample=5, seed=4)


def _frame(out):
    return LandscapeDir(out).read()


@pytest.fixture(scope="module")
def unsharded(tmp_path_factory):
    out = tmp_path_factory.mktemp("landscape")
    summary = run_landscape(LandscapePlan(chunk_size=2, **TINY), out, checkpoint_every=1)
    assert summary["complete"] and summary["chunks_total"] == 3
    return out


def test_a_run_stores_every_generation_of_every_body(unsharded):
    frame = _frame(unsharded)
    ids = LandscapePlan(chunk_size=2, **TINY).body_ids()
    assert frame["body_id"].unique().tolist() == ids.tolist()
    assert frame.groupby("body_id")["generation"].apply(list).tolist() == [[0, 1, 2]] * 5
    curves = frame.pivot(index="body_id", columns="generation", values="best_fitness").to_numpy()
    assert np.all(np.diff(curves, axis=1) >= 0)  # AFPO keeps the fittest: best fitness never drops
    assert not (unsharded / "work").exists() or not any((unsharded / "work").iterdir())


def test_union_of_shards_is_the_unsharded_run(unsharded, tmp_path):
    plan = LandscapePlan(chunk_size=2, **TINY)
    for k in (3, 1, 2):  # any order, one shared directory
        summary = run_landscape(plan, tmp_path / "shared", shard=(k, 3), checkpoint_every=1)
        assert summary["complete"] == (k == 2)
    pd.testing.assert_frame_equal(_frame(tmp_path / "shared"), _frame(unsharded))
    pieces = []
    for k in (1, 2):  # or one directory per shard, joined afterwards
        run_landscape(plan, tmp_path / f"shard{k}", shard=(k, 2), checkpoint_every=1)
        pieces.append(_frame(tmp_path / f"shard{k}"))
    joined = pd.concat(pieces).sort_values(["body_id", "generation"]).reset_index(drop=True)
    pd.testing.assert_frame_equal(joined, _frame(unsharded))


def test_a_bodys_result_does_not_depend_on_its_chunk(unsharded, tmp_path):
    run_landscape(LandscapePlan(chunk_size=5, **TINY), tmp_path, checkpoint_every=1)
    pd.testing.assert_frame_equal(_frame(tmp_path), _frame(unsharded))


def test_another_plan_is_refused_before_anything_is_written(unsharded):
    before = sorted(p.name for p in unsharded.rglob("*"))
    with pytest.raises(ValueError, match="another plan"):
        run_landscape(LandscapePlan(chunk_size=2, **{**TINY, "generations": 3}), unsharded)
    assert sorted(p.name for p in unsharded.rglob("*")) == before


def test_figures_from_a_run(unsharded, tmp_path):
    from taichi_vox.analysis.landscape import make_landscape_figures

    made = make_landscape_figures(unsharded, tmp_path)
    table = made["table"]
    assert len(table) == 5 and table["rank"].min() == 1
    final = _frame(unsharded).query("generation == 2").set_index("body_id")["best_fitness"]
    assert table.set_index("body_id")["final_fitness"].to_dict() == final.to_dict()
    for name in ("landscape_distribution", "landscape_features", "landscape_curves", "landscape_top_bodies"):
        assert (tmp_path / f"{name}.png").stat().st_size > 0


@pytest.mark.slow
def test_shards_on_local_ray_are_the_unsharded_run(unsharded, tmp_path):
    ray = pytest.importorskip("ray", reason="Ray is not installed (pip install 'taichi_vox[cluster]')")
    from taichi_vox.evo.landscape import run_shards_on_ray

    # a cluster of its own: another test's Ray on this machine would be joined otherwise
    ray.init(address="local", num_cpus=2, include_dashboard=False, ignore_reinit_error=True, log_to_driver=False)
    try:
        summaries = run_shards_on_ray(LandscapePlan(chunk_size=2, **TINY), tmp_path, 2, checkpoint_every=1)
    finally:
        ray.shutdown()
    assert [s["chunks_run"] for s in summaries] == [2, 1, 0] and summaries[-1]["complete"]
    pd.testing.assert_frame_equal(_frame(tmp_path), _frame(unsharded))

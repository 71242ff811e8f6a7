"""MAP-Elites on hand-made individuals: descriptors, insertion into empty cells, replacement
only by a strictly fitter individual, coverage and QD score, and the checkpoint round trip."""
import numpy as np
import pytest
import torch

from taichi_vox.evo.strategies import MapElites
from taichi_vox.evo.strategies.base import Offspring
from taichi_vox.evo.strategies.map_elites import ACTUATOR_BINS, Params, State, descriptors

from strategy_helpers import body, config, variation


def offspring(bodies, fitness, ids, ages=None, n_params=6):
    n = len(bodies)
    w = torch.arange(n * n_params, dtype=torch.float64).reshape(n, n_params) / 7 + torch.tensor(ids)[:, None]
    return Offspring(np.stack(bodies), w, np.zeros(n, dtype=np.int64) if ages is None else np.asarray(ages),
                     np.ones(n, dtype=bool), np.asarray(ids, dtype=np.int64), np.asarray(fitness, dtype=np.float64))


@pytest.fixture
def strategy():
    return MapElites()


@pytest.fixture
def params():
    return MapElites.params(config(algorithm="map-elites"), 6)


def test_descriptors_and_grid():
    d = descriptors(np.stack([body(8, 2), body(25, 25), body(5, 5)]))
    assert d.tolist() == [[0.25, 8.0], [1.0, 25.0], [1.0, 5.0]]
    p = Params(population=16, size=5, n_params=0)
    assert p.min_voxels == 5 and p.dims == (ACTUATOR_BINS, 21)  # one bin per voxel count 5..25
    assert Params(population=16, size=3, n_params=0).dims == (ACTUATOR_BINS, 8)  # 2..9 voxels


def test_insertion_and_replacement(strategy, params, fake_spec):
    var = variation(config(algorithm="map-elites"), fake_spec)
    a, b = body(8, 2), body(8, 3)  # same voxel count, actuator fractions 0.25 and 0.375: two cells
    assert np.all(np.floor(descriptors(np.stack([a, b]))[:, 0] * ACTUATOR_BINS) == [2, 3])
    s = strategy.tell(params, State(), offspring([a, b, body(12, 6)], [1.0, 2.0, 3.0], [0, 1, 2]), 0, var)
    assert len(s.elites) == 3 and sorted(s.elites.ids) == [0, 1, 2]  # three new cells
    cols = strategy.history_columns(params, s)
    assert cols["archive_coverage"] == pytest.approx(3 / (ACTUATOR_BINS * 21))
    assert cols["qd_score"] == pytest.approx(6.0)

    a2 = a.copy()
    a2[-1, 0], a2[-1, 2] = 2, 3  # another body in a's cell (same counts): 8 voxels, 2 actuators
    assert descriptors(a2[None]).tolist() == descriptors(a[None]).tolist()
    # less fit and equally fit: rejected (status 0); strictly fitter: replaces (1); new cell: 2
    from taichi_vox.evo.strategies.map_elites import insert
    status = insert(s.archive, offspring([a2], [0.5], [3]), 1)
    assert status.tolist() == [0]
    status = insert(s.archive, offspring([a2], [1.0], [4]), 1)
    assert status.tolist() == [0]
    s2 = strategy.tell(params, s, offspring([a2, body(20, 1)], [1.5, -1.0], [5, 6], ages=[1, 0]), 1, var)
    assert sorted(s2.elites.ids) == [1, 2, 5, 6]  # 0 replaced by 5, 6 in a new cell
    k = list(s2.elites.ids).index(5)
    assert np.array_equal(s2.elites.bodies[k], a2) and s2.elites.fitness[k] == 1.5
    assert torch.equal(s2.elites.weights[k], offspring([a2], [1.5], [5]).weights[0])  # weights kept exactly
    assert s2.elites.ages[k] == 1  # born at generation 0 (age 1 at generation 1)
    assert strategy.history_columns(params, s2)["qd_score"] == pytest.approx(2.0 + 3.0 + 1.5 - 1.0)
    assert list(s2.cells) == sorted(s2.cells)  # elites are kept in cell order


def test_same_batch_fittest_wins_and_nan_is_never_inserted(strategy, params, fake_spec):
    var = variation(config(algorithm="map-elites"), fake_spec)
    a = body(8, 2)
    s = strategy.tell(params, State(), offspring([a, a, body(12, 6)], [1.0, 4.0, float("-inf")], [0, 1, 2]), 0, var)
    assert s.elites.ids.tolist() == [1]


def test_ask_draws_parents_among_elites(strategy, params, fake_spec):
    c = config(algorithm="map-elites")
    var = variation(c, fake_spec, seed=5)
    s = strategy.tell(params, State(), offspring([body(8, 2), body(12, 6)], [1.0, 2.0], [0, 1]), 0, var)
    off = strategy.ask(params, s, 1, var)
    assert len(off) == params.population + 1  # AFPO's evaluations per generation
    for k in range(len(off)):  # each is one mutation away from one of the two elites
        from_parent = [np.array_equal(off.bodies[k], p) or torch.equal(off.weights[k], w)
                       for p, w in zip(s.elites.bodies, s.elites.weights)]
        assert any(from_parent)


def test_checkpoint_round_trip(strategy, params, fake_spec):
    var = variation(config(algorithm="map-elites"), fake_spec)
    s = strategy.tell(params, State(), offspring([body(8, 2), body(12, 6), body(20, 3)], [1.0, 2.0, 3.0],
                                                 [0, 1, 2], ages=[0, 0, 0]), 4, var)
    back = strategy.restore(params, s.elites, strategy.state_meta(s), strategy.state_arrays(s))
    for f in ("bodies", "fitness", "ages", "ids"):
        assert np.array_equal(getattr(back.elites, f), getattr(s.elites, f))
    assert torch.equal(back.elites.weights, s.elites.weights)
    assert np.array_equal(back.cells, s.cells) and back.generation == 4
    with pytest.raises(ValueError, match="no MAP-Elites archive"):
        strategy.restore(params, s.elites, {}, {})
    bad = dict(strategy.state_arrays(s), cells=s.cells[::-1])
    with pytest.raises(ValueError, match="stored cells"):
        strategy.restore(params, s.elites, strategy.state_meta(s), bad)

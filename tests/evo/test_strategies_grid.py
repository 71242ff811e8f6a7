"""`GridPlan.algorithms`: one more grid axis; AFPO-only plans are stored as before it existed."""
import pytest

from taichi_vox.evo.grid import GridPlan

BASE = dict(settings=("W5",), controllers=("fixed", "modular"), seeds=(1, 2), generations=2,
            retrain_generations=2, population=3, steps=20)


def test_algorithms_axis():
    plan = GridPlan(**BASE, algorithms=("afpo", "map-elites"))
    assert [c.experiment for c in plan.coopt_configs()] == [
        "walker5-fixed", "walker5-modular", "walker5-fixed-map-elites", "walker5-modular-map-elites"]
    assert plan.comparable()["algorithms"] == ["afpo", "map-elites"]


def test_afpo_only_plan_is_stored_as_before():
    plan = GridPlan(**BASE)
    assert plan.algorithms == ("afpo",) and "algorithms" not in plan.comparable()
    assert [c.experiment for c in plan.coopt_configs()] == ["walker5-fixed", "walker5-modular"]


@pytest.mark.parametrize("algorithms, msg", [
    (("afpo", "nsga"), "unknown algorithm 'nsga'"),
    (("ga", "ga"), "distinct"),
    ((), "distinct"),
])
def test_bad_algorithms(algorithms, msg):
    with pytest.raises(ValueError, match=msg):
        GridPlan(**BASE, algorithms=algorithms)


def test_ga_group_needs_population_3():
    with pytest.raises(ValueError, match="population must be >= 3"):
        GridPlan(**{**BASE, "population": 2}, algorithms=("ga",))

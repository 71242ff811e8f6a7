"""EvoGym's GA on hand-made populations: the survivor schedule, survivors by fitness, children
of survivors with bodies never seen before, and the budget that fits the generation count."""
import math

import numpy as np
import pytest
import torch

from taichi_vox.evo.strategies import GA
from taichi_vox.evo.strategies.ga import (children_per_generation, num_survivors, percent_survival, schedule)

from strategy_helpers import body, config, population, variation


def test_survival_share_is_evogyms_linear_schedule():
    # utils/algo_utils.py get_percent_survival_evals: 0.6 * (E_max - E - 1) / (E_max - 1)
    assert percent_survival(0, 101) == pytest.approx(0.6 * 100 / 100)
    assert percent_survival(50, 101) == pytest.approx(0.6 * 50 / 100)
    assert percent_survival(100, 101) == pytest.approx(0.0)
    # run.py: num_survivors = max(2, ceil(pop_size * percent_survival))
    assert num_survivors(16, 16, 500) == math.ceil(16 * 0.6 * (500 - 16 - 1) / 499) == 10
    assert num_survivors(16, 499, 500) == 2  # the floor
    assert num_survivors(25, 25, 750) == 15


def test_schedule_spends_the_budget_in_exactly_g_generations():
    for P, G in ((16, 1), (16, 10), (16, 50), (3, 7), (25, 30)):
        E_max = schedule(P, G)
        kids = children_per_generation(P, E_max)
        assert len(kids) == G and P + sum(kids) == E_max
        assert len(children_per_generation(P, E_max + 1)) > G  # the largest such budget
    kids = children_per_generation(16, schedule(16, 50))
    assert kids[0] == 16 - 10 and kids[-1] <= 14  # survivors fall from ceil(0.6 P) to 2
    assert all(a <= b for a, b in zip(kids[:-1], kids[1:-1]))  # ever more children


def test_survivors_by_fitness_and_their_children(fake_spec):
    c = config(algorithm="ga", population=6, generations=5)
    strategy = GA()
    params = strategy.params(c, 6)
    bodies = [body(n, 3) for n in (6, 8, 10, 12, 14, 16)]
    pop = population(bodies, [3.0, 9.0, 1.0, 7.0, 5.0, 8.0], [0] * 6, [0, 1, 2, 3, 4, 5])
    ranked = pop.take(np.argsort(-pop.fitness, kind="stable"))  # tell keeps a generation best first
    state = strategy.State(ranked, evaluations=6, seen={b.tobytes(): None for b in pop.bodies},
                           plan=(5, params.max_evaluations))
    n_surv = num_survivors(6, 6, params.max_evaluations)
    parents = strategy.parents(params, state)
    assert parents.ids.tolist() == [1, 5, 3, 4][:n_surv]  # the fittest, best first
    assert np.all(parents.ages == 1)
    var = variation(c, fake_spec, seed=2)
    off = strategy.ask(params, state, 1, var)
    assert len(off) == 6 - n_surv and off.body_mutated.all()
    seen = {b.tobytes() for b in pop.bodies}
    for k in range(len(off)):
        assert off.bodies[k].tobytes() not in seen  # never a body seen before
        seen.add(off.bodies[k].tobytes())
        # the child's controller is one survivor's, mutated (the fake spec's rows differ)
        assert min(float((off.weights[k] - w).abs().max()) for w in parents.weights) < 1.0
    off.ids = np.arange(6, 6 + len(off))
    off.fitness = np.linspace(0.0, 20.0, len(off))
    new = strategy.tell(params, state, off, 1, var)
    assert len(new.population) == 6 and new.evaluations == 6 + len(off)
    assert set(new.population.ids) == set(parents.ids) | set(off.ids)  # survivors are not re-scored
    assert new.population.fitness.tolist() == sorted(new.population.fitness, reverse=True)
    assert len(new.seen) == 6 + len(off)


def test_first_generation_has_distinct_bodies(fake_spec):
    c = config(algorithm="ga", population=8, generations=3, size=3)
    off = GA().ask(GA.params(c, 6), GA().init(GA.params(c, 6)), 0, variation(c, fake_spec, seed=1))
    assert len({b.tobytes() for b in off.bodies}) == 8


def test_population_too_small_for_the_ga():
    with pytest.raises(ValueError, match="population must be >= 3"):
        config(algorithm="ga", population=2)

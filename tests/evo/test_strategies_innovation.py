"""Innovation protection on hand-made populations: a body mutation resets the offspring's age."""
import numpy as np
import torch

from taichi_vox.evo.strategies import AFPO, InnovationProtection
from taichi_vox.evo.strategies.afpo import State

from strategy_helpers import body, config, population, variation


def parents():
    return population([body(8, 3), body(10, 4), body(12, 2), body(9, 5)], [1.0, 2.0, 3.0, 4.0],
                      [3, 5, 7, 2], [10, 11, 12, 13])


def test_age_reset_on_body_mutation_only(fake_spec):
    c = config(algorithm="innovation-protection")
    strategy = InnovationProtection()
    p = parents()
    off = strategy.ask(strategy.params(c, 6), State(p), 8, variation(c, fake_spec, seed=3))
    assert len(off) == 5
    assert off.body_mutated[:4].any() and not off.body_mutated[:4].all()  # seed 3 gives both kinds
    for k in range(4):
        if off.body_mutated[k]:
            assert not np.array_equal(off.bodies[k], p.bodies[k])
            assert torch.equal(off.weights[k], p.weights[k])  # controller copied
            assert off.ages[k] == 0  # the protection
        else:
            assert np.array_equal(off.bodies[k], p.bodies[k])
            assert off.ages[k] == p.ages[k]  # a controller mutation inherits the age
    assert off.ages[4] == 0  # the random immigrant


def test_same_draws_as_afpo_only_ages_differ(fake_spec):
    c = config()
    p = parents()
    a = AFPO().ask(AFPO.params(c, 6), State(p), 8, variation(c, fake_spec, seed=3))
    b = InnovationProtection().ask(InnovationProtection.params(c, 6), State(p), 8, variation(c, fake_spec, seed=3))
    assert np.array_equal(a.bodies, b.bodies) and torch.equal(a.weights, b.weights)
    assert np.array_equal(a.body_mutated, b.body_mutated)
    assert np.array_equal(a.ages[:4], p.ages)  # AFPO: every offspring inherits
    assert np.array_equal(b.ages, np.where(b.body_mutated, 0, a.ages))


def test_protected_offspring_survives_where_afpo_drops_it(fake_spec):
    """A new body of low fitness: with age 0 it is on the first Pareto front (nothing is both
    fitter and younger), with its parent's age it is dominated and AFPO's selection drops it."""
    c = config(population=2)
    p = population([body(8, 3), body(10, 4)], [5.0, 6.0], [4, 4], [0, 1])
    for strategy, survives in ((AFPO(), False), (InnovationProtection(), True)):
        params = strategy.params(c, 6)
        var = variation(c, fake_spec, seed=3)
        off = strategy.ask(params, State(p), 5, var)
        off.ids = np.arange(2, 2 + len(off))
        k = int(np.argmax(off.body_mutated[:2]))
        assert off.body_mutated[k]
        # the new body scores badly; the other offspring and the immigrant are fit but not young
        off.fitness = np.array([9.0, 9.0, 9.5])
        off.fitness[k] = 0.5
        off.ages[1 - k] = 4  # the other offspring is old (whatever it mutated) ...
        off.ages[2] = 1  # ... and the immigrant no younger than the protected child
        kept = strategy.tell(params, State(p), off, 5, var).population
        assert (off.ids[k] in kept.ids) == survives
        if survives:
            assert kept.ages[list(kept.ids).index(off.ids[k])] == 1  # 0, then one generation older


def test_run_resets_ages_of_new_bodies(tmp_path, fake_evaluate, fake_spec):
    from taichi_vox.evo.loop import _Run

    c = config(algorithm="innovation-protection", population=16, generations=20)
    r = _Run(c, 7, tmp_path / "r", fake_spec, None)
    b, w, a, ids = r.propose()
    r.accept(fake_evaluate(list(b), weights=w).fitness, 0.0)
    resets = 0
    for _ in range(15):
        parents_b, parents_a = r.bodies.copy(), r.ages.copy()
        b, w, a, ids = r.propose()
        for k in range(16):
            new_body = not np.array_equal(b[k], parents_b[k])
            assert a[k] == (0 if new_body else parents_a[k])
            resets += new_body and parents_a[k] > 0
        r.accept(fake_evaluate(list(b), weights=w).fitness, 0.0)
    assert resets > 0

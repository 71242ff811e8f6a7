"""Every strategy through the lockstep loop: stopping at generation k and resuming to N equals
running to N straight (histories, champions, kept individuals, strategy state), lockstep runs
equal single runs, run directories and config.json name the algorithm, bad input is refused."""
import json

import numpy as np
import pandas as pd
import pytest
import torch

from taichi_vox.evo import EvolutionConfig, RunDir, default_run_dirs
from taichi_vox.evo.loop import GenerationScores, run_evolution
from taichi_vox.evo.settings import ALGORITHM_NAMES

N = 9


def cfg(algorithm, controller="modular", **kw):
    base = dict(env="walker", size=5, controller=controller, generations=N, seeds=(1, 2), population=8,
                checkpoint_every=4, arch="cpu", algorithm=algorithm)
    base.update(kw)
    return EvolutionConfig(**base)


def run(c, dirs, fake_evaluate, fake_spec, fixed_spec, **kw):
    spec = fixed_spec if c.controller == "fixed" else fake_spec
    return run_evolution(c, dirs, evaluate=fake_evaluate, controller_spec=spec, **kw)


def same_run(a, b):
    pd.testing.assert_frame_equal(a.history.drop(columns="wall_time"), b.history.drop(columns="wall_time"))
    assert (a.champion.fitness, a.champion.id, a.champion.generation) == \
        (b.champion.fitness, b.champion.id, b.champion.generation)
    assert np.array_equal(a.champion.body, b.champion.body) and torch.equal(a.champion.weights, b.champion.weights)
    for f in ("bodies", "fitness", "ages", "ids"):
        assert np.array_equal(getattr(a, f), getattr(b, f)), f
    assert torch.equal(a.weights, b.weights)


class StopAt:
    """should_stop that asks to stop once every run reached generation k."""

    def __init__(self, k):
        self.k, self.calls = k, 0

    def __call__(self):
        self.calls += 1
        return self.calls > self.k  # polled after every generation, generation 0 first


@pytest.mark.parametrize("algorithm", ALGORITHM_NAMES)
# stop between checkpoints (3: the checkpoint every 4 generations is not due) and past one (6)
@pytest.mark.parametrize("controller, k", [("modular", 3), ("fixed", 6)])
def test_stop_and_resume_equals_straight_run(tmp_path, fake_evaluate, fake_spec, fixed_spec, algorithm,
                                             controller, k):
    c = cfg(algorithm, controller)
    straight = run(c, default_run_dirs(tmp_path / "a", c), fake_evaluate, fake_spec, fixed_spec)
    dirs = default_run_dirs(tmp_path / "b", c)
    part = run(c, dirs, fake_evaluate, fake_spec, fixed_spec, should_stop=StopAt(k))
    assert [r.generation for r in part] == [k, k]
    resumed = run(c, dirs, fake_evaluate, fake_spec, fixed_spec)
    for a, b in zip(straight, resumed):
        same_run(a, b)
        pd.testing.assert_frame_equal(RunDir(a.run_dir).read_history().drop(columns="wall_time"),
                                      RunDir(b.run_dir).read_history().drop(columns="wall_time"))


@pytest.mark.parametrize("algorithm", ALGORITHM_NAMES)
def test_lockstep_equals_one_by_one(tmp_path, fake_evaluate, fake_spec, fixed_spec, algorithm):
    c = cfg(algorithm)
    both = run(c, default_run_dirs(tmp_path / "both", c), fake_evaluate, fake_spec, fixed_spec)
    alone = run(c.replace(seeds=(2,)), default_run_dirs(tmp_path / "alone", c.replace(seeds=(2,))),
                fake_evaluate, fake_spec, fixed_spec)
    same_run(both[1], alone[0])


@pytest.mark.parametrize("algorithm", ALGORITHM_NAMES)
def test_run_directory_and_config_name_the_algorithm(tmp_path, fake_evaluate, fake_spec, fixed_spec, algorithm):
    c = cfg(algorithm, generations=2)
    dirs = default_run_dirs(tmp_path, c)
    want = "walker5-modular" if algorithm == "afpo" else f"walker5-modular-{algorithm}"
    assert dirs[0] == tmp_path / want / "seed1"
    res = run(c, dirs, fake_evaluate, fake_spec, fixed_spec)
    config = json.loads((dirs[0] / "config.json").read_text())
    assert config["algorithm"] == algorithm
    assert config.get("group") == (None if algorithm == "afpo" else f"modular ({algorithm})")
    h = res[0].history
    assert ("qd_score" in h.columns) == (algorithm == "map-elites")
    if algorithm == "map-elites":
        assert h["archive_coverage"].is_monotonic_increasing and (h["archive_coverage"] > 0).all()
        assert len(res[0].ids) == round(h["archive_coverage"].iloc[-1] * 10 * 21)  # one elite per filled cell
    else:
        assert len(res[0].ids) == 8


def test_map_elites_checkpoint_holds_the_archive(tmp_path, fake_evaluate, fake_spec, fixed_spec):
    c = cfg("map-elites", generations=4)
    res = run(c, default_run_dirs(tmp_path, c), fake_evaluate, fake_spec, fixed_spec)
    state = RunDir(res[0].run_dir).load_checkpoint()
    assert state.strategy_meta == {"algorithm": "map-elites", "generation": 4}
    assert set(state.strategy_arrays) == {"cells", "born"} and len(state.strategy_arrays["cells"]) == len(state.ids)
    afpo = cfg("afpo", generations=4)
    res = run(afpo, default_run_dirs(tmp_path, afpo), fake_evaluate, fake_spec, fixed_spec)
    ck = RunDir(res[0].run_dir).file(RunDir.CHECKPOINT)
    assert not (ck / "strategy.npz").exists() and "strategy" not in json.loads((ck / "state.json").read_text())


def test_ga_resume_with_another_generation_count_is_refused(tmp_path, fake_evaluate, fake_spec, fixed_spec):
    c = cfg("ga")
    dirs = default_run_dirs(tmp_path, c)
    run(c, dirs, fake_evaluate, fake_spec, fixed_spec, should_stop=StopAt(3))
    with pytest.raises(ValueError, match="resume it with --generations 9, not 12"):
        run(c.replace(generations=12), dirs, fake_evaluate, fake_spec, fixed_spec)


def test_an_afpo_directory_is_not_resumed_as_another_algorithm(tmp_path, fake_evaluate, fake_spec, fixed_spec):
    c = cfg("afpo", generations=2)
    dirs = default_run_dirs(tmp_path, c)
    run(c, dirs, fake_evaluate, fake_spec, fixed_spec)
    with pytest.raises(ValueError, match="algorithm: stored 'afpo', requested 'map-elites'"):
        run(cfg("map-elites", generations=2), dirs, fake_evaluate, fake_spec, fixed_spec)


def test_runs_written_before_the_algorithm_key_resume_as_afpo(tmp_path, fake_evaluate, fake_spec, fixed_spec):
    c = cfg("afpo", generations=3)
    dirs = default_run_dirs(tmp_path, c)
    run(c, dirs, fake_evaluate, fake_spec, fixed_spec, should_stop=StopAt(1))
    for d in dirs:
        config = json.loads((d / "config.json").read_text())
        del config["algorithm"]
        (d / "config.json").write_text(json.dumps(config))
    assert [r.generation for r in run(c, dirs, fake_evaluate, fake_spec, fixed_spec)] == [3, 3]


@pytest.mark.parametrize("kw, msg", [
    (dict(algorithm="nsga"), "unknown algorithm 'nsga': expected one of afpo, innovation-protection, map-elites, ga"),
    (dict(algorithm="map-elites", mode="retrain"), "mode 'retrain' evolves controllers on frozen bodies with afpo"),
    (dict(algorithm="ga", population=2), "population must be >= 3"),
])
def test_bad_algorithm_config(kw, msg):
    with pytest.raises(ValueError, match=msg):
        cfg(**{"algorithm": "afpo", **kw})


# ------------------------------------------------------------------ the evaluation step (for PPO)

def test_evaluate_generation_sees_every_run_and_may_return_trained_weights(tmp_path, fake_spec, fixed_spec):
    """One call per generation with all runs' rows; weights it returns are what the strategy keeps."""
    calls = []

    def train_and_score(batch):
        calls.append(batch)
        trained = batch.weights + 1.0  # a stand-in for a learning inner loop
        return GenerationScores(fitness=trained.sum(dim=1).numpy(), weights=trained)

    c = cfg("afpo", generations=3)
    res = run_evolution(c, default_run_dirs(tmp_path, c), evaluate_generation=train_and_score,
                        controller_spec=fake_spec)
    assert len(calls) == 4 and [len(b.bodies) for b in calls] == [16, 18, 18, 18]
    assert [(s, g) for s, g, _ in calls[1].runs] == [(1, 1), (2, 1)]
    assert [sl.stop - sl.start for _, _, sl in calls[1].runs] == [9, 9]
    champion = res[0].champion
    assert float(champion.weights.sum()) == pytest.approx(champion.fitness)  # the trained row was kept
    with pytest.raises(ValueError, match="not both"):
        run_evolution(c, default_run_dirs(tmp_path / "x", c), evaluate=lambda *a, **k: None,
                      evaluate_generation=train_and_score, controller_spec=fake_spec)

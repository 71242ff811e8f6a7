"""One small AFPO run on the real simulator (fixed controller, 3x3 bodies, 20 steps)."""
import numpy as np
import pandas as pd
import pytest

import taichi_vox as tv
from taichi_vox.evo import EvolutionConfig, run_evolution


@pytest.mark.slow
def test_small_real_run(tmp_path):
    c = EvolutionConfig(env="walker", size=3, controller="fixed", population=4, generations=2,
                        seeds=(1, 2), steps=20, arch="cpu", precision="f64", checkpoint_every=1)
    res = run_evolution(c, [tmp_path / "s1", tmp_path / "s2"])
    for r in res:
        h = pd.read_parquet(r.run_dir / "history.parquet")
        assert h["generation"].tolist() == [0, 1, 2]
        assert h["evaluations"].tolist() == [4, 9, 14]
        assert np.all(np.isfinite(h["best_fitness"]))
        again = tv.evaluate([r.champion.body], env="walker", controller="fixed", steps=20,
                            arch="cpu", precision="f64").fitness[0]
        assert again == pytest.approx(r.champion.fitness, abs=1e-9)
    # the batch a robot is simulated in does not change its fitness: lockstep == alone
    alone = run_evolution(c.replace(seeds=(2,)), [tmp_path / "alone"])[0]
    pd.testing.assert_frame_equal(res[1].history.drop(columns="wall_time"),
                                  alone.history.drop(columns="wall_time"))

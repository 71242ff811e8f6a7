"""Discovery and loading of run directories, group labels."""
import re

import numpy as np
import pytest

from taichi_vox.analysis import discover_runs, group_label, load_runs
from taichi_vox.analysis.runs import order_settings, setting_name, source_controller_of
from taichi_vox.evo.storage import RunDir, RunDirError

from analysis_fakes import BODY_A, BODY_B, write_run


def test_discover_nested_and_dedup(tmp_path):
    a = write_run(tmp_path / "x" / "walker3-fixed" / "seed1")
    b = write_run(tmp_path / "y" / "deep" / "er" / "seed2", seed=2)
    (tmp_path / "x" / "not_a_run").mkdir()
    (tmp_path / "x" / "not_a_run" / "config.json").write_text("{}")  # no history: ignored
    found = discover_runs([tmp_path, tmp_path / "x", a, a / "config.json"])
    assert found == sorted([a.resolve(), b.resolve()])


def test_discover_errors(tmp_path):
    with pytest.raises(ValueError, match="no run directories"):
        discover_runs(tmp_path)
    with pytest.raises(ValueError, match="does not exist"):
        discover_runs(tmp_path / "missing")
    with pytest.raises(ValueError, match="no run directories"):
        load_runs([tmp_path])


def test_load_columns_and_values(tmp_path):
    write_run(tmp_path / "f1", controller="fixed", seed=1, best=(5.0, 6.0, 5.5, 7.0), body=BODY_A)
    write_run(tmp_path / "m1", controller="modular", seed=1, best=(5.0, 5.2, 5.4), body=BODY_B)
    write_run(tmp_path / "b1", env="bridge", size=3, controller="modular", seed=4, best=(4.0, 4.5))
    data = load_runs(tmp_path)
    runs, hist = data  # unpackable
    assert len(data) == 3
    for col in ("setting", "env", "size", "controller", "mode", "seed", "final_fitness",
                "champion_body", "path", "group", "champion_fitness"):
        assert col in runs.columns
    r = runs.set_index(runs["path"].map(lambda p: p.name))
    assert r.loc["f1", "setting"] == "W3" and r.loc["b1", "setting"] == "B3"
    assert r.loc["f1", "final_fitness"] == 7.0 and r.loc["f1", "group"] == "fixed"
    assert r.loc["m1", "group"] == "modular"
    assert np.array_equal(r.loc["m1", "champion_body"], BODY_B)
    assert r.loc["f1", "last_generation"] == 3
    assert len(hist) == 4 + 3 + 2
    f1 = hist[hist["run"] == r.loc["f1", "run"]]
    assert f1["best_so_far"].tolist() == [5.0, 6.0, 6.0, 7.0]
    assert set(hist.columns) >= {"run", "setting", "group", "seed", "generation", "best_fitness",
                                 "median_fitness", "best_so_far"}
    assert data.settings() == ["W3", "B3"]


def test_group_labels_from_config_and_inference(tmp_path):
    write_run(tmp_path / "fixed", controller="fixed", body=BODY_A)
    write_run(tmp_path / "mod", controller="modular", body=BODY_B)
    # retrain that names its source
    write_run(tmp_path / "rt_named", controller="modular", mode="retrain", frozen=BODY_B,
              body=BODY_B, extra_config={"source_controller": "modular"})
    # nested source dict
    write_run(tmp_path / "rt_nested", controller="modular", mode="retrain", frozen=BODY_A,
              body=BODY_A, extra_config={"source": {"controller": "fixed", "seed": 1}})
    # no source info: inferred from the frozen body matching the fixed champion
    write_run(tmp_path / "rt_infer", controller="modular", mode="retrain", frozen=BODY_A, body=BODY_A)
    # no source info, body matches nothing: 'retrained'
    odd = np.array([[0, 0, 0], [0, 0, 0], [3, 3, 4]])
    write_run(tmp_path / "rt_unknown", controller="modular", mode="retrain", frozen=odd, body=odd)
    # fixed controller on modular bodies
    write_run(tmp_path / "fix_on_mod", controller="fixed", mode="evaluate", frozen=BODY_B, body=BODY_B)
    # source given as the path of the source run
    write_run(tmp_path / "rt_path", controller="modular", mode="retrain", frozen=BODY_B, body=BODY_B,
              extra_config={"source_run_dir": str(tmp_path / "mod")})
    runs = load_runs(tmp_path).runs
    g = dict(zip(runs["path"].map(lambda p: p.name), runs["group"]))
    assert g == {
        "fixed": "fixed", "mod": "modular",
        "rt_named": "modular retrained on modular bodies",
        "rt_nested": "modular retrained on fixed bodies",
        "rt_infer": "modular retrained on fixed bodies",
        "rt_unknown": "retrained",
        "fix_on_mod": "fixed controller on modular bodies",
        "rt_path": "modular retrained on modular bodies",
    }


def test_group_label_function():
    assert group_label("fixed", "coopt", None) == "fixed"
    assert group_label("global", "coopt", None) == "global"
    assert group_label("modular", "retrain", None) == "retrained"
    assert group_label("modular", "retrain", "fixed") == "modular retrained on fixed bodies"
    assert group_label("fixed", "evaluate", "modular", frozen_body=True) == "fixed controller on modular bodies"
    assert source_controller_of({"body_source": "fixed"}) == "fixed"
    assert source_controller_of({}) is None


def test_explicit_group_in_config_wins(tmp_path):
    write_run(tmp_path / "a", controller="modular", extra_config={"group": "my group"})
    assert load_runs(tmp_path).runs["group"].tolist() == ["my group"]


@pytest.mark.parametrize("victim, how", [
    ("champion.json", "delete"), ("champion.pt", "delete"), ("champion.json", "garble"),
    ("champion.pt", "garble"), ("history.parquet", "garble"), ("config.json", "garble"),
])
def test_missing_or_damaged_file_is_named(tmp_path, victim, how):
    write_run(tmp_path / "good")
    bad = write_run(tmp_path / "bad", seed=2)
    if how == "delete":
        (bad / victim).unlink()
    else:
        (bad / victim).write_bytes(b"not what it should be")
    with pytest.warns(UserWarning, match=f"skipping run directory .*{victim}"):
        runs = load_runs(tmp_path).runs
    assert runs["path"].map(lambda p: p.name).tolist() == ["good"]
    with pytest.raises(RunDirError, match=re.escape(str(bad / victim))):
        load_runs(tmp_path, strict=True)


def test_setting_names():
    assert setting_name("walker", 5) == "W5" and setting_name("bridge", 7) == "B7"
    assert order_settings(["B7", "X3", "W7", "B5", "W5"]) == ["W5", "W7", "B5", "B7", "X3"]


def test_loads_real_run_evolution_output(tmp_path):
    """Directories written by taichi_vox.evo itself (fake evaluator, no simulation) load."""
    evo = pytest.importorskip("taichi_vox.evo")
    import torch

    class Spec:
        def __init__(self, n):
            self.n_params = n

        def init_weights(self, n, generator=None, dtype=torch.float64):
            return torch.randn((n, self.n_params), generator=generator, dtype=dtype)

    class Result:
        def __init__(self, f):
            self.fitness = f

    def fake_evaluate(bodies, **kw):
        w = kw.get("weights")
        f = [float(np.isin(b, (3, 4)).sum()) + (0.1 * float(torch.tanh(w[k].sum())) if w is not None else 0.0)
             for k, b in enumerate(bodies)]
        return Result(np.asarray(f))

    for controller, n in (("fixed", 0), ("modular", 4)):
        c = evo.EvolutionConfig(env="walker", size=5, controller=controller, generations=6, seeds=(1, 2),
                                population=4, checkpoint_every=3)
        evo.run_evolution(c, evo.default_run_dirs(tmp_path, c), evaluate=fake_evaluate, controller_spec=Spec(n))
    def champion_body(experiment, seed):
        return RunDir(tmp_path / experiment / f"seed{seed}").read_champion().body

    rc = evo.EvolutionConfig(env="walker", size=5, controller="modular", generations=4, seeds=(2,),
                             population=4, mode="retrain")
    for src in ("fixed", "modular"):
        # evo's default directory for a retrain is walker5-modular-retrain/seed2 for both sources
        evo.run_evolution(rc, [tmp_path / f"retrain-on-{src}" / "seed2"],
                          bodies=[champion_body(f"walker5-{src}", 2)],
                          evaluate=fake_evaluate, controller_spec=Spec(4))
    # seed 1: with this fake evaluator the fixed and modular champions are usually identical
    same = champion_body("walker5-fixed", 1)
    ambiguous = np.array_equal(same, champion_body("walker5-modular", 1))
    evo.run_evolution(rc.replace(seeds=(1,)), [tmp_path / "retrain-ambiguous" / "seed1"], bodies=[same],
                      evaluate=fake_evaluate, controller_spec=Spec(4))
    data = load_runs(tmp_path)
    runs = data.runs
    assert len(runs) == 7
    assert set(runs["setting"]) == {"W5"}
    g = dict(zip(runs["path"].map(lambda p: p.parent.name), runs["group"]))
    assert g["retrain-on-fixed"] == "modular retrained on fixed bodies"
    assert g["retrain-on-modular"] == "modular retrained on modular bodies"
    assert g["retrain-ambiguous"] == ("retrained" if ambiguous else "modular retrained on fixed bodies")
    assert (runs["final_fitness"] >= 0).all()
    assert data.history.groupby("run").size().tolist().count(7) == 4  # generations 0..6
    assert all(np.asarray(b).shape == (5, 5) for b in runs["champion_body"])
    assert np.allclose(runs["final_fitness"], runs["champion_fitness"])

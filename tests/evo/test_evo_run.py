"""run_evolution with a fake evaluator: files, rules, determinism, resume, lockstep, refusals."""
import json

import numpy as np
import pandas as pd
import pytest
import torch

import taichi_vox
from taichi_vox.evo import EvolutionConfig, RunDir, RunDirError, default_run_dirs, run_evolution
from taichi_vox.evo.afpo import _Run


def cfg(**kw):
    base = dict(env="walker", size=5, controller="modular", generations=12, seeds=(1,),
                population=16, checkpoint_every=4, arch="cpu")
    base.update(kw)
    return EvolutionConfig(**base)


def spec_for(c, fake_spec, fixed_spec):
    return fixed_spec if c.controller == "fixed" else fake_spec


def run(c, dirs, fake_evaluate, fake_spec, fixed_spec, **kw):
    return run_evolution(c, dirs, evaluate=fake_evaluate, controller_spec=spec_for(c, fake_spec, fixed_spec), **kw)


def same_history(a: pd.DataFrame, b: pd.DataFrame):
    pd.testing.assert_frame_equal(a.drop(columns="wall_time"), b.drop(columns="wall_time"))


def same_run(ra, rb):
    same_history(ra.history, rb.history)
    assert ra.champion.fitness == rb.champion.fitness
    assert ra.champion.id == rb.champion.id and ra.champion.generation == rb.champion.generation
    assert np.array_equal(ra.champion.body, rb.champion.body)
    assert torch.equal(ra.champion.weights, rb.champion.weights)
    assert np.array_equal(ra.bodies, rb.bodies) and torch.equal(ra.weights, rb.weights)
    assert np.array_equal(ra.ages, rb.ages) and np.array_equal(ra.ids, rb.ids)


# ------------------------------------------------------------------ config validation

@pytest.mark.parametrize("kw, msg", [
    (dict(env="moon"), "unknown env"),
    (dict(controller="cpg"), "unknown controller"),
    (dict(size=2), "size"),
    (dict(size=11), "size"),
    (dict(generations=0), "generations"),
    (dict(mode="other"), "unknown mode"),
    (dict(mode="retrain", controller="fixed"), "learnable"),
    (dict(seeds=(1, 1)), "distinct"),
    (dict(precision="f16"), "precision"),
])
def test_bad_config(kw, msg):
    with pytest.raises(ValueError, match=msg):
        cfg(**kw)


def test_default_run_dirs(tmp_path):
    c = cfg(seeds=(3, 4), env="bridge", size=7, controller="fixed")
    assert default_run_dirs(tmp_path, c) == [tmp_path / "bridge7-fixed" / "seed3",
                                             tmp_path / "bridge7-fixed" / "seed4"]


# ------------------------------------------------------------------ a basic run

def test_run_files_and_counts(tmp_path, fake_evaluate, fake_spec, fixed_spec):
    c = cfg(seeds=(1, 2), generations=10)
    dirs = default_run_dirs(tmp_path, c)
    seen = []
    res = run(c, dirs, fake_evaluate, fake_spec, fixed_spec, progress=seen.append)
    # one evaluate call per generation for all runs: 2 x 16, then 2 x 17
    assert [n for n, _ in fake_evaluate.calls] == [32] + [34] * 10
    kw = fake_evaluate.calls[1][1]
    assert kw["weights"].shape == (34, fake_spec.n_params) and kw["weights"].dtype == torch.float64
    assert kw["env"] == "walker" and kw["steps"] == 500 and kw["controller"] == "modular"
    assert [p.generation for p in seen] == list(range(11))
    assert seen[-1].evaluations == 34 and seen[-1].evaluations_per_second > 0
    for r, d in zip(res, dirs):
        assert r.run_dir == d and r.generation == 10
        h = pd.read_parquet(d / "history.parquet")
        assert list(h.columns) == ["generation", "best_fitness", "median_fitness", "best_age",
                                   "best_id", "evaluations", "wall_time", "mean_hamming",
                                   "distinct_bodies", "material_entropy", "oldest_front_age"]
        assert h["generation"].tolist() == list(range(11))
        assert h["evaluations"].tolist() == [16 + 17 * g for g in range(11)]
        assert np.all(np.diff(h["best_fitness"]) >= 0)  # AFPO keeps the best
        assert np.all(h["wall_time"].diff().dropna() >= 0)
        conf = json.loads((d / "config.json").read_text())
        assert conf["taichi_vox_version"] == taichi_vox.__version__
        assert conf["seed"] == r.seed and conf["env"] == "walker" and conf["population"] == 16
        assert conf["steps"] == 500 and conf["mode"] == "coopt" and conf["precision"] == "f64"
        champ = json.loads((d / "champion.json").read_text())
        assert champ["fitness"] == h["best_fitness"].max() == r.champion.fitness
        assert np.array_equal(np.array(champ["body"]), r.champion.body)
        w = torch.load(d / "champion.pt", weights_only=True)
        assert w.shape == (fake_spec.n_params,)
        # the champion's fitness is reproduced by the evaluator
        f = fake_evaluate([r.champion.body], weights=w[None]).fitness[0]
        assert f == pytest.approx(champ["fitness"], abs=1e-12)
        st = RunDir(d).load_checkpoint()
        assert st.generation == 10 and st.bodies.shape == (16, 5, 5) and st.next_id == 16 + 17 * 10
        assert (d / "checkpoint" / "state.json").exists()
        assert not (d / "checkpoint.tmp").exists() and not (d / "checkpoint.old").exists()


def test_fixed_controller_run(tmp_path, fake_evaluate, fake_spec, fixed_spec):
    c = cfg(controller="fixed", generations=5)
    res = run(c, [tmp_path / "r"], fake_evaluate, fake_spec, fixed_spec)
    assert all("weights" not in kw for _, kw in fake_evaluate.calls)
    assert res[0].weights.shape == (16, 0)
    assert torch.load(tmp_path / "r" / "champion.pt", weights_only=True).shape == (0,)


# ------------------------------------------------------------------ offspring, immigrant, ages

def test_offspring_immigrant_and_ages(tmp_path, fake_evaluate, fake_spec, fixed_spec):
    c = cfg(generations=50)
    r = _Run(c, 7, tmp_path / "r", fake_spec, None)
    bodies, w, ages, ids = r.propose()
    assert len(ids) == 16 and np.all(ages == 0) and ids.tolist() == list(range(16))
    r.accept(fake_evaluate(list(bodies), weights=w).fitness, 0.0)
    assert r.generation == 0 and np.all(r.ages == 0)
    body_changes = ctrl_changes = 0
    for g in range(1, 40):
        parents_b, parents_w, parents_a = r.bodies.copy(), r.weights.clone(), r.ages.copy()
        bodies, w, ages, ids = r.propose()
        assert len(ids) == 17
        assert ids.tolist() == list(range(16 + 17 * (g - 1), 16 + 17 * g))
        assert ages[-1] == 0  # immigrant
        assert np.array_equal(ages[:16], parents_a)  # offspring inherit their parent's age
        for k in range(16):
            body_same = np.array_equal(bodies[k], parents_b[k])
            w_same = torch.equal(w[k], parents_w[k])
            assert body_same != w_same  # exactly one component mutated
            body_changes += not body_same
            ctrl_changes += not w_same
        cand_ages = np.concatenate([parents_a, ages])
        cand_ids = np.concatenate([r.ids, ids])
        r.accept(fake_evaluate(list(bodies), weights=w).fitness, 0.0)
        # survivors' ages are their candidate ages + 1
        for i, a in zip(r.ids, r.ages):
            assert a == cand_ages[cand_ids == i][0] + 1
        assert r.ages.max() <= g
    n = body_changes + ctrl_changes
    assert 0.4 < body_changes / n < 0.6  # fair coin


def test_fixed_controller_still_tosses_the_coin(tmp_path, fake_evaluate, fixed_spec):
    c = cfg(controller="fixed")
    r = _Run(c, 3, tmp_path / "r", fixed_spec, None)
    b, w, _, _ = r.propose()
    r.accept(fake_evaluate(list(b)).fitness, 0.0)
    copies = total = 0
    for _ in range(30):
        parents = r.bodies.copy()
        b, w, _, _ = r.propose()
        copies += sum(np.array_equal(b[k], parents[k]) for k in range(16))
        total += 16
        r.accept(fake_evaluate(list(b)).fitness, 0.0)
    assert 0.4 < copies / total < 0.6


# ------------------------------------------------------------------ determinism, resume, lockstep

def test_deterministic(tmp_path, fake_evaluate, fake_spec, fixed_spec):
    c = cfg(seeds=(5,), generations=15)
    a = run(c, [tmp_path / "a"], fake_evaluate, fake_spec, fixed_spec)[0]
    b = run(c, [tmp_path / "b"], fake_evaluate, fake_spec, fixed_spec)[0]
    same_run(a, b)
    other = run(c.replace(seeds=(6,)), [tmp_path / "c"], fake_evaluate, fake_spec, fixed_spec)[0]
    assert not np.array_equal(a.bodies, other.bodies)


@pytest.mark.parametrize("controller", ["modular", "fixed"])
def test_stop_half_and_resume_equals_full_run(tmp_path, fake_evaluate, fake_spec, fixed_spec, controller):
    G = 16
    full = run(cfg(controller=controller, generations=G), [tmp_path / "full"], fake_evaluate, fake_spec, fixed_spec)[0]
    d = tmp_path / "split"
    half = run(cfg(controller=controller, generations=G // 2), [d], fake_evaluate, fake_spec, fixed_spec)[0]
    assert half.generation == G // 2 and len(half.history) == G // 2 + 1
    resumed = run(cfg(controller=controller, generations=G), [d], fake_evaluate, fake_spec, fixed_spec)[0]
    same_run(full, resumed)
    same_history(full.history, pd.read_parquet(d / "history.parquet"))
    assert json.loads((d / "config.json").read_text())["generations"] == G


def test_interrupted_run_resumes_from_last_checkpoint(tmp_path, fake_evaluate, fake_spec, fixed_spec):
    c = cfg(generations=14, checkpoint_every=4)
    full = run(c, [tmp_path / "full"], fake_evaluate, fake_spec, fixed_spec)[0]
    d = tmp_path / "crash"

    def crash(p):
        if p.generation == 10:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        run(c, [d], fake_evaluate, fake_spec, fixed_spec, progress=crash)
    assert RunDir(d).load_checkpoint().generation == 8
    assert pd.read_parquet(d / "history.parquet")["generation"].max() == 8
    # history rows beyond the checkpoint (e.g. written before a crash) are dropped on resume
    h = pd.read_parquet(d / "history.parquet")
    extra = h.iloc[[-1]].copy()
    extra["generation"] = 9
    extra["best_fitness"] = 999.0
    pd.concat([h, extra]).to_parquet(d / "history.parquet", index=False)
    resumed = run(c, [d], fake_evaluate, fake_spec, fixed_spec)[0]
    same_run(full, resumed)
    assert pd.read_parquet(d / "history.parquet")["best_fitness"].max() < 999.0


def test_resume_after_interrupted_checkpoint_swap(tmp_path, fake_evaluate, fake_spec, fixed_spec):
    c = cfg(generations=8, checkpoint_every=4)
    full = run(c, [tmp_path / "full"], fake_evaluate, fake_spec, fixed_spec)[0]
    d = tmp_path / "r"
    run(c.replace(generations=4), [d], fake_evaluate, fake_spec, fixed_spec)
    (d / "checkpoint").rename(d / "checkpoint.old")  # crash between the two renames
    (d / "checkpoint.tmp").mkdir()  # and a half-written new one
    resumed = run(c, [d], fake_evaluate, fake_spec, fixed_spec)[0]
    same_run(full, resumed)


def test_lockstep_equals_one_by_one(tmp_path, fake_evaluate, fake_spec, fixed_spec):
    seeds = (1, 2, 3)
    c = cfg(seeds=seeds, generations=10)
    together = run(c, [tmp_path / f"t{s}" for s in seeds], fake_evaluate, fake_spec, fixed_spec)
    for s, rt in zip(seeds, together):
        alone = run(c.replace(seeds=(s,)), [tmp_path / f"a{s}"], fake_evaluate, fake_spec, fixed_spec)[0]
        same_run(rt, alone)
    # batch order does not matter either
    rev = run(c.replace(seeds=seeds[::-1]), [tmp_path / f"r{s}" for s in seeds[::-1]],
              fake_evaluate, fake_spec, fixed_spec)
    for rt, rr in zip(together, rev[::-1]):
        same_run(rt, rr)


def test_lockstep_with_runs_at_different_generations(tmp_path, fake_evaluate, fake_spec, fixed_spec):
    c = cfg(seeds=(1, 2), generations=10)
    dirs = [tmp_path / "s1", tmp_path / "s2"]
    run(c.replace(seeds=(1,), generations=4), dirs[:1], fake_evaluate, fake_spec, fixed_spec)
    mixed = run(c, dirs, fake_evaluate, fake_spec, fixed_spec)
    ref = run(c, [tmp_path / "x1", tmp_path / "x2"], fake_evaluate, fake_spec, fixed_spec)
    for a, b in zip(mixed, ref):
        same_run(a, b)


def test_already_finished_run_is_returned_unchanged(tmp_path, fake_evaluate, fake_spec, fixed_spec):
    c = cfg(generations=6)
    first = run(c, [tmp_path / "r"], fake_evaluate, fake_spec, fixed_spec)[0]
    n_calls = len(fake_evaluate.calls)
    again = run(c.replace(generations=3), [tmp_path / "r"], fake_evaluate, fake_spec, fixed_spec)[0]
    assert len(fake_evaluate.calls) == n_calls
    same_run(first, again)


# ------------------------------------------------------------------ refusals and corruption

@pytest.mark.parametrize("change", [dict(env="bridge"), dict(size=6), dict(seeds=(2,)),
                                    dict(steps=100), dict(precision="f32"), dict(population=8)])
def test_config_mismatch_refused(tmp_path, fake_evaluate, fake_spec, fixed_spec, change):
    d = tmp_path / "r"
    run(cfg(generations=3), [d], fake_evaluate, fake_spec, fixed_spec)
    before = {p.name: p.read_bytes() for p in d.iterdir() if p.is_file()}
    with pytest.raises(ValueError, match="different configuration"):
        run(cfg(generations=3, **change), [d], fake_evaluate, fake_spec, fixed_spec)
    assert {p.name: p.read_bytes() for p in d.iterdir() if p.is_file()} == before


def test_refusal_happens_before_anything_is_written(tmp_path, fake_evaluate, fake_spec, fixed_spec):
    run(cfg(seeds=(2,), generations=2), [tmp_path / "b"], fake_evaluate, fake_spec, fixed_spec)
    with pytest.raises(ValueError, match="different configuration"):
        # seed 1 -> fresh dir a; seed 3 -> dir b, which holds seed 2
        run(cfg(seeds=(1, 3), generations=2), [tmp_path / "a", tmp_path / "b"],
            fake_evaluate, fake_spec, fixed_spec)
    assert not (tmp_path / "a").exists()


def test_numpy_integers_accepted(tmp_path):
    c = cfg(size=np.int64(5), seeds=[np.int32(4)], generations=np.int64(3))
    assert c.seeds == (4,) and type(c.size) is int and type(c.seeds[0]) is int
    json.dumps(c.run_config(4))


def test_foreign_non_empty_directory_refused(tmp_path, fake_evaluate, fake_spec, fixed_spec):
    d = tmp_path / "r"
    d.mkdir()
    (d / "notes.txt").write_text("mine")
    with pytest.raises(ValueError, match="no config.json"):
        run(cfg(generations=2), [d], fake_evaluate, fake_spec, fixed_spec)
    assert sorted(p.name for p in d.iterdir()) == ["notes.txt"]


@pytest.mark.parametrize("victim, how", [
    ("population.npz", "garble"), ("weights.pt", "garble"), ("torch_rng.pt", "delete"),
    ("state.json", "garble"), ("state.json", "delete"), ("champion_weights.pt", "truncate"),
])
def test_corrupt_checkpoint_names_the_file(tmp_path, fake_evaluate, fake_spec, fixed_spec, victim, how):
    d = tmp_path / "r"
    run(cfg(generations=4), [d], fake_evaluate, fake_spec, fixed_spec)
    path = d / "checkpoint" / victim
    if how == "delete":
        path.unlink()
    elif how == "truncate":
        path.write_bytes(path.read_bytes()[:10])
    else:
        data = bytearray(path.read_bytes())
        data[len(data) // 2] ^= 0xFF
        path.write_bytes(bytes(data) if victim != "state.json" else b"{not json")
    with pytest.raises(RunDirError, match=victim.replace(".", r"\.")) as exc:
        run(cfg(generations=8), [d], fake_evaluate, fake_spec, fixed_spec)
    assert isinstance(exc.value, ValueError)


def test_missing_history_is_reported(tmp_path, fake_evaluate, fake_spec, fixed_spec):
    d = tmp_path / "r"
    run(cfg(generations=4), [d], fake_evaluate, fake_spec, fixed_spec)
    (d / "history.parquet").unlink()
    with pytest.raises(ValueError, match="history.parquet"):
        run(cfg(generations=8), [d], fake_evaluate, fake_spec, fixed_spec)


def test_evaluator_returning_wrong_count(tmp_path, fake_spec, fixed_spec):
    class Bad:
        fitness = np.zeros(3)

    with pytest.raises(ValueError, match="fitness values"):
        run_evolution(cfg(generations=1), [tmp_path / "r"], evaluate=lambda b, **k: Bad(),
                      controller_spec=fake_spec)


def test_wrong_number_of_dirs(tmp_path, fake_evaluate, fake_spec, fixed_spec):
    with pytest.raises(ValueError, match="one run directory per seed"):
        run(cfg(seeds=(1, 2)), [tmp_path / "a"], fake_evaluate, fake_spec, fixed_spec)


# ------------------------------------------------------------------ retrain mode

def test_retrain_freezes_bodies(tmp_path, fake_evaluate, fake_spec, fixed_spec):
    b1 = np.zeros((5, 5), dtype=np.int64)
    b1[4] = [3, 3, 1, 2, 4]
    b2 = np.zeros((5, 5), dtype=np.int64)
    b2[3:, :2] = [[4, 4], [3, 1]]
    c = cfg(mode="retrain", seeds=(1, 2), generations=8)
    dirs = default_run_dirs(tmp_path, c)
    assert dirs[0].parent.name == "walker5-modular-retrain"
    res = run(c, dirs, fake_evaluate, fake_spec, fixed_spec, bodies=[b1, b2])
    for r, b in zip(res, (b1, b2)):
        assert all(np.array_equal(x, b) for x in r.bodies)
        assert np.array_equal(r.champion.body, b)
        assert json.loads((r.run_dir / "config.json").read_text())["body"] == b.tolist()
    assert [n for n, _ in fake_evaluate.calls] == [32] + [34] * 8
    h = res[0].history
    assert h["best_fitness"].iloc[-1] > h["best_fitness"].iloc[0]  # controller optimisation works
    # lockstep == alone, and resuming works, in retrain mode too
    alone = run(c.replace(seeds=(2,)), [tmp_path / "alone"], fake_evaluate, fake_spec, fixed_spec, bodies=[b2])[0]
    same_run(res[1], alone)
    with pytest.raises(ValueError, match="different configuration"):
        run(c.replace(seeds=(2,)), [tmp_path / "alone"], fake_evaluate, fake_spec, fixed_spec, bodies=[b1])


def test_retrain_input_checks(tmp_path, fake_evaluate, fake_spec, fixed_spec):
    c = cfg(mode="retrain", seeds=(1,), generations=2)
    with pytest.raises(ValueError, match="one body per seed"):
        run(c, [tmp_path / "a"], fake_evaluate, fake_spec, fixed_spec)
    with pytest.raises(ValueError, match="shape"):
        run(c, [tmp_path / "a"], fake_evaluate, fake_spec, fixed_spec, bodies=[np.ones((3, 3), int) * 3])
    with pytest.raises(ValueError, match="only in mode 'retrain'"):
        run(cfg(), [tmp_path / "a"], fake_evaluate, fake_spec, fixed_spec, bodies=[np.ones((5, 5), int)])


# ------------------------------------------------------------------ the real controller specs

@pytest.mark.parametrize("controller", ["fixed", "modular", "global"])
def test_real_controller_specs(tmp_path, fake_evaluate, controller):
    c = cfg(controller=controller, seeds=(1, 2), generations=3, size=4)
    res = run_evolution(c, [tmp_path / "a", tmp_path / "b"], evaluate=fake_evaluate)
    from taichi_vox.controllers import get_controller

    P = get_controller(controller, grid_shape=(4, 4)).n_params
    assert res[0].weights.shape == (16, P)
    if controller == "modular":
        assert P == 2401
    if controller != "fixed":
        assert fake_evaluate.calls[-1][1]["weights"].shape == (34, P)
    alone = run_evolution(c.replace(seeds=(2,)), [tmp_path / "c"], evaluate=fake_evaluate)[0]
    same_run(res[1], alone)

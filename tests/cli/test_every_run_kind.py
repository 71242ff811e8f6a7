"""One run of each kind -- a PPO controller, GA, MAP-Elites, a landscape and a `tvox ppo` job --
through `tvox render`, `tvox figures` and `tvox view`, at tiny budgets (issue 34: render said
"unknown controller 'ppo'", figures drew nothing of PPO runs, view had no PPO replays and called
a `tvox ppo` directory corrupt, t-SNE dropped every strategy but AFPO's)."""
import json

import pandas as pd
import pytest

from cli_helpers import invoke

TINY = ["--seeds", "1-2", "--generations", "2", "--population", "4", "--steps", "20", "--arch", "cpu"]
BODY = [[3, 3, 3], [3, 0, 3], [3, 0, 3]]


@pytest.fixture(scope="module")
def kinds(tmp_path_factory):
    """{kind: path}: three co-optimisation experiments below runs/, a landscape and a tvox ppo job."""
    root = tmp_path_factory.mktemp("kinds")
    runs = root / "runs"
    commands = {
        "ppo-controller": ["evolve", "--env", "walker", "--size", "3", "--controller", "ppo", "--algorithm", "ga",
                           "--ppo-timesteps", "64", "--seeds", "1-2", "--generations", "1", "--population", "3",
                           "--steps", "20", "--arch", "cpu"],
        "ga": ["evolve", "--env", "walker", "--size", "3", "--controller", "fixed", "--algorithm", "ga", *TINY],
        "map-elites": ["evolve", "--env", "walker", "--size", "3", "--controller", "modular",
                       "--algorithm", "map-elites", *TINY],
    }
    for args in commands.values():
        res = invoke([*args, "--out", str(runs)])
        assert res.exit_code == 0, res.output
    land = root / "land"
    res = invoke(["landscape", "--size", "3", "--sample", "3", "--generations", "1", "--population", "2",
                  "--steps", "20", "--chunk-size", "3", "--arch", "cpu", "--out", str(land)])
    assert res.exit_code == 0, res.output
    body = root / "biped.json"
    body.write_text(json.dumps(BODY))
    ppo_dir = root / "ppo"
    res = invoke(["ppo", "--env", "walker", "--body", str(body), "--timesteps", "64", "--envs-per-body", "2",
                  "--arch", "cpu", "--out", str(ppo_dir)])
    assert res.exit_code == 0, res.output
    return {"root": root, "ppo-controller": runs / "Walker-v0-3-ppo-ga", "ga": runs / "walker3-fixed-ga",
            "map-elites": runs / "walker3-modular-map-elites", "runs": runs, "landscape": land, "tvox-ppo": ppo_dir}


@pytest.mark.parametrize("kind", ["ppo-controller", "ga", "map-elites"])
def test_render_draws_every_co_optimisation_kind(kinds, kind, tmp_path):
    res = invoke(["render", str(kinds[kind] / "seed1"), "--arch", "cpu", "--out", str(tmp_path)])
    assert res.exit_code == 0, res.output
    assert (tmp_path / "timelapse.png").stat().st_size > 0
    # the replay scores what the run stored (a PPO policy: its evaluation return)
    last = res.output.strip().splitlines()[-1]
    shown, stored = last.split()[1], last.split("stored ")[1].rstrip(")")
    assert float(shown) == pytest.approx(float(stored), abs=1e-4), last
    assert last.startswith("return" if kind == "ppo-controller" else "fitness")


def test_render_draws_a_tvox_ppo_job_and_refuses_a_landscape_by_its_kind(kinds, tmp_path):
    res = invoke(["render", str(kinds["tvox-ppo"]), "--arch", "cpu", "--out", str(tmp_path / "ppo")])
    assert res.exit_code == 0, res.output
    assert (tmp_path / "ppo" / "timelapse-biped.png").is_file()
    summary = json.loads((kinds["tvox-ppo"] / "summary.json").read_text())
    assert float(res.output.split("return ")[-1]) == pytest.approx(summary["eval_return"][0], abs=1e-4)
    res = invoke(["render", str(kinds["landscape"])])
    assert res.exit_code == 1 and "tvox landscape directory" in res.output and "Traceback" not in res.output


def test_figures_draw_every_strategy_and_ppo(kinds, tmp_path):
    res = invoke(["figures", str(kinds["runs"]), "--out", str(tmp_path)])
    assert res.exit_code == 0, res.output
    assert "skipped retrain: no retrain runs" in res.output  # a skipped figure says why, without -v
    for name in ("fitness_over_time", "final_fitness", "champion_bodies", "tsne", "archive_heatmap"):
        assert (tmp_path / f"{name}.png").is_file(), (name, res.output)
    curves = pd.read_csv(tmp_path / "fitness_over_time_curves.csv")
    assert {"ppo (ga)", "fixed (ga)", "modular (map-elites)"} <= set(curves["group"])
    summary = pd.read_csv(tmp_path / "summary.csv")
    tsne = summary[summary["figure"] == "tsne"]
    # the 4 walker 3x3 champions of ga and map-elites are embedded (the PPO runs: Walker-v0:3, scored by the return)
    assert {"fixed (ga)", "modular (map-elites)"} <= set(tsne["group"])
    assert set(summary.loc[summary["figure"] == "tsne", "setting"]) >= {"W3"}


def test_figures_name_other_kinds_and_draw_a_landscape(kinds, tmp_path):
    res = invoke(["figures", str(kinds["runs"]), str(kinds["tvox-ppo"]), str(kinds["landscape"]),
                  "--out", str(tmp_path)])
    assert res.exit_code == 0, res.output
    assert "tvox ppo training directory" in res.output and "corrupt" not in res.output
    assert (tmp_path / "landscape-land" / "landscape_distribution.png").is_file()
    alone = invoke(["figures", str(kinds["tvox-ppo"]), "--out", str(tmp_path / "alone")])
    assert alone.exit_code == 1 and "tvox ppo training directory" in alone.output


def test_figures_default_out_is_beside_the_runs(kinds, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # nothing lands in the working directory (in a checkout: the tracked figures/)
    res = invoke(["figures", str(kinds["ga"])])
    assert res.exit_code == 0, res.output
    assert (kinds["ga"] / "figures" / "final_fitness.png").is_file() and not (tmp_path / "figures").exists()


def test_view_replays_every_kind_and_calls_none_corrupt(kinds, tmp_path):
    from taichi_vox.analysis.view import view_data

    data = view_data([kinds["runs"], kinds["tvox-ppo"], kinds["landscape"]], every=5, arch="cpu")
    rows = data["runs"]
    assert not [r for r in rows if r["note"]], [r["note"] for r in rows if r["note"]]
    assert all(r["replay"] is not None for r in rows), [(r["run"], r["replay"]) for r in rows]
    assert {"ppo (ga)", "fixed (ga)", "modular (map-elites)", "tvox ppo (given body)"} == {r["group"] for r in rows}
    ppo_rows = [r for r in rows if r["group"] == "ppo (ga)"]
    for r in ppo_rows:  # the replay of a PPO champion returns its stored fitness
        rep = data["replays"][r["replay"]]
        assert rep["fitness"] == pytest.approx(rep["stored_fitness"], abs=1e-4)
    assert any("tvox landscape directory" in n for n in data["notes"])
    res = invoke(["view", str(kinds["tvox-ppo"]), "--no-replays", "--out", str(tmp_path / "p.html")])
    assert res.exit_code == 0, res.output
    assert "corrupt" not in (tmp_path / "p.html").read_text()


def test_evaluate_and_retrain_take_ppo_champions_and_name_other_kinds(kinds, tmp_path):
    src = str(kinds["ppo-controller"])
    res = invoke(["evaluate", "--from-champions", src, "--steps", "20", "--arch", "cpu",
                  "--out", str(tmp_path / "e.csv")])
    assert res.exit_code == 0 and (tmp_path / "e.csv").is_file(), res.output
    res = invoke(["retrain", "--from-champions", src, "--generations", "1", "--population", "3", "--steps", "20",
                  "--arch", "cpu", "--out", str(tmp_path / "rt")])
    assert res.exit_code == 0, res.output
    for kind, words in (("tvox-ppo", "tvox ppo directory"), ("landscape", "tvox landscape directory")):
        res = invoke(["evaluate", "--from-champions", str(kinds[kind]), "--out", str(tmp_path / f"{kind}.csv")])
        assert res.exit_code == 1 and words in res.output, res.output

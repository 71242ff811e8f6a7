"""Transfer across tasks: champions evolved on Climber-v0 retrained and scored on Carrier-v0
(`tvox retrain/evaluate --env OTHER`), and the refusal of a world that cannot hold the bodies."""
import json

import numpy as np
import pandas as pd
import pytest
from click.testing import CliRunner

import taichi_vox as tv
from taichi_vox import cli
from taichi_vox.analysis import load_runs
from taichi_vox.evo.champions import load_champion

from cli_helpers import invoke

SOURCE = "Climber-v0-5-fixed"
TRANSFER = "Climber-v0-5-fixed-retrain-modular-on-Carrier-v0"
TINY = ["--arch", "cpu", "--steps", "20"]


def evolve_args(out, env="Climber-v0", size=5):
    return ["evolve", "--env", env, "--size", str(size), "--controller", "fixed", "--seeds", "1-2",
            "--generations", "1", "--population", "3", "--out", str(out), *TINY]


@pytest.fixture(scope="module")
def climbed(tmp_path_factory):
    out = tmp_path_factory.mktemp("transfer")
    res = invoke(evolve_args(out))
    assert res.exit_code == 0, res.output
    return out


@pytest.fixture(scope="module")
def transferred(climbed):
    out = climbed / "retrain"
    res = invoke(["retrain", "--from-champions", str(climbed / SOURCE), "--env", "Carrier-v0",
                  "--generations", "1", "--population", "3", "--out", str(out), *TINY])
    assert res.exit_code == 0, res.output
    return out


def test_retrain_onto_another_task(climbed, transferred):
    assert sorted(p.name for p in transferred.iterdir()) == [TRANSFER]
    for seed in (1, 2):
        source = load_champion(climbed / SOURCE / f"seed{seed}")
        d = transferred / TRANSFER / f"seed{seed}"
        cfg = json.loads((d / "config.json").read_text())
        assert (cfg["env"], cfg["size"], cfg["mode"], cfg["controller"], cfg["steps"]) == \
            ("Carrier-v0", 5, "retrain", "modular", 20)
        assert (cfg["source"], cfg["source_env"], cfg["source_controller"]) == (SOURCE, "Climber-v0", "fixed")
        assert np.array_equal(np.asarray(cfg["body"]), source.body)
        champ = load_champion(d)
        assert np.array_equal(champ.body, source.body)  # the body is frozen
        # the champion's fitness is its return on the target task, not on the source task
        res = tv.evaluate([champ.body], env="Carrier-v0", controller="modular", steps=20, arch="cpu",
                          precision="f64", weights=champ.weights[None])
        assert res.task == "Carrier-v0"
        assert champ.fitness == pytest.approx(float(res.fitness[0]), abs=1e-9)


def test_transfer_runs_form_their_own_group(transferred):
    runs = load_runs(transferred).runs
    assert set(runs["group"]) == {"modular retrained on fixed bodies from Climber-v0"}
    assert set(runs["setting"]) == {"Carrier-v0:5"}


def test_retrain_without_env_is_unchanged(climbed, tmp_path):
    res = invoke(["retrain", "--from-champions", str(climbed / SOURCE), "--generations", "1",
                  "--population", "3", "--out", str(tmp_path), *TINY])
    assert res.exit_code == 0, res.output
    assert sorted(p.name for p in tmp_path.iterdir()) == [f"{SOURCE}-retrain-modular"]
    cfg = json.loads((tmp_path / f"{SOURCE}-retrain-modular" / "seed1" / "config.json").read_text())
    assert cfg["env"] == "Climber-v0" and "source_env" not in cfg and "group" not in cfg


def test_evaluate_onto_another_task(climbed):
    res = invoke(["evaluate", "--from-champions", str(climbed / SOURCE), "--env", "Carrier-v0",
                  "--controller", "fixed", *TINY])
    assert res.exit_code == 0, res.output
    out = climbed / SOURCE / "evaluate-fixed-on-Carrier-v0.csv"
    assert f"wrote {out}" in res.output and "on Carrier-v0" in res.output
    table = pd.read_csv(out).sort_values("seed")
    assert set(table["env"]) == {"Climber-v0"} and set(table["target_env"]) == {"Carrier-v0"}
    bodies = [load_champion(climbed / SOURCE / f"seed{s}").body for s in (1, 2)]
    expected = tv.evaluate(bodies, env="Carrier-v0", controller="fixed", steps=20, arch="cpu", precision="f64")
    np.testing.assert_allclose(table["fitness"].to_numpy(), np.asarray(expected.fitness), atol=1e-9)


def _one_error_line(res, *words):
    assert res.exit_code != 0 and "Traceback" not in res.output
    error_lines = [line for line in res.output.splitlines() if line.startswith("Error")]
    assert len(error_lines) == 1, res.output
    assert all(w in error_lines[0] for w in words), res.output


def test_world_that_cannot_hold_the_body_is_refused(tmp_path):
    walked = tmp_path / "walked"
    assert invoke(evolve_args(walked, env="walker", size=6)).exit_code == 0
    source = walked / "walker6-fixed"
    before = sorted(p.relative_to(walked) for p in walked.rglob("*"))
    out = tmp_path / "retrain"
    res = CliRunner().invoke(cli.main, ["retrain", "--from-champions", str(source), "--env", "Climber-v0",
                                        "--generations", "1", "--out", str(out), *TINY])
    _one_error_line(res, "walker6-fixed", "Climber-v0", "size 6 does not fit Climber-v0", "3..5")
    assert not out.exists()
    res = CliRunner().invoke(cli.main, ["evaluate", "--from-champions", str(source), "--env", "Climber-v0", *TINY])
    _one_error_line(res, "walker6-fixed", "size 6 does not fit Climber-v0")
    assert sorted(p.relative_to(walked) for p in walked.rglob("*")) == before  # nothing written


def test_unknown_target_is_refused(climbed, tmp_path):
    out = tmp_path / "retrain"
    res = CliRunner().invoke(cli.main, ["retrain", "--from-champions", str(climbed / SOURCE), "--env", "Moon-v0",
                                        "--out", str(out), *TINY])
    assert res.exit_code != 0 and "Moon-v0" in res.output and "Traceback" not in res.output
    assert not out.exists()

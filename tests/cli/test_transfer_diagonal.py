"""The transfer matrix's diagonal is the same-task retrain (issue 34): `tvox retrain` of a run's
champions in their own task, then `--env Carrier-v0`, then `tvox figures`. The W5 -> W5 cell of
'modular on fixed bodies' once showed the fixed co-optimisation's own fitness (3.59, n=3),
ignoring the retrain runs; it must be the retrain runs' own fitness."""
import numpy as np
import pandas as pd
import pytest

from cli_helpers import invoke
from taichi_vox.analysis.runs import load_runs

TINY = ["--population", "3", "--steps", "20", "--arch", "cpu"]


@pytest.fixture(scope="module")
def quickstart(tmp_path_factory):
    root = tmp_path_factory.mktemp("transfer") / "quickstart"
    steps = [["evolve", "--env", "walker", "--size", "5", "--controller", "fixed", "--seeds", "1-3",
              "--generations", "2", *TINY, "--out", str(root)],
             ["retrain", "--from-champions", str(root), "--generations", "2", *TINY],
             ["retrain", "--from-champions", str(root / "walker5-fixed"), "--env", "Carrier-v0", "--generations", "2",
              *TINY]]
    for args in steps:
        res = invoke(args)
        assert res.exit_code == 0, res.output
    res = invoke(["figures", str(root), "--out", str(root / "figs")])
    assert res.exit_code == 0, res.output
    return root


def test_the_diagonal_is_the_same_task_retrain(quickstart):
    cells = pd.read_csv(quickstart / "figs" / "transfer_matrix.csv")
    panel = cells[cells["panel"] == "modular on fixed bodies"]
    diag = panel[panel["diagonal"].astype(bool)]
    assert len(diag) == 1 and diag.iloc[0]["source"] == "W5" and diag.iloc[0]["target"] == "W5"
    data = load_runs(quickstart)
    runs = data.runs
    retrained = runs[(runs["mode"] == "retrain") & runs["source_env"].isna() & (runs["setting"] == "W5")]
    coopt = runs[runs["coopt"]]
    assert len(retrained) == 3 and diag.iloc[0]["n"] == 3
    assert diag.iloc[0]["median"] == pytest.approx(float(np.median(retrained["final_fitness"])))
    assert diag.iloc[0]["kind"] == "retrained"
    # and not the co-optimisation's fitness, which the fixed controller reaches far above a fresh modular one
    assert diag.iloc[0]["median"] != pytest.approx(float(np.median(coopt["final_fitness"])))
    off = panel[~panel["diagonal"].astype(bool)].iloc[0]
    transfer = runs[runs["source_env"].notna()]
    assert (off["source"], off["target"], off["n"]) == ("W5", "Carrier-v0:5", 3)
    assert off["median"] == pytest.approx(float(np.median(transfer["final_fitness"])))


def test_walker_v0_retrain_is_the_same_task(quickstart, tmp_path):
    """Walker-v0 is walker: retraining there is the same-task retrain, not a transfer."""
    res = invoke(["retrain", "--from-champions", str(quickstart / "walker5-fixed"), "--env", "Walker-v0",
                  "--generations", "1", *TINY, "--out", str(tmp_path)])
    assert res.exit_code == 0, res.output
    assert (tmp_path / "walker5-fixed-retrain-modular" / "seed1" / "config.json").is_file()
    assert not any("-on-" in p.name for p in tmp_path.iterdir())

"""Experiments are keyed by their directory, every strategy's runs reach every figure, and an
older run of Walker-v0 is the walker setting (issue 34)."""
import numpy as np
import pandas as pd

from taichi_vox.analysis import load_runs, make_all_figures
from taichi_vox.analysis.figures import fig_fitness_over_time, fig_tsne
from taichi_vox.analysis.view import view_data

from analysis_fakes import write_run

BODIES = [np.array(b) for b in ([[3, 3, 3], [3, 0, 3], [3, 0, 3]], [[4, 4, 4], [3, 0, 3], [3, 0, 3]],
                                [[3, 3, 3], [4, 0, 4], [3, 0, 3]], [[1, 3, 3], [3, 0, 3], [3, 0, 4]])]


def test_same_named_experiments_of_two_roots_stay_apart(tmp_path):
    """runs/sig and runs/nosig both hold walker3-modular: neither figures nor view averages them."""
    for root, gens in (("sig", (1.0, 2.0, 3.0, 4.0, 5.0)), ("nosig", (9.0, 9.5))):
        for seed in (1, 2):
            write_run(tmp_path / root / "walker3-modular" / f"seed{seed}", controller="modular", seed=seed,
                      best=gens)
    data = load_runs([tmp_path / "sig", tmp_path / "nosig"])
    groups = set(data.runs["group"])
    assert len(groups) == 2 and all(g.startswith("modular [") and g.endswith("]") for g in groups)
    assert {g.split("[")[1].rstrip("]").rsplit("/", 1)[-1] for g in groups} == {"sig", "nosig"}
    assert data.runs["experiment"].nunique() == 2
    rows = fig_fitness_over_time(data, tmp_path / "out", n_boot=20)
    finals = {r["group"]: (r["value"], r["n"]) for r in rows}
    assert sorted(finals.values()) == [(5.0, 2), (9.5, 2)]  # no 1-generation seed in a 5-generation curve
    page = view_data([tmp_path / "sig", tmp_path / "nosig"], replays=False)
    assert len({e["experiment"] for e in page["curves"]["experiments"]}) == 2
    # a single root keeps the plain names
    single = load_runs(tmp_path / "sig")
    assert set(single.runs["group"]) == {"modular"} and set(single.runs["experiment"]) == {"walker3-modular"}


def test_tsne_takes_every_strategy_and_a_lone_setting_does_not_drop_the_rest(tmp_path):
    """ga, map-elites and innovation-protection champions (all 3x3) are embedded; one Climber-v0
    run beside them is left out with a note instead of replacing them."""
    k = 0
    for algorithm in ("ga", "map-elites", "innovation-protection"):
        for seed in (1, 2):
            write_run(tmp_path / f"walker3-fixed-{algorithm}" / f"seed{seed}", seed=seed, body=BODIES[k % 4],
                      extra_config={"algorithm": algorithm, "group": f"fixed ({algorithm})"})
            k += 1
    write_run(tmp_path / "Climber-v0-3-fixed" / "seed1", env="Climber-v0", body=BODIES[0])
    rows = fig_tsne(load_runs(tmp_path), tmp_path / "out")
    points = pd.DataFrame([r for r in rows if r["statistic"] == "tsne_x"])
    assert set(points["setting"]) == {"W3"} and len(points) == 6
    assert set(points["group"]) == {"fixed (ga)", "fixed (map-elites)", "fixed (innovation-protection)"}


def test_an_older_walker_v0_run_is_the_walker_setting_and_ppo_keeps_its_task(tmp_path):
    write_run(tmp_path / "Walker-v0-3-fixed" / "seed1", env="Walker-v0")
    write_run(tmp_path / "Walker-v0-3-ppo" / "seed1", env="Walker-v0", controller="ppo")
    runs = load_runs(tmp_path).runs.set_index("controller")
    assert (runs.loc["fixed", "setting"], runs.loc["fixed", "env"]) == ("W3", "walker")
    assert (runs.loc["ppo", "setting"], runs.loc["ppo", "env"]) == ("Walker-v0:3", "Walker-v0")
    out = make_all_figures(tmp_path, tmp_path / "figs", n_boot=10)
    assert "fitness_over_time" in out["files"]  # a ppo run is a co-optimisation run
    curves = pd.read_csv(tmp_path / "figs" / "fitness_over_time_curves.csv")
    assert set(curves["group"]) == {"fixed", "ppo"}


def test_report_states_the_fitness_evaluate_computes(synthetic_root, tmp_path):
    """report.md's formula of R once left out the -3 unstable term; it is now made from evaluate's constants."""
    import shutil

    from taichi_vox.analysis.report import paper_fitness_formula, write_report
    from taichi_vox.envs.constants import UNSTABLE_PENALTY
    from taichi_vox.evaluation import DECISION_COST

    grid = tmp_path / "grid"
    shutil.copytree(synthetic_root, grid)
    text = write_report(grid).read_text()
    formula = paper_fitness_formula()
    assert f"{UNSTABLE_PENALTY:g}·unstable" in formula and f"{DECISION_COST:g}·decisions" in formula
    assert formula in text and "0.01/step" not in text

"""Every in-kernel EvoGym task in the evolution pipeline: setting and experiment names, default
episode length, refusals (unknown task, task not scored in the kernel, size the task cannot place)."""
import numpy as np
import pytest

from taichi_vox.envs.task_worlds import TASK_IDS, task_info, task_world
from taichi_vox.evo import EvolutionConfig, run_evolution
from taichi_vox.evo.config import evolvable_task_ids, fitting_sizes
from taichi_vox.evo.settings import (experiment_controller, experiment_name, normalise_setting,
                                     parse_setting, retrain_experiment_name, setting_name)
from taichi_vox.kernels.rewards import NOT_FUSED


def cfg(**kw):
    base = dict(env="Climber-v0", size=5, controller="fixed", generations=2, population=3, seeds=(1,))
    return EvolutionConfig(**{**base, **kw})


def test_paper_names_unchanged():
    assert setting_name("walker", 5) == "W5" and setting_name("bridge", 7) == "B7"
    assert parse_setting("W5") == ("walker", 5) and parse_setting("b7") == ("bridge", 7)
    assert experiment_name("walker", 5, "fixed") == "walker5-fixed"
    assert experiment_name("bridge", 7, "modular", "retrain") == "bridge7-modular-retrain"
    c = EvolutionConfig(env="walker", size=5, controller="fixed", generations=1)
    assert (c.setting, c.experiment, c.steps) == ("W5", "walker5-fixed", 500)


def test_task_names_round_trip_and_cannot_clash():
    assert setting_name("Climber-v0", 5) == "Climber-v0:5"
    assert parse_setting("Climber-v0:5") == ("Climber-v0", 5)
    assert normalise_setting(" climber-v0:7 ") == "Climber-v0:7" and normalise_setting("w5") == "W5"
    assert experiment_name("Climber-v0", 5, "fixed") == "Climber-v0-5-fixed"
    assert experiment_controller("Climber-v0-5-modular") == "modular"
    assert retrain_experiment_name("Climber-v0-5-fixed", "modular") == "Climber-v0-5-fixed-retrain-modular"
    # every task x size names a distinct setting and experiment, none a paper one
    names = {setting_name(t, s) for t in TASK_IDS for s in range(3, 11)}
    assert len(names) == len(TASK_IDS) * 8 and not names & {"W5", "W7", "B5", "B7"}
    for n in names:  # the paper's worlds by task id are the paper's settings (one setting, the paper's R)
        paper = {"Walker-v0": "W", "BridgeWalker-v0": "B"}.get(n.split(":")[0])
        assert normalise_setting(n) == (f"{paper}{n.split(':')[1]}" if paper else n)
    exps = {experiment_name(t, s, "fixed") for t in TASK_IDS for s in range(3, 11)}
    assert len(exps) == len(names) and not exps & {experiment_name(w, s, "fixed")
                                                    for w in ("walker", "bridge") for s in range(3, 11)}


@pytest.mark.parametrize("bad, words", [("Moon-v0:5", ["unknown task", "Climber-v0", "Carrier-v0"]),
                                        ("Climber-v0:x", ["Climber-v0:5"]),
                                        ("Climber-v0:12", ["size"]), ("X5", ["W5", "Climber-v0:5"])])
def test_bad_setting_names(bad, words):
    with pytest.raises(ValueError) as e:
        parse_setting(bad)
    assert all(w in str(e.value) for w in words) and "\n" not in str(e.value)


def test_every_scored_task_is_accepted_with_its_episode_limit():
    ids = evolvable_task_ids()
    # 28 tasks scored by their episode return (the two area tasks included), plus Walker-v0 and
    # BridgeWalker-v0 (the paper's R); Catcher-v0 and BidirectionalWalker-v0 draw their starts per episode
    assert len(ids) == 30 and set(ids) | set(NOT_FUSED) == set(TASK_IDS)
    for t in ids:
        c = cfg(env=t, size=3)
        assert c.steps == task_info(t).max_episode_steps
        if t in ("Walker-v0", "BridgeWalker-v0"):  # the paper's worlds: one setting whatever the name
            world = {"Walker-v0": "walker", "BridgeWalker-v0": "bridge"}[t]
            assert (c.env, c.setting, c.experiment) == (world, f"{world[0].upper()}3", f"{world}3-fixed")
        else:
            assert c.setting == f"{t}:3" and c.experiment == f"{t}-3-fixed"
    assert cfg(steps=20).steps == 20


def test_unknown_task_lists_valid_ids():
    with pytest.raises(ValueError) as e:
        cfg(env="Moon-v0")
    msg = str(e.value)
    assert "\n" not in msg and "walker" in msg and all(t in msg for t in evolvable_task_ids())


@pytest.mark.parametrize("task", sorted(NOT_FUSED))
def test_task_not_scored_in_the_kernel_is_refused(task):
    with pytest.raises(ValueError, match=f"{task} cannot be scored by evaluate"):
        cfg(env=task, size=3)


def test_fitting_sizes_come_from_the_world():
    assert fitting_sizes("Climber-v0") == [3, 4, 5]  # the pipe is 5 cells wide inside
    assert fitting_sizes("Carrier-v0") == [3, 4, 5]  # the package sits above the robot
    assert fitting_sizes("Walker-v0") == list(range(3, 11))
    for t in TASK_IDS:
        for s in range(3, 11):
            try:
                task_world(t, body=np.ones((s, s), dtype=int))
                ok = True
            except ValueError:
                ok = False
            assert (s in fitting_sizes(t)) == ok


def test_size_the_task_cannot_place_is_refused_before_writing(tmp_path, fake_evaluate):
    with pytest.raises(ValueError) as e:
        cfg(size=6)
    msg = str(e.value)
    assert "size 6 does not fit Climber-v0" in msg and "3..5" in msg and "pipe" in msg and "\n" not in msg
    assert not any(tmp_path.iterdir())


def test_run_evolution_passes_the_task_and_its_steps(tmp_path, fake_evaluate, fixed_spec):
    c = cfg()
    run_evolution(c, [tmp_path / "s1"], evaluate=fake_evaluate, controller_spec=fixed_spec)
    assert fake_evaluate.calls and all(kw["env"] == "Climber-v0" and kw["steps"] == 400
                                       for _, kw in fake_evaluate.calls)

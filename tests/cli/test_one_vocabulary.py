"""One vocabulary across `tvox` commands (issue 34): the same option names, one scoring rule,
names accepted alike and unknown ones answered with the closest, exit status 2 for usage errors
and 1 for failures, and the findings of the issue that were plain wrong answers."""
import json
import os
import signal

import click
import pytest

from cli_helpers import invoke
from taichi_vox import cli
from taichi_vox.cli.options import ARCHES
from taichi_vox.envs.tasks.registry import TASK_IDS, kernel_scored_task_ids, random_start_task_ids

TINY = ["--seeds", "1", "--generations", "1", "--population", "3", "--steps", "20", "--arch", "cpu"]


def _options(command) -> dict:
    return {opt: p for p in command.params if isinstance(p, click.Option) for opt in p.opts}


def test_every_command_names_its_options_alike():
    """--arch wherever a backend is chosen, --seeds wherever a seed is given, never --device or --seed."""
    for name, command in cli.main.commands.items():
        opts = _options(command)
        assert "--device" not in opts and "--seed" not in opts, name
        if name != "figures":  # the one command that simulates nothing
            assert "--arch" in opts, name
            assert tuple(opts["--arch"].type.choices) == ARCHES, name  # the one shared option
    for name in ("evolve", "grid", "landscape", "ppo"):
        assert "--seeds" in _options(cli.main.commands[name]), name


def test_single_seed_commands_take_one_and_refuse_a_list(tmp_path):
    res = invoke(["landscape", "--seeds", "1-3", "--sample", "2", "--out", str(tmp_path / "l")])
    assert res.exit_code == 2 and "takes one" in res.output and not (tmp_path / "l").exists()


def test_walker_and_walker_v0_are_one_setting(tmp_path):
    a = invoke(["evolve", "--env", "walker", "--size", "3", "--controller", "fixed", *TINY, "--out", str(tmp_path / "a")])
    b = invoke(["evolve", "--env", "Walker-v0", "--size", "3", "--controller", "fixed", *TINY, "--out", str(tmp_path / "b")])
    assert a.exit_code == 0 and b.exit_code == 0, a.output + b.output
    for out in ("a", "b"):
        assert (tmp_path / out / "walker3-fixed" / "seed1").is_dir(), list((tmp_path / out).iterdir())
        assert json.loads((tmp_path / out / "walker3-fixed" / "seed1" / "config.json").read_text())["env"] == "walker"
    fit = [json.loads((tmp_path / o / "walker3-fixed" / "seed1" / "champion.json").read_text())["fitness"]
           for o in ("a", "b")]
    assert fit[0] == fit[1]


def test_the_help_states_the_scoring_rule():
    for command in ("evolve", "grid", "landscape"):
        text = " ".join(invoke([command, "--help"]).output.split())
        assert "walker and Walker-v0" in text and "paper's fitness R" in text and "episode return" in text, command
    assert "Walker-v0 are one world" in " ".join(invoke(["--help"]).output.split())


def test_settings_name_the_paper_worlds_by_task_id_too():
    from taichi_vox.evo.grid import GridPlan
    from taichi_vox.evo.settings import canonical_env, normalise_setting

    assert normalise_setting("Walker-v0:5") == "W5" and normalise_setting("bridgewalker-v0:7") == "B7"
    assert canonical_env("walker", "ppo") == "Walker-v0" and canonical_env("Walker-v0", "modular") == "walker"
    with pytest.raises(ValueError, match="given more than once"):
        GridPlan(settings=("W5", "Walker-v0:5"), seeds=(1,))


def test_unknown_names_get_the_closest_and_only_what_is_accepted(tmp_path):
    res = invoke(["evolve", "--env", "Climer-v0", "--size", "5", "--controller", "fixed", "--out", str(tmp_path)])
    assert res.exit_code == 2
    line = next(ln for ln in res.output.splitlines() if ln.startswith("Error"))
    assert "did you mean Climber-v0" in line
    listed = line.split("(valid: ")[1]
    assert all(t in listed for t in kernel_scored_task_ids())
    assert not any(t in listed for t in random_start_task_ids())  # refused ones are not offered
    assert len(kernel_scored_task_ids()) + len(random_start_task_ids()) == len(TASK_IDS)
    # case is ignored, and a refused task is named with why
    assert invoke(["evolve", "--env", "catcher-v0", "--size", "3", "--controller", "fixed"]).output.count("at random") == 1
    res = invoke(["ppo", "--env", "walkr", "--body", "x.json"])
    assert res.exit_code == 2 and "did you mean walker" in res.output


def test_settings_are_echoed_as_written_and_a_missing_size_is_named(tmp_path):
    res = invoke(["grid", "--settings", "Climber-v0", "--out", str(tmp_path)])
    assert res.exit_code == 1 and "CLIMBER" not in res.output
    assert "'Climber-v0'" in res.output and "Climber-v0:5" in res.output
    res = invoke(["grid", "--settings", "Climbr-v0:5", "--out", str(tmp_path)])
    assert "did you mean Climber-v0" in res.output


def test_a_tiny_grid_retrains_briefly_and_the_help_names_the_sizes():
    from taichi_vox.evo.grid import GridPlan

    assert GridPlan(settings=("W5",), seeds=(1,), generations=1).retrain_generations == 1
    assert GridPlan(settings=("W5",), seeds=(1,), generations=10000).retrain_generations == 5000
    assert GridPlan(settings=("W5",), seeds=(1,), generations=8, retrain_generations=3).retrain_generations == 3
    text = " ".join(invoke(["grid", "--help"]).output.split())
    assert "a body size in 3..10" in text and "half of --generations" in text


def test_landscape_size_two_is_refused_for_its_real_reason(tmp_path):
    res = invoke(["landscape", "--size", "2", "--out", str(tmp_path / "l")])
    assert res.exit_code == 1 and "64 bits" not in res.output and "at least 3x3" in res.output


def test_exit_status_two_for_usage_one_for_failures(tmp_path):
    assert invoke(["evolve", "--env", "walker", "--size", "5"]).exit_code == 2  # --controller missing
    assert invoke(["evolve", "--bogus"]).exit_code == 2
    res = invoke(["evolve", "--env", "Climber-v0", "--size", "7", "--controller", "fixed", "--out", str(tmp_path)])
    assert res.exit_code == 1 and "does not fit" in res.output
    assert "Exit status" in invoke(["--help"]).output


def test_ppo_progress_counts_what_it_trains_and_never_shows_nan(tmp_path):
    body = tmp_path / "b.json"
    body.write_text(json.dumps([[3, 3, 3], [3, 0, 3], [3, 0, 3]]))
    res = invoke(["ppo", "--env", "Walker-v0", "--body", str(body), "--timesteps", "40", "--envs-per-body", "2",
                  "--arch", "cpu", "--out", str(tmp_path / "p")])
    assert res.exit_code == 0, res.output
    assert "nan" not in res.output
    assert "training 64 timesteps per body: 40 rounded up" in res.output
    assert "ppo: 64/64 timesteps per body" in res.output and "/40 " not in res.output


def test_ppo_default_out_is_below_runs(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "biped.json").write_text(json.dumps([[3, 3, 3], [3, 0, 3], [3, 0, 3]]))
    res = invoke(["ppo", "--env", "walker", "--body", "biped.json", "--timesteps", "32", "--envs-per-body", "1",
                  "--arch", "cpu", "--seeds", "2"])
    assert res.exit_code == 0, res.output
    assert (tmp_path / "runs" / "ppo-Walker-v0-biped-seed2" / "summary.json").is_file()


def test_a_stop_names_what_it_waits_for(capsys):
    from taichi_vox.cli.progress import graceful_interrupt

    with graceful_interrupt(unit="update") as stop:
        os.kill(os.getpid(), signal.SIGUSR1)
    assert stop.requested and "checkpointing after this update" in capsys.readouterr().err

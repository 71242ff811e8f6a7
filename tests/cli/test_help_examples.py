"""Every example a `--help` text gives is run (issue 34: `tvox grid --help`'s own example,
--settings W5,Climber-v0:5,Carrier-v0:7, failed). The examples are read out of the help text
itself, so a new or changed one is run too; budgets are cut to a few generations or timesteps
by options each command has, and everything else is run as written."""
import json
import shlex

import pytest

from cli_helpers import invoke
from taichi_vox import cli

# options that shrink a command's budget: replaced where the example gives them, added otherwise
TINY = {
    "simulate": {"--steps": "20", "--arch": "cpu"},
    "evolve": {"--seeds": "1-2", "--generations": "1", "--population": "3", "--steps": "20", "--arch": "cpu"},
    "retrain": {"--generations": "1", "--population": "3", "--steps": "20", "--arch": "cpu"},
    "evaluate": {"--steps": "20", "--arch": "cpu"},
    "figures": {},
    "render": {"--steps": "20", "--arch": "cpu"},
    "view": {"--every": "10", "--arch": "cpu"},
    "landscape": {"--sample": "2", "--generations": "1", "--population": "2", "--steps": "10", "--chunk-size": "2",
                  "--arch": "cpu"},
    "ppo": {"--timesteps": "64", "--envs-per-body": "2", "--arch": "cpu"},
    "grid": {"--seeds": "1", "--generations": "1", "--population": "3", "--steps": "10", "--arch": "cpu"},
}
ORDER = ["simulate", "evolve", "retrain", "evaluate", "figures", "render", "view", "landscape", "ppo", "grid"]


def help_examples(command: str) -> list[list[str]]:
    """The examples of `tvox COMMAND --help`: each paragraph that starts 'Example:', as argv."""
    text = invoke([command, "--help"]).output
    out = []
    for paragraph in text.split("\n\n"):
        words = " ".join(paragraph.split())
        if words.startswith("Example: tvox "):
            argv = shlex.split(words[len("Example: tvox "):])
            assert argv[0] == command, words
            out.append(argv)
    return out


def tiny(argv: list[str]) -> list[str]:
    argv = list(argv)
    for option, value in TINY[argv[0]].items():
        if option in argv:
            argv[argv.index(option) + 1] = value
        else:
            argv += [option, value]
    return argv


def test_every_command_gives_an_example_and_each_is_tested():
    assert set(cli.main.commands) == set(TINY) == set(ORDER)
    for command in cli.main.commands:
        assert help_examples(command), f"tvox {command} --help gives no example"


@pytest.fixture(scope="module")
def workdir(tmp_path_factory):
    """A working directory with what the examples name: biped.json and runs/walker5-modular (the
    other runs they read come from the evolve examples, run first)."""
    d = tmp_path_factory.mktemp("examples")
    (d / "biped.json").write_text(json.dumps([[3, 3, 3, 3, 3], [3, 3, 3, 3, 3], [3, 3, 0, 3, 3], [3, 3, 0, 3, 3],
                                              [3, 3, 0, 3, 3]]))
    return d


@pytest.mark.parametrize("command", ORDER)
def test_help_examples_run(command, workdir, monkeypatch):
    monkeypatch.chdir(workdir)
    if command == "evaluate" and not (workdir / "runs" / "walker5-modular").exists():
        res = invoke(tiny(["evolve", "--env", "walker", "--size", "5", "--controller", "modular"]))
        assert res.exit_code == 0, res.output
    for argv in help_examples(command):
        res = invoke(tiny(argv))
        assert res.exit_code == 0, (argv, res.output)

"""What README.md and the help say about the task registry and the commands is checked against
the registry and the CLI, so the counts and lists cannot drift (issue 34 found 26, 28 and 30
kernel-scored tasks in different places, area tasks called refused though they run, and a
command table without ppo, view and landscape)."""
import re
from pathlib import Path

from cli_helpers import invoke
from taichi_vox import cli
from taichi_vox.envs.tasks.registry import TASK_IDS, kernel_scored_task_ids, random_start_task_ids

README = (Path(__file__).resolve().parents[2] / "README.md").read_text(encoding="utf-8")


def _refused_clauses() -> list[str]:
    """The clauses that call tasks refused: what comes before each 'are refused', back to the
    clause's start (a ';' or a sentence end)."""
    flat = " ".join(README.split())
    return [re.split(r"[;.] ", flat[:m.start()])[-1] for m in re.finditer(r"\bare refused\b", flat)]


def test_kernel_scored_counts_are_the_registrys():
    claims = re.findall(r"for (\d+) of the (\d+) tasks", README)
    assert claims, "README no longer states how many tasks the kernel scores"
    for scored, total in claims:
        assert (int(scored), int(total)) == (len(kernel_scored_task_ids()), len(TASK_IDS))
    for n in re.findall(r"EvoGym 2\.0\.0's (\d+) tasks|on all (\d+) tasks", README):
        assert int(next(x for x in n if x)) == len(TASK_IDS)


def test_the_refused_tasks_are_the_registrys():
    clauses = _refused_clauses()
    assert clauses, "README no longer says which tasks are refused"
    named = {t for s in clauses for t in TASK_IDS if re.search(rf"\b{re.escape(t)}\b", s)}
    # every task a sentence calls refused is one a run cannot use, and those are all named
    assert named == set(random_start_task_ids()), named
    assert not re.search(r"area tasks are refused|AreaM\w+ are refused", README)


def test_the_command_table_lists_every_command():
    table = re.findall(r"^\| `tvox (\w+)` \|", README, flags=re.M)
    assert set(table) == set(cli.main.commands), set(cli.main.commands) ^ set(table)


def test_no_claim_that_every_option_has_a_default():
    assert "Every option has a default" not in README
    for command in ("evolve",):  # the required ones are marked so in the help
        text = invoke([command, "--help"]).output
        assert len(re.findall(r"\[(?:[^\]]*; )?required\]", text)) == 3


def test_readme_grid_examples_are_valid_plans():
    from taichi_vox.evo.grid import GridPlan

    for settings in re.findall(r"tvox grid --settings (\S+?)[` ]", README):
        GridPlan(settings=tuple(settings.split(",")), seeds=(1,))  # ValueError for one that cannot run


def test_help_counts_come_from_the_registry():
    flat = " ".join(invoke(["evolve", "--env", "nowhere", "--size", "5", "--controller", "fixed"]).output.split())
    listed = flat.split("(valid: ")[1].rstrip(")").split(", ")
    assert listed == ["walker", "bridge", *kernel_scored_task_ids()]


def test_the_registry_and_the_kernel_refuse_the_same_tasks():
    from taichi_vox.evo.config import evolvable_task_ids
    from taichi_vox.kernels.rewards import NOT_FUSED

    assert set(NOT_FUSED) == set(random_start_task_ids())
    assert evolvable_task_ids() == kernel_scored_task_ids()

"""What README.md, the site's pages and the help say about the task registry and the commands is checked against
the registry and the CLI, so the counts and lists cannot drift (issue 34 found 26, 28 and 30
kernel-scored tasks in different places, area tasks called refused though they run, and a
command table without ppo, view and landscape)."""
import re
from pathlib import Path

from cli_helpers import invoke
from taichi_vox import cli
from taichi_vox.envs.tasks.registry import TASK_IDS, custom_task_ids, kernel_scored_task_ids, random_start_task_ids

ROOT = Path(__file__).resolve().parents[2]
README = (ROOT / "README.md").read_text(encoding="utf-8")
# The README's long sections moved into the site (issue 35): its pages are held to the same
# claims (the dated notes under docs/notes/ are records of their day and are left out).
SITE_PAGES = {str(p.relative_to(ROOT)): p.read_text(encoding="utf-8")
              for p in sorted((ROOT / "docs").rglob("*.md")) if "notes" not in p.relative_to(ROOT / "docs").parts}
TEXTS = {"README.md": README, **SITE_PAGES}


def _refused_clauses(text: str) -> list[str]:
    """The clauses that call tasks refused: what comes before each 'are refused', back to the
    clause's start (a ';' or a sentence end)."""
    flat = " ".join(text.split())
    return [re.split(r"[;.] ", flat[:m.start()])[-1] for m in re.finditer(r"\bare refused\b", flat)]


def _refused_tasks(text: str) -> set[str]:
    return {t for s in _refused_clauses(text) for t in TASK_IDS if re.search(rf"\b{re.escape(t)}\b", s)}


def test_kernel_scored_counts_are_the_registrys():
    assert re.findall(r"for (\d+) of the (\d+) tasks", README), "README no longer states how many tasks the kernel scores"
    for name, text in TEXTS.items():
        for scored, total in re.findall(r"for (\d+) of the (\d+) tasks", text):
            assert (int(scored), int(total)) == (len(kernel_scored_task_ids()), len(TASK_IDS)), name
        for n in re.findall(r"EvoGym 2\.0\.0's (\d+) tasks|on all (\d+) tasks", text):
            assert int(next(x for x in n if x)) == len(TASK_IDS), name


def test_the_refused_tasks_are_the_registrys():
    assert _refused_clauses(README), "README no longer says which tasks are refused"
    # every task a sentence calls refused is one a run cannot use, and the README names them all
    assert _refused_tasks(README) == set(random_start_task_ids()), _refused_tasks(README)
    for name, text in TEXTS.items():
        assert _refused_tasks(text) <= set(random_start_task_ids()), (name, _refused_tasks(text))
        assert not re.search(r"area tasks are refused|AreaM\w+ are refused", text), name


def test_the_command_table_lists_every_command():
    for name in ("README.md", "docs/how-to/commands.md"):
        table = re.findall(r"^\| `tvox (\w+)` \|", TEXTS[name], flags=re.M)
        assert set(table) == set(cli.main.commands), (name, set(cli.main.commands) ^ set(table))


def test_no_claim_that_every_option_has_a_default():
    for name, text in TEXTS.items():
        assert "Every option has a default" not in text, name
    for command in ("evolve",):  # the required ones are marked so in the help
        text = invoke([command, "--help"]).output
        assert len(re.findall(r"\[(?:[^\]]*; )?required\]", text)) == 3


def test_readme_grid_examples_are_valid_plans():
    from taichi_vox.evo.grid import GridPlan

    examples = [s for text in TEXTS.values() for s in re.findall(r"tvox grid --settings (\S+?)[` ]", text)]
    assert examples
    for settings in examples:
        GridPlan(settings=tuple(settings.split(",")), seeds=(1,))  # ValueError for one that cannot run


def test_help_counts_come_from_the_registry():
    flat = " ".join(invoke(["evolve", "--env", "nowhere", "--size", "5", "--controller", "fixed"]).output.split())
    listed = flat.split("(valid: ")[1].rstrip(")").split(", ")
    assert listed == ["walker", "bridge", *kernel_scored_task_ids(), *custom_task_ids()]  # (tasks tests registered)


def test_the_registry_and_the_kernel_refuse_the_same_tasks():
    from taichi_vox.evo.config import evolvable_task_ids
    from taichi_vox.kernels.rewards import NOT_FUSED

    assert set(NOT_FUSED) == set(random_start_task_ids())
    assert evolvable_task_ids() == kernel_scored_task_ids()

"""Code shown on every page (not only the tutorials, whose blocks run): each Python block parses,
and each `tvox` command line in a shell block names a real command and only its real options, so
a renamed option breaks the build of the docs' tests, not a reader's first try. The dated notes
under docs/notes/ are records of their day and are left out."""
from __future__ import annotations

import ast
import re
import shlex

import click
import pytest

from docs_site import DOCS, code_blocks
from taichi_vox.cli import main

SHELL = ("bash", "console", "sh", "shell")
PAGES = sorted(p for p in DOCS.rglob("*.md") if "notes" not in p.relative_to(DOCS).parts)


def tvox_invocations(code: str) -> list[list[str]]:
    """The argument lists of every `tvox ...` command in a shell snippet (continuations joined,
    comments dropped, split at ; && || |)."""
    code = re.sub(r"\\\n", " ", code)
    found = []
    for line in code.splitlines():
        try:
            tokens = shlex.split(line, comments=True)
        except ValueError:
            continue
        command: list[str] = []
        for token in tokens + [";"]:
            if token in (";", "&&", "||", "|"):
                if command and command[0] == "tvox":
                    found.append(command[1:])
                command = []
            else:
                command.append(token)
    return found


def problems(args: list[str]) -> list[str]:
    """What is wrong with `tvox ARGS`: an unknown command or an option it does not have."""
    ctx = click.Context(main)
    group_opts = {o for p in main.params for o in [*p.opts, *p.secondary_opts]}
    rest = list(args)
    while rest and rest[0] in group_opts:
        rest.pop(0)
    if not rest:
        return []
    command = main.get_command(ctx, rest[0])
    if command is None:
        return [f"no command {rest[0]!r}"]
    opts = {o for p in command.params for o in [*p.opts, *p.secondary_opts]}
    return [f"tvox {rest[0]} has no option {t.split('=')[0]}" for t in rest[1:]
            if t.startswith("-") and t != "-" and not re.fullmatch(r"-\d.*", t) and t.split("=")[0] not in opts]


def test_invocations_are_parsed_and_checked():
    code = "tvox evolve --env walker \\\n  --size 5 --out runs && ls\ntvox -v grid --seeds 1-2 # --nope\ntvox ppo --bad=1 | tail"
    calls = tvox_invocations(code)
    assert calls == [["evolve", "--env", "walker", "--size", "5", "--out", "runs"], ["-v", "grid", "--seeds", "1-2"],
                     ["ppo", "--bad=1"]]
    assert [problems(c) for c in calls] == [[], [], ["tvox ppo has no option --bad"]]
    assert problems(["evolv"]) == ["no command 'evolv'"]


@pytest.mark.parametrize("page", PAGES, ids=lambda p: str(p.relative_to(DOCS)))
def test_page_snippets(page):
    for block in code_blocks(page.read_text(encoding="utf-8")):
        if block.lang == "python":
            try:
                ast.parse(block.code)
            except SyntaxError as exc:
                pytest.fail(f"{block.where(page)}: {exc}")
        elif block.lang in SHELL:
            for args in tvox_invocations(block.code):
                assert not problems(args), f"{block.where(page)}: {problems(args)}"

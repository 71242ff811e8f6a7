"""The CLI reference is generated (mkdocs-click), so it cannot drift; this checks that it holds
every command of `tvox` and every option of each, flags' negations included."""
from __future__ import annotations

import re

import click

from taichi_vox.cli import main

ROW = re.compile(r"<tr>\s*<td>(.*?)</td>", re.S)
CODE = re.compile(r"<code>(.*?)</code>", re.S)


def _sections(html: str) -> dict[str, str]:
    """HTML of each command's section, keyed by its heading id (tvox, tvox-evolve, ...)."""
    marks = list(re.finditer(r'<h[23] id="(tvox(?:-[\w-]+)?)"', html))
    return {m[1]: html[m.start(): marks[i + 1].start() if i + 1 < len(marks) else len(html)]
            for i, m in enumerate(marks)}


def _listed_options(section: str) -> set[str]:
    return {code for row in ROW.findall(section) for code in CODE.findall(row)}


def _commands():
    yield "tvox", main
    ctx = click.Context(main)
    for name in main.list_commands(ctx):
        yield f"tvox-{name}", main.get_command(ctx, name)


def test_every_option_of_every_command_is_listed(built_site):
    html = (built_site.path / "reference" / "cli.html").read_text(encoding="utf-8")
    sections = _sections(html)
    missing = []
    for anchor, command in _commands():
        assert anchor in sections, f"no section for {anchor} in the CLI reference"
        listed = _listed_options(sections[anchor])
        for param in command.params:
            if isinstance(param, click.Option):
                missing += [f"{anchor} {opt}" for opt in [*param.opts, *param.secondary_opts] if opt not in listed]
            elif isinstance(param, click.Argument):
                if param.human_readable_name.upper() not in sections[anchor]:
                    missing.append(f"{anchor} argument {param.human_readable_name}")
    assert not missing, missing


def test_sections_are_parsed():
    html = ('<h2 id="tvox">tvox</h2><table><tr>\n<td><code>--verbose</code>, <code>-v</code></td><td>x</td></tr>'
            '</table><h3 id="tvox-render">r</h3><tr><td><code>--gif</code> / <code>--no-gif</code></td></tr>')
    sections = _sections(html)
    assert list(sections) == ["tvox", "tvox-render"]
    assert _listed_options(sections["tvox"]) == {"--verbose", "-v"}
    assert _listed_options(sections["tvox-render"]) == {"--gif", "--no-gif"}

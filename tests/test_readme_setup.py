"""The README's set-up: exactly two commands (install and run a small job; install and run the
tests, the command .ci/run runs), and the Python versions it names are the ones pyproject allows."""
import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def setup_section() -> str:
    readme = (ROOT / "README.md").read_text()
    start = readme.index("## Set-up")
    return readme[start:readme.index("\n## ", start + 1)]


def test_two_setup_commands_and_the_second_is_what_ci_runs():
    blocks = re.findall(r"```bash\n(.*?)```", setup_section(), flags=re.S)
    assert len(blocks) == 2, blocks
    # no other block of the README is a set-up command (usage examples elsewhere are)
    everywhere = re.findall(r"```\w*\n(.*?)```", (ROOT / "README.md").read_text(), flags=re.S)
    assert [b for b in everywhere if b.lstrip().startswith("pip install")] == blocks
    install, tests = (b.strip() for b in blocks)
    assert install.startswith("pip install -e . && tvox evolve ")
    assert tests == 'pip install -e ".[test,cluster]" && python -m pytest -q'
    ci = (ROOT / ".ci" / "run").read_text()
    assert "python3 -m pytest -q" in ci
    # CI installs the README's extras, plus `docs` (the site's tests, which skip without it)
    readme_extras = set(re.search(r'"\.\[([\w,]+)\]"', tests)[1].split(","))
    ci_extras = set(re.search(r'pip install -q -e "\.\[([\w,]+)\]"', ci)[1].split(","))
    assert ci_extras == readme_extras | {"docs"}, ci_extras


def test_the_python_versions_named_are_pyprojects():
    text = setup_section()
    low, high = re.search(r"Python 3\.(\d+)–3\.(\d+)", text).groups()
    pyproject = (ROOT / "pyproject.toml").read_text()
    assert f'requires-python = ">=3.{low},<3.{int(high) + 1}"' in pyproject
    assert "venv" in text

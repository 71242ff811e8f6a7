"""The README's set-up: exactly two commands (install and run a small job; install every extra
.ci/run installs and run the tests, the command it runs), and the Python versions it names are the
ones pyproject allows. The README is the front door (issue 35): at most 250 lines."""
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
    assert tests == 'pip install -e ".[test,cluster,docs]" && python -m pytest -q'
    ci = (ROOT / ".ci" / "run").read_text()
    assert "python3 -m pytest -q" in ci
    # CI installs exactly the README's extras (`docs` included: the site's tests skip without it)
    readme_extras = set(re.search(r'"\.\[([\w,]+)\]"', tests)[1].split(","))
    ci_extras = set(re.search(r'pip install -q -e "\.\[([\w,]+)\]"', ci)[1].split(","))
    assert ci_extras == readme_extras, (ci_extras, readme_extras)


def test_the_python_versions_named_are_pyprojects():
    text = setup_section()
    low, high = re.search(r"Python 3\.(\d+)–3\.(\d+)", text).groups()
    pyproject = (ROOT / "pyproject.toml").read_text()
    assert f'requires-python = ">=3.{low},<3.{int(high) + 1}"' in pyproject
    assert "venv" in text


def test_the_readme_is_a_front_door_of_at_most_250_lines():
    lines = (ROOT / "README.md").read_text().splitlines()
    assert len(lines) <= 250, f"README.md has {len(lines)} lines: move the detail into docs/"


def test_the_readmes_links_and_docs_paths_exist():
    """Links and named paths of the front door lead somewhere (the dated results moved to
    docs/notes/ once, and the README kept pointing at docs/results-*.md)."""
    readme = (ROOT / "README.md").read_text()
    targets = [t for t in re.findall(r"\]\(([^)\s]+)\)", readme) if not re.match(r"\w+://|#", t)]
    targets += re.findall(r"`((?:docs|figures|tests|taichi_vox|examples|bench)/[^`\s]*)`", readme)
    assert targets
    missing = [t for t in targets if not (ROOT / t.split("#")[0]).exists()]
    assert not missing, missing

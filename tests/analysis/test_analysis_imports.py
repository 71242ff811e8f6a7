"""No import circle among the analysis modules, counting imports inside functions too (issue 34:
report.py imported view.py for the grid's page, and view.py imported report.py for its claims)."""
import ast
from pathlib import Path

import taichi_vox.analysis as analysis

PACKAGE = Path(analysis.__file__).parent


def _sibling_imports(path: Path) -> set[str]:
    names = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.ImportFrom) and node.level == 1:
            if node.module:
                names.add(node.module.split(".")[0])
            else:
                names.update(a.name for a in node.names)
    return names


def test_no_module_of_analysis_reaches_itself():
    modules = {p.stem: p for p in PACKAGE.glob("*.py") if p.stem != "__init__"}
    graph = {m: _sibling_imports(p) & set(modules) for m, p in modules.items()}

    def reaches(start):
        seen, todo = set(), list(graph[start])
        while todo:
            m = todo.pop()
            if m not in seen:
                seen.add(m)
                todo.extend(graph[m])
        return seen

    circles = sorted(m for m in graph if m in reaches(m))
    assert not circles, {m: sorted(graph[m]) for m in circles}

"""What keeps kernel loads short: the memoised source-position messages of `kernels.runtime` are
Taichi's own, node for node, and the shared structs go to Taichi functions by reference. `host_view` reads a CPU
ndarray's memory in place."""

import ast
import inspect
import textwrap
from types import SimpleNamespace

import pytest
import taichi as ti

from taichi_vox.kernels import integrator
from taichi_vox.kernels.runtime import ensure_runtime


def _contexts_and_nodes(fn):
    """Taichi's view of `fn`'s source (as its `_get_tree_and_ctx` builds it) and every node."""
    from taichi.lang.ast.ast_transformer_utils import ASTTransformerContext

    lines, start = inspect.getsourcelines(fn)
    src = [textwrap.fill(line, tabsize=4, width=9999) for line in lines]
    tree = ast.parse(textwrap.dedent("\n".join(src)))
    ctx = ASTTransformerContext(func=SimpleNamespace(func=fn), file=inspect.getsourcefile(fn), src=src,
                                start_lineno=start)
    return ctx, [n for n in ast.walk(tree) if isinstance(n, (ast.stmt, ast.expr))]


def test_memoised_positions_are_taichis_messages():
    from taichi.lang.ast.ast_transformer_utils import ASTTransformerContext

    ensure_runtime("cpu")
    memoised = ASTTransformerContext.get_pos_info
    assert getattr(memoised, "_tvox_memoised", False)
    ctx, nodes = _contexts_and_nodes(integrator.build_integrator)
    assert len(nodes) > 300  # the integrator's functions: loops, ifs, calls, subscripts
    for node in nodes:
        expected = memoised._tvox_original(ctx, node)
        assert memoised(ctx, node) == expected
        assert memoised(ctx, node) == expected  # and again, from the memo


def test_an_error_in_a_taichi_function_still_names_its_line():
    ensure_runtime("cpu")

    @ti.func
    def broken(x):
        return x + undefined_name  # noqa: F821

    @ti.kernel
    def calls_it_twice() -> ti.f64:
        return broken(1.0) + broken(2.0)

    with pytest.raises(Exception) as info:
        calls_it_twice()
    message = str(info.value)
    assert "undefined_name" in message and "return x + undefined_name" in message


def test_every_taichi_function_takes_the_shared_structs_by_reference():
    """`d` (layout.load_ints) and `ph` (the physics constants) go to every `ti.func` of the
    kernels as `ti.template()`: one plain parameter brings back a member-by-member copy at each of
    its call sites, and the load time with it."""
    from pathlib import Path

    import taichi_vox.kernels as kernels

    plain = []
    for path in sorted(Path(kernels.__file__).parent.glob("*.py")):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.FunctionDef) and any(ast.unparse(x) == "ti.func" for x in node.decorator_list):
                plain += [f"{path.name}:{node.name}({a.arg})" for a in node.args.args if a.arg in ("d", "ph")
                          and not (a.annotation and ast.unparse(a.annotation) == "ti.template()")]
    assert not plain, plain


def test_host_view_reads_a_cpu_ndarray_in_place():
    import numpy as np

    from taichi_vox.kernels.runtime import host_view, vector_ndarray

    ensure_runtime("cpu")
    arr = vector_ndarray(ti.f64, (3,))
    arr.from_numpy(np.arange(6.0).reshape(3, 2))
    view = host_view(arr, np.float64)
    np.testing.assert_array_equal(view, np.arange(6.0).reshape(3, 2))
    arr.from_numpy(-np.arange(6.0).reshape(3, 2))  # the ndarray's memory itself: no copy was taken
    np.testing.assert_array_equal(view, -np.arange(6.0).reshape(3, 2))
    with pytest.raises(ValueError, match="host_view"):
        host_view(arr, np.float32)

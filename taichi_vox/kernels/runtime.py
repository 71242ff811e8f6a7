"""Taichi initialisation: one process-wide runtime, chosen by option or automatically.

Taichi prints a banner to stdout on import ("[Taichi] version ...") and at `ti.init` ("[Taichi]
Starting on arch=x64"); both are kept out of the package's output unless asked for with
``TVOX_TAICHI_BANNER=1`` (the CLI's ``--taichi-banner``). Taichi's warnings and errors still show.
"""
from __future__ import annotations

import contextlib
import ctypes
import io
import os
import threading
import weakref

import numpy as np
import taichi as ti
from taichi.lang import impl

from .devices import resolve_arch

BANNER_ENV = "TVOX_TAICHI_BANNER"


def banner_wanted() -> bool:
    return os.environ.get(BANNER_ENV, "").lower() in ("1", "true", "yes", "on")


PRECISIONS = ("f64", "f32")

_lock = threading.Lock()
_active: dict[str, str] = {}  # Taichi's own initialisation state, mirrored: {"arch": ...}
_compiled_caches: list = []  # caches of compiled kernels (and what they made), emptied at a re-initialisation


def compiled_cache(cache):
    """Register a ``functools.lru_cache``-wrapped function whose results belong to the current
    Taichi runtime (kernels, device arrays): a re-initialisation empties it. Returns it, so that
    it can decorate. (The modules that compile register themselves; this one imports none of them.)"""
    _compiled_caches.append(cache)
    return cache


def _delete_ndarray(prog, handle) -> None:
    runtime = impl.get_runtime()
    if runtime is not None and runtime.prog is prog:  # not after a re-initialisation: that freed it
        prog.delete_ndarray(handle)


def vector_ndarray(real, shape) -> ti.Ndarray:
    """A Taichi ndarray of 2-vectors that gives its memory back when dropped.

    Taichi 1.7.4's scalar ndarrays free themselves (``__del__``), its vector ndarrays do not
    (taichi-dev/taichi#8763): each simulation built and dropped kept its point state and
    snapshot buffer, 136 KiB per make/close of a 4-env VoxelVectorEnv and 1.1 MiB per
    generation of a 3x3 ``tvox evolve`` (tests/gym/test_soak.py)."""
    arr = ti.ndarray(dtype=ti.types.vector(2, real), shape=shape)
    weakref.finalize(arr, _delete_ndarray, impl.get_runtime().prog, arr.arr)
    return arr


def active_arch() -> str | None:
    """The backend Taichi was initialised for by `ensure_runtime` ('cpu', 'cuda', ...), or None."""
    return _active.get("arch")


def host_view(arr: ti.Ndarray, dtype) -> np.ndarray:
    """A numpy view of a CPU ndarray's memory, element axes last: no copy and no kernel launch.
    Valid while `arr` lives (the caller holds it) and between launches (a CPU launch returns when
    the kernel is done); on other archs the memory is the device's, which this refuses."""
    if impl.current_cfg().arch != ti.cpu:
        raise ValueError("host_view reads a CPU ndarray's memory; on a device copy it with to_numpy")
    shape = tuple(arr.arr.total_shape())
    dtype = np.dtype(dtype)
    if arr.arr.element_size() * arr.arr.nelement() != dtype.itemsize * int(np.prod(shape)):
        raise ValueError(f"host_view: a {arr.arr.element_size()}-byte element is not {shape[len(arr.shape):]} {dtype}")
    ptr = impl.get_runtime().prog.get_ndarray_data_ptr_as_int(arr.arr)
    raw = (ctypes.c_char * (dtype.itemsize * int(np.prod(shape)))).from_address(ptr)
    return np.frombuffer(raw, dtype=dtype).reshape(shape)


def real_type(precision: str):
    if precision == "f64":
        return ti.f64
    if precision == "f32":
        return ti.f32
    raise ValueError(f"unknown precision {precision!r}: expected 'f64' or 'f32'")


def ensure_runtime(arch: str = "auto", precision: str = "f64") -> str:
    """Initialise Taichi for `arch` once per process and return the backend in use
    ('cpu', 'cuda', 'vulkan' or 'metal'; see `devices.resolve_arch`, which refuses in one line
    what this machine lacks).

    Asking for a different backend later re-initialises Taichi (compiled kernels are rebuilt).
    """
    resolved = resolve_arch(arch, precision)
    with _lock:
        if _active.get("arch") == resolved:
            return resolved
        if _active:
            ti.reset()
            for cache in _compiled_caches:
                cache.cache_clear()
        threads = os.environ.get("TVOX_CPU_THREADS")
        kwargs = {"cpu_max_num_threads": int(threads)} if threads and resolved == "cpu" else {}
        quiet = contextlib.nullcontext() if banner_wanted() else contextlib.redirect_stdout(io.StringIO())
        with quiet:
            _init(getattr(ti, resolved), kwargs)
        _active["arch"] = resolved
        return resolved


def _memoise_source_positions() -> None:
    """Make Taichi's source-position messages a lookup after their first use.

    Taichi's AST transformer formats a message naming the source line of every node it visits
    (`ASTTransformerContext.get_pos_info`, text-wrapped for error reports), and it visits a
    `ti.func`'s body again at every call site: the episode kernel asks for 45,000 of them, 2-3 s
    of every kernel load, warm cache or cold. The message is a function of the node's place and
    the source lines it spans, so those are the key and the messages are the same strings."""
    try:
        from taichi.lang.ast.ast_transformer_utils import ASTTransformerContext
    except ImportError:  # pragma: no cover - another Taichi layout: keep its own method
        return
    original = ASTTransformerContext.get_pos_info
    if getattr(original, "_tvox_memoised", False):
        return
    messages: dict[tuple, str] = {}

    def get_pos_info(self, node):  # asked of statements and expressions, which carry end positions
        body = getattr(node, "body", None)  # a compound statement's message stops before its body
        first_body_line = body[0].lineno if isinstance(body, list) and body else None
        key = (self.file, self.lineno_offset, self.indent, self.func.func.__name__, type(node).__name__,
               node.lineno, node.end_lineno, node.col_offset, node.end_col_offset, first_body_line,
               tuple(self.src[node.lineno - 1:node.end_lineno]))
        msg = messages.get(key)
        if msg is None:
            msg = messages[key] = original(self, node)
        return msg

    get_pos_info._tvox_memoised = True
    get_pos_info._tvox_original = original
    ASTTransformerContext.get_pos_info = get_pos_info


def _init(ti_arch, kwargs: dict) -> None:
    """Taichi's own initialisation, with the package's compiler settings."""
    _memoise_source_positions()
    ti.init(
        arch=ti_arch,
        default_fp=ti.f64,
        default_ip=ti.i32,
        offline_cache=True,
        # Taichi's CFG passes (store forwarding, dead stores) grow superlinearly with the
        # episode kernel's size -- 23 s of a 26 s cold compile -- and LLVM does the same job
        # afterwards: without them the kernel compiles in ~3 s and runs as fast.
        cfg_optimization=False,
        # IEEE arithmetic as written: fast math lets LLVM reassociate and fuse by the host's
        # vector width and FMA units, so a Zen 5 and a Zen 3 gave other last bits
        fast_math=False,
        log_level=ti.WARN,
        **kwargs,
    )
